/* Uniform grid baselines: the compact layout of Lagae and Dutré (M + 1 offsets into L) and
 * KS09's uncompressed layout (a begin/end pair per cell), built by the same stages as the
 * compressed grid with the cell id as its own slot. */
#define SLOT_OF(cid, cell) (cid)
#include "build_stages.h"

/* KS09 layout from the compact offsets: ranges[2c] = begin, ranges[2c + 1] = end. */
__kernel void write_cell_ranges(__global const uint *offsets, uint cells, __global uint *ranges) {
    uint c = get_global_id(0);
    if (c >= cells)
        return;
    ranges[2 * c] = offsets[c];
    ranges[2 * c + 1] = offsets[c + 1];
}

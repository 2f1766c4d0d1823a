/* The rank layout (kernels/rank.h): D, the prefix counts R, the dense cell starts C and L, built
 * without FILLOFFSETS. compute_domain_bits is the compressed build's kernel (the host launches it
 * from build_compressed.cl); then count_block_bits writes each block's popcount to R[b + 1] with
 * R[0] = 0, so that the project's inclusive scan (scan.h) over R turns it into the exclusive
 * prefix counts; COMPUTEOFFSETS, the scan and INSERTINDICES are the shared stages with the rank
 * as the slot of a cell. */
#include "rank.h"
#define SLOT_ARGS __global const uint *restrict D, __global const uint *restrict R
#define SLOT_OF(cid, cell) rank_index(D, R, (cid))
#include "build_stages.h"

/* R[b + 1] = set bits of D words [b * RANK_W, (b + 1) * RANK_W) (the last block may be short);
 * work-item 0 also writes R[0] = 0. */
__kernel void count_block_bits(__global const uint *D, uint nwords, uint nblocks, __global uint *R) {
    uint b = get_global_id(0);
    if (b == 0)
        R[0] = 0;
    if (b >= nblocks)
        return;
    uint begin = b * RANK_W, end = min(begin + RANK_W, nwords);
    uint s = 0;
    for (uint k = begin; k < end; ++k)
        s += rank_popc(D[k]);
    R[b + 1] = s;
}

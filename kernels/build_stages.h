/* The stages after the cell layout is known, shared by the compressed and the uniform builds.
 * The including file defines SLOT_OF(cid, cell), the H (or cell-offset) index of a cell, and may
 * define SLOT_ARGS, the kernel arguments SLOT_OF reads (default: the row offsets O). */
#ifndef GRIDBENCH_BUILD_STAGES_H
#define GRIDBENCH_BUILD_STAGES_H
#ifndef SLOT_OF
#error "build_stages.h needs SLOT_OF(cid, cell), the slot of a cell, from the including file"
#endif
#include "common.h"
#include "scan.h"

#ifndef SLOT_ARGS
#define SLOT_ARGS __global const uint *O
#endif

/* COMPUTEOFFSETS: counts[slot] = number of triangles overlapping the cell at that slot. */
__kernel void compute_offsets(__global const float *verts, __global const uint *faces, uint ntri,
                              __constant const float *gp, uint mx, uint my, uint mz,
                              SLOT_ARGS, __global uint *counts, MASK_ARGS) {
    uint t = get_global_id(0);
    if (t >= ntri)
        return;
    uint3 m = (uint3)(mx, my, mz);
    OverlapCells it = overlap_begin(verts, faces, t, gp, m, masks, pool, pool_used, pool_cap);
    int3 cell;
    uint cid;
    while (overlap_next(&it, gp, m, &cell, &cid))
        atomic_inc(&counts[SLOT_OF(cid, cell)]);
    overlap_end(&it, t, masks);
}

/* INSERTINDICES: after the inclusive scan, counts[slot] is the end of the slot's list; each
 * reference decrements it and writes there, so it ends as the start of the list. */
__kernel void insert_indices(__global const float *verts, __global const uint *faces, uint ntri,
                             __constant const float *gp, uint mx, uint my, uint mz,
                             SLOT_ARGS, __global uint *starts, __global uint *L,
                             MASK_ARGS) {
    uint t = get_global_id(0);
    if (t >= ntri)
        return;
    uint3 m = (uint3)(mx, my, mz);
    OverlapCells it = overlap_begin(verts, faces, t, gp, m, masks, pool, pool_used, pool_cap);
    int3 cell;
    uint cid;
    while (overlap_next(&it, gp, m, &cell, &cid)) {
        uint pos = atomic_dec(&starts[SLOT_OF(cid, cell)]) - 1;
        L[pos] = t;
    }
    overlap_end(&it, t, masks);
}
#endif

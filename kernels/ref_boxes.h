#ifndef GRIDBENCH_REF_BOXES_H
#define GRIDBENCH_REF_BOXES_H
#include "trace_grid.h"

#if defined(TR_REFBOX) && defined(TR_RUNS)
#error "the boxed references are one entry per id of plain lists: TR_REFBOX needs plain lists, not TR_RUNS"
#endif
#if defined(TR_REFBOX)
/* The boxed references rb of TR_REFBOX (the slice walk's cull "boxes", slices.h), one work-item
 * per x-row of cells: for reference j of cell c, rb[2j] is its triangle (L[j]) and rb[2j + 1] the bins (tr_bin4, 16 per
 * cell and axis) of the triangle's bounds clipped to c: byte i (x, y, z) holds the lower bin in
 * its low nibble and the upper in its high one; byte 3 is 0xF0 (0 to 15), which every overlap
 * test passes. */
__kernel void ref_boxes(__global const float *restrict gp, int mx, int my, int mz, __global const uint *restrict g0,
                        __global const uint *restrict g1, __global const uint *restrict g2,
                        __global const uint *restrict L, __global const float *restrict tris,
                        __global uint *restrict rb) {
    uint row = get_global_id(0);
    if (row >= (uint)my * (uint)mz)
        return;
    int y = (int)(row % (uint)my), z = (int)(row / (uint)my);
    const float4 lo = (float4)(gp[GP_TRACE_LO], gp[GP_TRACE_LO + 1], gp[GP_TRACE_LO + 2], 0.0f);
    const float4 iv = (float4)(gp[GP_TRACE_INV], gp[GP_TRACE_INV + 1], gp[GP_TRACE_INV + 2], 0.0f);
    for (int x = 0; x < mx; x++) {
        uint lb, le;
        tr_cell_range(g0, g1, g2, x, y, z, mx, my, &lb, &le);
        const float4 c = (float4)((float)x, (float)y, (float)z, 0.0f);
        for (uint j = lb; j < le; j++) {
            uint tri = L[j];
            float4 bl, bh;
            tr_tri_bounds(tris, tri, &bl, &bh);
            int4 l = tr_bin4(bl, lo, iv, c), h = tr_bin4(bh, lo, iv, c);
            rb[2 * (size_t)j] = tri;
            rb[2 * (size_t)j + 1] = (uint)(l.x | (h.x << 4)) | ((uint)(l.y | (h.y << 4)) << 8) |
                                    ((uint)(l.z | (h.z << 4)) << 16) | (0xF0u << 24);
        }
    }
}
#endif

#endif

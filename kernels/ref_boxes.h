/* The slice walk's boxed references (its culls "boxes" and "bins", slices.h): per reference of a
 * cell, where in the cell its triangle lies, so that the cull reads a few bytes per candidate
 * instead of the triangle's corners. Two forms, both from the triangle's bounds clipped to the cell:
 *   TR_REFBOX (plain lists): rb[2j] is the triangle of reference j (L[j]) and rb[2j + 1] its bins
 *   (tr_bin4, 16 per cell and axis): byte i (x, y, z) holds the lower bin in its low nibble and the
 *   upper in its high one; byte 3 is 0xF0 (0 to 15), which every overlap test passes. 8 B per
 *   reference, in place of L.
 *   TR_REFBINS (plain or run lists): beside L, 2 B per reference: a mask per axis of the
 *   TR_REFBIN_N (5) bins per cell the bounds cover (x bits 0-4, y 5-9, z 10-14), at the reference's
 *   position in its list as the walk reads it (run lists: the ascending ids the runs expand to).
 *   Word 0 of rb is the word offset of the masks; with run lists words 1 .. heads + 1 are the plain
 *   list starts, the masks' positions, which the runs' word starts no longer give, and bit 15 of a
 *   mask is set where a run word begins: the walk then finds each id from the flags (which word,
 *   how far into it) without reading a word's length, so no load waits on the one before.
 * Bins are monotonic in position, so a hit point inside the triangle and inside the slice's box
 * has its bin in both bin ranges: a candidate whose bins miss the box's is not hit in this slice. */
#ifndef GRIDBENCH_REF_BOXES_H
#define GRIDBENCH_REF_BOXES_H
#include "trace_grid.h"

#if defined(TR_REFBOX) && defined(TR_RUNS)
#error "the boxed references are one entry per id of plain lists: TR_REFBOX needs plain lists, not TR_RUNS"
#endif
#if defined(TR_REFBOX) && defined(TR_REFBINS)
#error "one form of boxed references at a time: TR_REFBOX or TR_REFBINS"
#endif
#if defined(TR_REFBINS) && defined(TR_RUNS) && !(defined(LAYOUT_COMPRESSED) || defined(LAYOUT_RANK))
#error "TR_REFBINS with TR_RUNS reads the plain starts by list head: the compressed or rank layout"
#endif
#define TR_REFBIN_N 5

#if defined(TR_REFBINS)
/* Bins lo .. hi as a mask; the bins of x, y, z each so, in bytes 0, 1, 2. */
inline uint tr_bin_mask(int lo, int hi) { return ((2u << hi) - 1u) & ~((1u << lo) - 1u); }
inline uint tr_bin_masks(int4 lo, int4 hi) {
    return tr_bin_mask(lo.x, hi.x) | (tr_bin_mask(lo.y, hi.y) << 8) | (tr_bin_mask(lo.z, hi.z) << 16);
}

/* A reference's 15 bits: the masks of the bins that the bounds [bl, bh] cover in cell c. */
inline uint tr_ref_bins(float4 bl, float4 bh, float4 lo, float4 iv, float4 c) {
    uint m = tr_bin_masks(tr_bins4(bl, lo, iv, c, (float)TR_REFBIN_N), tr_bins4(bh, lo, iv, c, (float)TR_REFBIN_N));
    return (m & 0x1Fu) | ((m >> 3) & 0x3E0u) | ((m >> 6) & 0x7C00u);
}
#endif

#if defined(TR_REFBOX)
/* One work-item per x-row of cells. */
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

#if defined(TR_REFBINS)
/* The whole of rb, made on the device: work-item 0 writes the header word boff, work-item i < boff - 1
 * the plain list start g2[i] (run lists: boff - 1 = heads + 1; plain lists none), and one
 * work-item per x-row of cells the masks of its cells' references at ((ushort *)(rb + boff))[j],
 * j their positions in the plain lists (g0, g1, g2 the plain grid's arrays). The ids: plain lists
 * L[j]; run lists the run words L (word starts W) expanded in order, bit 15 set at each word's
 * first id. */
__kernel void ref_bins(__global const float *restrict gp, int mx, int my, int mz, __global const uint *restrict g0,
                       __global const uint *restrict g1, __global const uint *restrict g2,
                       __global const uint *restrict L, __global const uint *restrict W,
                       __global const float *restrict tris, __global uint *restrict rb, uint boff) {
    uint row = get_global_id(0);
    if (row == 0)
        rb[0] = boff;
    if (row + 1u < boff)
        rb[1 + row] = g2[row];
    if (row >= (uint)my * (uint)mz)
        return;
    int y = (int)(row % (uint)my), z = (int)(row / (uint)my);
    const float4 lo = (float4)(gp[GP_TRACE_LO], gp[GP_TRACE_LO + 1], gp[GP_TRACE_LO + 2], 0.0f);
    const float4 iv = (float4)(gp[GP_TRACE_INV], gp[GP_TRACE_INV + 1], gp[GP_TRACE_INV + 2], 0.0f);
    __global ushort *restrict bins = (__global ushort *)(rb + boff);
    for (int x = 0; x < mx; x++) {
        const float4 c = (float4)((float)x, (float)y, (float)z, 0.0f);
#if defined(TR_RUNS)
        uint h = tr_cell_head(g0, g1, x, y, z, mx, my);
        if (h == TR_NO_HEAD)
            continue;
        uint j = g2[h];
        for (uint k = W[h]; k < W[h + 1]; k++) {
            uint w = L[k], n = (w >> TR_ID_BITS) + 1u;
            for (uint i = 0; i < n; i++, j++) {
                float4 bl, bh;
                tr_tri_bounds(tris, (w & TR_ID_MASK) + i, &bl, &bh);
                bins[j] = (ushort)(tr_ref_bins(bl, bh, lo, iv, c) | (i == 0 ? 0x8000u : 0u));
            }
        }
#else
        uint lb, le;
        tr_cell_range(g0, g1, g2, x, y, z, mx, my, &lb, &le);
        for (uint j = lb; j < le; j++) {
            float4 bl, bh;
            tr_tri_bounds(tris, L[j], &bl, &bh);
            bins[j] = (ushort)tr_ref_bins(bl, bh, lo, iv, c);
        }
#endif
    }
}
#endif

/* The walk's side, one interface for both forms: tr_boxed_base once per kernel, then per cell
 * tr_boxed_range (its list read position *k and its references' positions [*b, *e)) and
 * tr_boxed_query (the slice box's bins in that cell), then per reference tr_boxed_next. */
#if defined(TR_REFBOX) || defined(TR_REFBINS)
inline __global const uint *tr_boxed_base(__global const uint *restrict rb) {
#if defined(TR_REFBINS)
    return rb + rb[0];
#else
    return rb;
#endif
}

inline void tr_boxed_range(__global const uint *restrict g0, __global const uint *restrict g1,
                           __global const uint *restrict g2, __global const uint *restrict rb, int x, int y, int z,
                           int mx, int my, uint *k, uint *b, uint *e) {
#if defined(TR_REFBINS) && defined(TR_RUNS) && TR_ABLATE < 4
    uint h = tr_cell_head(g0, g1, x, y, z, mx, my);
    if (h != TR_NO_HEAD) {
        *k = g2[h] - 1u; /* the first mask's word flag moves it to the cell's first word */
        *b = rb[1 + h];
        *e = rb[2 + h];
    } else {
        *k = *b = *e = 0;
    }
#else
    (void)rb;
    tr_cell_range(g0, g1, g2, x, y, z, mx, my, b, e);
    *k = *b;
#endif
}

/* The slice box [bLo, bHi] in cell c as the references' bins: REFBOX its lower and upper bins (w:
 * 0 and 15, which every entry passes); REFBINS the masks of the bins it covers (w: all bins). */
inline uint2 tr_boxed_query(float4 bLo, float4 bHi, float4 lo, float4 inv, float4 c) {
#if defined(TR_REFBINS)
    return (uint2)(tr_bin_masks(tr_bins4(bLo, lo, inv, c, (float)TR_REFBIN_N),
                                tr_bins4(bHi, lo, inv, c, (float)TR_REFBIN_N)) |
                       0xFF000000u,
                   0u);
#else
    uchar4 qlo = convert_uchar4(tr_bin4(bLo, lo, inv, c)) & (uchar4)(15, 15, 15, 0);
    uchar4 qhi = convert_uchar4(tr_bin4(bHi, lo, inv, c)) | (uchar4)(0, 0, 0, 15);
    return (uint2)(as_uint(qlo), as_uint(qhi));
#endif
}

/* The triangle of the reference at position q and whether its bins meet the query's (*kept). The
 * cell's positions are read in order from tr_boxed_range's; *k and *j are the list's read state:
 * plain lists none (the id is L[q]); REFBINS run lists the word (*k) and the position its run
 * began (*j), moved on by the masks' word flags. At TR_ABLATE >= 3 (no entry reads) the id is the
 * position and the bins are none (REFBINS) or 0 (REFBOX). */
inline __attribute__((always_inline)) uint tr_boxed_next(__global const uint *restrict L,
                                                        __global const uint *restrict base, uint q, uint *k,
                                                        uint *j, uint2 query, bool *kept) {
#if defined(TR_REFBINS)
#if TR_ABLATE >= 3
    (void)L, (void)base, (void)k, (void)j;
    uint m = 0u, tri = q;
#elif defined(TR_RUNS)
    uint m = ((__global const ushort *)base)[q], word = m >> 15;
    *k += word;
    *j = word ? q : *j;
    uint tri = (L[*k] & TR_ID_MASK) + (q - *j);
#else
    (void)k, (void)j;
    uint m = ((__global const ushort *)base)[q], tri = L[q];
#endif
    uint e = (m & 0x1Fu) | ((m << 3) & 0x1F00u) | ((m << 6) & 0x1F0000u) | 0xFF000000u;
    *kept = as_int(as_uchar4(e & query.x) != (uchar4)(0)) == -1;
    return tri;
#else
    (void)L, (void)k, (void)j;
#if TR_ABLATE >= 3
    uint2 r = (uint2)(q, 0u);
#else
    uint2 r = ((__global const uint2 *)base)[q];
#endif
    char4 in = (as_uchar4(r.y & 0x0F0F0F0Fu) <= as_uchar4(query.y)) &
               (as_uchar4((r.y >> 4) & 0x0F0F0F0Fu) >= as_uchar4(query.x));
    *kept = as_int(in) == -1;
    return r.x;
#endif
}

/* Prefetch what tr_boxed_next reads first in a cell (its entries, and REFBINS its list words from
 * word k + 1 with run lists, k without). */
inline void tr_boxed_prefetch(__global const uint *restrict L, __global const uint *restrict base, uint k, uint b) {
#if TR_ABLATE < 3
#if defined(TR_REFBINS) && defined(TR_RUNS)
    TR_PREFETCH(L + k + 1u);
    TR_PREFETCH((__global const ushort *)base + b);
#elif defined(TR_REFBINS)
    TR_PREFETCH(L + k);
    TR_PREFETCH((__global const ushort *)base + b);
#else
    (void)L, (void)k;
    TR_PREFETCH((__global const uint2 *)base + b);
#endif
#else
    (void)L, (void)base, (void)k, (void)b;
#endif
}
#endif

#endif

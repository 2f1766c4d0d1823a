/* Empty-space skipping (TR_SKIP = log2 of a block's edge in cells; a variant beyond the paper, for
 * the DDA walk and the slice walk, slices.h, which checks whole block layers). mb has one bit per
 * block of 2^TR_SKIP x 2^TR_SKIP x 2^TR_SKIP cells, set
 * when any cell of the block is non-empty (kernel block_bits, built from the layout's own cell
 * lookup, so every layout gets the same bits and the same hits). A walk that enters a cell of an
 * empty block jumps, without looking any cell up, to the block's last cell on its path: each axis
 * advances by the number of its plane crossings that come before the block's exit (the first
 * crossing that leaves the block), so the next ordinary DDA step leaves the block. The crossings
 * after a jump are tn + j * td instead of j additions of td: the same planes, rounded once.
 * Without TR_SKIP mb is a one-word dummy and none of this is compiled. The DDA packet's jump
 * (packet_dda.h) is tr_jump on 8 lanes through the lane forms below; the kernel block_bits builds mb. */
#ifndef GRIDBENCH_SKIP_H
#define GRIDBENCH_SKIP_H
#include "dda.h"
#include "trace_grid.h"
#include "trace_math.h"

#if defined(TR_SKIP)
#if !defined(TRAVERSAL_DDA) && !defined(TRAVERSAL_SLICES)
#error "TR_SKIP needs TRAVERSAL_DDA or TRAVERSAL_SLICES"
#endif
#define TR_B (1 << TR_SKIP)

/* Blocks per axis of an m-cell axis, and the bit of cell (cx, cy, cz)'s block. */
inline uint tr_blocks(int m) { return ((uint)m + (uint)TR_B - 1u) >> TR_SKIP; }
inline bool tr_block_set(__global const uint *restrict mb, int cx, int cy, int cz, int mx, int my) {
    uint b = ((uint)cx >> TR_SKIP) + tr_blocks(mx) * (((uint)cy >> TR_SKIP) + tr_blocks(my) * ((uint)cz >> TR_SKIP));
    return (mb[b >> 5] >> (b & 31u)) & 1u;
}

/* Steps left inside the block of cell c along an axis of m cells, stepping s (+1 or -1). */
inline int tr_block_steps(int c, int s, int m) {
    int b0 = (c >> TR_SKIP) << TR_SKIP;
    int b1 = (b0 + TR_B < m ? b0 + TR_B : m) - 1;
    return s > 0 ? b1 - c : c - b0;
}

/* The crossing k steps on (tn itself for k = 0, so that an infinite tn never meets 0 * inf). */
inline float tr_after(float tn, float td, int k) { return k > 0 ? tn + (float)k * td : tn; }

/* How many crossings of an axis (tn, tn + td, ...; itd = 1 / td) come strictly before te, at most k. */
inline int tr_crossings(float tn, float itd, float te, int k) {
    if (!(tn < te))
        return 0;
    float q = (te - tn) * itd;
    q = q < (float)k ? q : (float)k;
    int j = (int)q + 1;
    return j < k ? j : k;
}

/* Moves the walk to the last cell of its (empty) block; returns the new cell exit, min(tn). */
inline __attribute__((always_inline)) float tr_jump(tr_ray *r, int mx, int my, int mz) {
    int kx = tr_block_steps(r->cx, r->sx, mx), ky = tr_block_steps(r->cy, r->sy, my);
    int kz = tr_block_steps(r->cz, r->sz, mz);
    float ex = tr_after(r->tnx, r->tdx, kx), ey = tr_after(r->tny, r->tdy, ky), ez = tr_after(r->tnz, r->tdz, kz);
    float te = tr_min(tr_min(ex, ey), ez);
    bool xe = ex == te, ye = !xe && ey == te, ze = !xe && !ye;
    int jx = xe ? kx : tr_crossings(r->tnx, r->itdx, te, kx);
    int jy = ye ? ky : tr_crossings(r->tny, r->itdy, te, ky);
    int jz = ze ? kz : tr_crossings(r->tnz, r->itdz, te, kz);
    r->cx += r->sx > 0 ? jx : -jx;
    r->cy += r->sy > 0 ? jy : -jy;
    r->cz += r->sz > 0 ? jz : -jz;
    r->tnx = tr_after(r->tnx, r->tdx, jx);
    r->tny = tr_after(r->tny, r->tdy, jy);
    r->tnz = tr_after(r->tnz, r->tdz, jz);
    return tr_min(tr_min(r->tnx, r->tny), r->tnz);
}

#if defined(TR_PACKET)
/* tr_after, tr_crossings and tr_block_steps on 8 lanes. */
inline int8 tr_block_steps8(int8 c, int8 s, int m) {
    int8 b0 = (c >> TR_SKIP) << TR_SKIP;
    int8 b1 = (b0 + TR_B < m ? b0 + TR_B : (int8)m) - 1;
    return s > 0 ? b1 - c : c - b0;
}
inline float8 tr_after8(float8 tn, float8 td, int8 k) { return k > 0 ? tn + convert_float8(k) * td : tn; }
inline int8 tr_crossings8(float8 tn, float8 itd, float8 te, int8 k) {
    float8 q = (te - tn) * itd;
    q = q < convert_float8(k) ? q : convert_float8(k);
    int8 j = convert_int8(q) + 1;
    j = j < k ? j : k;
    return tn < te ? j : (int8)0;
}
#endif
#endif /* TR_SKIP */

#if defined(TR_SKIP)
/* The block bitmap mb of TR_SKIP: one work-item per word; bit b of word w is set when block
 * 32 w + b (x fastest, then y, then z) holds a non-empty cell. */
__kernel void block_bits(int mx, int my, int mz, __global const uint *restrict g0,
                         __global const uint *restrict g1, __global const uint *restrict g2,
                         uint nwords, __global uint *restrict mb) {
    uint w = get_global_id(0);
    if (w >= nwords)
        return;
    uint nbx = tr_blocks(mx), nby = tr_blocks(my), nb = nbx * nby * tr_blocks(mz);
    uint word = 0;
    for (uint bit = 0; bit < 32u; bit++) {
        uint b = 32u * w + bit;
        if (b >= nb)
            break;
        int x0 = (int)(b % nbx) << TR_SKIP, y0 = (int)((b / nbx) % nby) << TR_SKIP;
        int z0 = (int)(b / (nbx * nby)) << TR_SKIP;
        int x1 = x0 + TR_B < mx ? x0 + TR_B : mx, y1 = y0 + TR_B < my ? y0 + TR_B : my;
        int z1 = z0 + TR_B < mz ? z0 + TR_B : mz;
        bool any = false;
        for (int z = z0; z < z1 && !any; z++)
            for (int y = y0; y < y1 && !any; y++)
                for (int x = x0; x < x1 && !any; x++) {
                    uint lb, le;
                    tr_cell_range(g0, g1, g2, x, y, z, mx, my, &lb, &le);
                    any = lb < le;
                }
        word |= (any ? 1u : 0u) << bit;
    }
    mb[w] = word;
}
#endif

#endif

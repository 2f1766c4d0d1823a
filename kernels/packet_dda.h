/* The DDA packet (TR_PACKET=8 with TRAVERSAL_DDA or TRAVERSAL_ROBUST, the host's default for those
 * walks): trace_closest for 8 consecutive rays per work-item (neighbours in a 16 x 16 pixel tile)
 * in the lanes of float8/int8 vectors. PoCL cannot vectorise the walk across work-items (its trip
 * count varies per ray); the explicit lanes get the 8-wide arithmetic back, and the lanes' loads
 * overlap. Each lane does exactly the one-ray walk's float operations in the same order, so hits
 * and counters are those of tr_walk bit for bit. Every pass of the loop gives each active lane one
 * step: a lane with triangles left in its cell tests the next ones (phase T, up to TR_TESTS), a lane
 * whose cell is done closes it, stops or advances and looks the next cell up (phase C, up to
 * TR_CSTEPS cells); a phase no lane needs is skipped. The walk's state is one tr_dda8 struct that
 * the steps below and those of dda_lanes.h (the lanes' start, phase T, the DDA step, which the
 * two-level grid's packet, packet_two_level.h, shares) update; after inlining it lives in
 * registers, as the loose variables did. */
#ifndef GRIDBENCH_PACKET_DDA_H
#define GRIDBENCH_PACKET_DDA_H
#include "dda_lanes.h"
#include "skip.h"
#include "trace_grid.h"

/* The reference ranges [K, Le) of the lanes in nl, their current cells looked up as 8-lane gathers
 * (masked lanes read index 0, which exists); the rank layout looks each lane up with tr_cell_range. */
inline __attribute__((always_inline)) void tr_dda8_lookup(tr_dda8 *p, int8 nl, __global const uint *restrict g0,
                                                          __global const uint *restrict g1,
                                                          __global const uint *restrict g2, int mx, int my) {
#if defined(LAYOUT_COMPRESSED)
    uint8 row = as_uint8(p->Cy) + (uint)my * as_uint8(p->Cz);
    uint8 c = as_uint8(p->Cx) + (uint)mx * row;
    c = nl ? c : (uint8)0;
    row = nl ? row : (uint8)0;
    uint8 wd = tr_gather8(g0, c >> 5u);
    int8 bit = nl & (((wd >> (c & 31u)) & 1u) != 0u);
    uint8 b = 0, e = 0;
    if (tr_any8(bit)) { /* then NH >= 1, so H[0] and H[1] exist */
        uint8 s = tr_gather8(g1, row) + as_uint8(p->Cx);
        s = bit ? s : (uint8)0;
        b = tr_gather8(g2, s);
        e = tr_gather8(g2, s + 1u);
        b = bit ? b : (uint8)0;
        e = bit ? e : (uint8)0;
    }
    p->K = nl ? b : p->K;
    p->Le = nl ? e : p->Le;
#elif defined(LAYOUT_UNCOMPRESSED) || defined(LAYOUT_COMPACT)
    uint8 c = as_uint8(p->Cx) + (uint)mx * (as_uint8(p->Cy) + (uint)my * as_uint8(p->Cz));
    c = nl ? c : (uint8)0;
#if defined(LAYOUT_UNCOMPRESSED)
    uint8 b = tr_gather8(g0, 2u * c), e = tr_gather8(g0, 2u * c + 1u);
#else
    uint8 b = tr_gather8(g0, c), e = tr_gather8(g0, c + 1u);
#endif
    p->K = nl ? b : p->K;
    p->Le = nl ? e : p->Le;
#else
#define TR_LOOKUP_LANE(l, j)                                                                     \
    if (nl.s##l) {                                                                               \
        uint b, e;                                                                               \
        tr_cell_range(g0, g1, g2, p->Cx.s##l, p->Cy.s##l, p->Cz.s##l, mx, my, &b, &e);           \
        p->K.s##l = b, p->Le.s##l = e;                                                           \
    }
    TR_LANES(TR_LOOKUP_LANE)
#undef TR_LOOKUP_LANE
#endif
#if defined(TR_RUNS)
    p->J = nl ? (uint8)0 : p->J; /* a new cell's reading starts at its first run's first id */
#endif
}

/* The lanes of nw whose new cell lies in an empty block jump to the block's last cell on their path
 * (tr_jump, operation for operation); returns the lanes that look a cell up. */
inline __attribute__((always_inline)) int8 tr_dda8_skip(tr_dda8 *p, int8 nw, __global const uint *restrict mb,
                                                        int mx, int my, int mz) {
#if defined(TR_SKIP)
    uint8 bi = (as_uint8(p->Cx) >> TR_SKIP) +
               tr_blocks(mx) * ((as_uint8(p->Cy) >> TR_SKIP) + tr_blocks(my) * (as_uint8(p->Cz) >> TR_SKIP));
    bi = nw ? bi : (uint8)0;
    uint8 bw = tr_gather8(mb, bi >> 5u);
    int8 emp = nw & (((bw >> (bi & 31u)) & 1u) == 0u);
    if (tr_any8(emp)) {
        int8 kx = tr_block_steps8(p->Cx, p->Sx, mx), ky = tr_block_steps8(p->Cy, p->Sy, my);
        int8 kz = tr_block_steps8(p->Cz, p->Sz, mz);
        float8 ex = tr_after8(p->Tnx, p->Tdx, kx), ey = tr_after8(p->Tny, p->Tdy, ky);
        float8 ez = tr_after8(p->Tnz, p->Tdz, kz);
        float8 te = tr_min8(tr_min8(ex, ey), ez);
        int8 xe = ex == te, ye = ~xe & (ey == te), ze = ~xe & ~ye;
        int8 jx = tr_crossings8(p->Tnx, p->Itdx, te, kx);
        int8 jy = tr_crossings8(p->Tny, p->Itdy, te, ky);
        int8 jz = tr_crossings8(p->Tnz, p->Itdz, te, kz);
        jx = emp ? (xe ? kx : jx) : (int8)0;
        jy = emp ? (ye ? ky : jy) : (int8)0;
        jz = emp ? (ze ? kz : jz) : (int8)0;
        p->Cx += p->Sx > 0 ? jx : -jx;
        p->Cy += p->Sy > 0 ? jy : -jy;
        p->Cz += p->Sz > 0 ? jz : -jz;
        p->Tnx = tr_after8(p->Tnx, p->Tdx, jx);
        p->Tny = tr_after8(p->Tny, p->Tdy, jy);
        p->Tnz = tr_after8(p->Tnz, p->Tdz, jz);
    }
    return nw & ~emp;
#else
    return nw;
#endif
}

/* One cell step of phase C for the lanes of mC (done with their cell): close the cell, stop, or
 * step to the next cell (tr_advance on lanes), skip empty blocks and look the new cell up. */
inline __attribute__((always_inline)) void tr_dda8_step(tr_dda8 *p, int8 mC, __global const float *restrict gp,
                                                        int mx, int my, int mz, __global const uint *restrict g0,
                                                        __global const uint *restrict g1,
                                                        __global const uint *restrict g2,
                                                        __global const uint *restrict mb) {
    float8 Tc = tr_min8(tr_min8(p->Tnx, p->Tny), p->Tnz);
    p->Tbest = (mC & p->Found) ? TR_RF(TR_R(p->Tb) + p->Rbest) : p->Tbest;
    int8 stop = mC & (((p->Prim >= 0) & (p->Tbest <= Tc)) | (Tc >= p->T1));
    int8 adv = mC & ~stop;
    int8 oob = tr_dda8_advance(p, adv, Tc, gp, mx, my, mz);
    p->Act &= ~(stop | oob);
    int8 nw = adv & ~oob;
    int8 nl = tr_dda8_skip(p, nw, mb, mx, my, mz);
    tr_dda8_lookup(p, nl, g0, g1, g2, mx, my);
    p->Cells -= as_uint8(nl);
    p->Found = nw ? (int8)0 : p->Found;
    p->Rmin = TR_RS(nw) ? TR_R(p->Tmin) - TR_R(p->Tb) : p->Rmin;
    p->Rbest = TR_RS(nw) ? TR_R(p->Tbest) - TR_R(p->Tb) : p->Rbest;
}

__kernel void trace_closest(__global const float *restrict org, __global const float *restrict dir,
                            __global const float *restrict tmin, __global const float *restrict tmax,
                            uint n, GRID_ARGS, __global float *restrict hit_t,
                            __global int *restrict hit_prim, __global float *restrict hit_u,
                            __global float *restrict hit_v, __global uint *restrict counters) {
    uint i0 = get_global_id(0) * 8u;
    if (i0 >= n)
        return;
    tr_dda8 p;
    tr_dda8_begin(&p, i0, n, org, dir, tmin, tmax, gp, mx, my, mz);
    int8 nl = tr_dda8_skip(&p, p.Act, mb, mx, my, mz);
    tr_dda8_lookup(&p, nl, g0, g1, g2, mx, my);
    p.Cells -= as_uint8(nl);
    p.Rmin = TR_R(p.Tmin) - TR_R(p.Tb);
    p.Rbest = TR_R(p.Tbest) - TR_R(p.Tb);
    while (tr_any8(p.Act)) {
        tr_dda8_phase_tests(&p, L, tris);
        for (int cs = 0; cs < TR_CSTEPS; cs++) {
            int8 mC = p.Act & (p.K >= p.Le);
            if (!tr_any8(mC))
                break;
            tr_dda8_step(&p, mC, gp, mx, my, mz, g0, g1, g2, mb);
        }
    }
    tr_store_lanes(i0, n, p.Prim, p.Tbest, p.Hu, p.Hv, p.Cells, p.Tests, (TRU)0, p.Tests, hit_t, hit_prim, hit_u, hit_v,
                   counters); /* one entry read per test, as tr_walk */
}

#endif

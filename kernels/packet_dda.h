/* The DDA packet (TR_PACKET=8 with TRAVERSAL_DDA or TRAVERSAL_ROBUST, the host's default for those
 * walks): trace_closest for 8 consecutive rays per work-item (neighbours in a 16 x 16 pixel tile)
 * in the lanes of float8/int8 vectors. PoCL cannot vectorise the walk across work-items (its trip
 * count varies per ray); the explicit lanes get the 8-wide arithmetic back, and the lanes' loads
 * overlap. Each lane does exactly the one-ray walk's float operations in the same order, so hits
 * and counters are those of tr_walk bit for bit. Every pass of the loop gives each active lane one
 * step: a lane with triangles left in its cell tests the next ones (phase T, up to TR_TESTS), a lane
 * whose cell is done closes it, stops or advances and looks the next cell up (phase C, up to
 * TR_CSTEPS cells); a phase no lane needs is skipped. The walk's state is one tr_dda8 struct that
 * the steps below update; after inlining it lives in registers, as the loose variables did. */
#ifndef GRIDBENCH_PACKET_DDA_H
#define GRIDBENCH_PACKET_DDA_H
#include "dda.h"
#include "intersect_lanes.h"
#include "lanes.h"
#include "skip.h"
#include "trace_grid.h"

#if TR_PACKET != 8 || !(defined(TRAVERSAL_DDA) || defined(TRAVERSAL_ROBUST))
#error "the DDA packet needs TR_PACKET=8 and TRAVERSAL_DDA or TRAVERSAL_ROBUST"
#endif
#ifndef TR_CSTEPS /* cell steps per pass: lanes in empty cells step on while others wait */
#define TR_CSTEPS 4
#endif
#ifndef TR_TESTS /* triangle tests per lane and pass of the packet loop, 1 or 2 */
#define TR_TESTS 2
#endif

/* The 8 lanes' walk: each lane's tr_ray (cell C, step S, crossings Tn, spacing Td and its inverse
 * Itd, exit T1, cell entry Tb), its reference range [K, Le) in the current cell, its closest hit so
 * far (Prim, Tbest, Hu, Hv; Rmin and Rbest are tmin and tbest from Tb, Found: a hit in this cell)
 * and its counters. Act: the lanes still walking. */
typedef struct {
    float8 Ox, Oy, Oz, Dx, Dy, Dz, Tmin, Tbest, T1, Tb, Tnx, Tny, Tnz, Tdx, Tdy, Tdz, Itdx, Itdy, Itdz;
    int8 Cx, Cy, Cz, Sx, Sy, Sz, Act;
#if defined(TRAVERSAL_ROBUST) /* tr_advance's plane positions need the step offsets and 1 / d */
    int8 Ox1, Oy1, Oz1;
    float8 Idx, Idy, Idz;
#endif
    tr_pre_lanes Pre;
    uint8 K, Le, Cells, Tests;
    int8 Prim, Found;
    float8 Hu, Hv;
    TRR Rmin, Rbest;
} tr_dda8;

/* Lane j starts as tr_begin leaves ray i0 + j (past n: a ray with an empty range, inactive). */
inline __attribute__((always_inline)) void tr_dda8_begin(tr_dda8 *p, uint i0, uint n,
                                                         __global const float *restrict org,
                                                         __global const float *restrict dir,
                                                         __global const float *restrict tmin,
                                                         __global const float *restrict tmax,
                                                         __global const float *restrict gp, int mx, int my,
                                                         int mz) {
#if defined(TRAVERSAL_ROBUST)
#define TR_ROBUST_LANE(l) p->Ox1.s##l = r.ox1, p->Oy1.s##l = r.oy1, p->Oz1.s##l = r.oz1, p->Idx.s##l = r.idx, \
                          p->Idy.s##l = r.idy, p->Idz.s##l = r.idz;
#else
#define TR_ROBUST_LANE(l)
#endif
#define TR_BEGIN_LANE(l, j)                                                                      \
    {                                                                                            \
        float o[3], d[3], tn, tx;                                                                \
        tr_ray r;                                                                                \
        bool ok = tr_lane_ray(i0 + j, n, org, dir, tmin, tmax, gp, mx, my, mz, o, d, &tn, &tx, &r); \
        p->Ox.s##l = o[0], p->Oy.s##l = o[1], p->Oz.s##l = o[2];                                 \
        p->Dx.s##l = d[0], p->Dy.s##l = d[1], p->Dz.s##l = d[2];                                 \
        p->Tmin.s##l = tn, p->Tbest.s##l = tx, p->T1.s##l = r.t1, p->Tb.s##l = r.tbase;          \
        p->Tnx.s##l = r.tnx, p->Tny.s##l = r.tny, p->Tnz.s##l = r.tnz;                           \
        p->Tdx.s##l = r.tdx, p->Tdy.s##l = r.tdy, p->Tdz.s##l = r.tdz;                           \
        p->Itdx.s##l = r.itdx, p->Itdy.s##l = r.itdy, p->Itdz.s##l = r.itdz;                     \
        TR_ROBUST_LANE(l)                                                                        \
        p->Cx.s##l = r.cx, p->Cy.s##l = r.cy, p->Cz.s##l = r.cz;                                 \
        p->Sx.s##l = r.sx, p->Sy.s##l = r.sy, p->Sz.s##l = r.sz;                                 \
        p->Act.s##l = ok ? -1 : 0;                                                               \
    }
    TR_LANES(TR_BEGIN_LANE)
#undef TR_BEGIN_LANE
#undef TR_ROBUST_LANE
    p->Pre = tr_setup_lanes(p->Dx, p->Dy, p->Dz);
    p->K = 0, p->Le = 0, p->Cells = 0, p->Tests = 0;
    p->Prim = -1, p->Found = 0;
    p->Hu = 0.0f, p->Hv = 0.0f;
}

/* p[ix] per lane. */
inline uint8 tr_gather8(__global const uint *restrict p, uint8 ix) {
    return (uint8)(p[ix.s0], p[ix.s1], p[ix.s2], p[ix.s3], p[ix.s4], p[ix.s5], p[ix.s6], p[ix.s7]);
}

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

/* tr_intersect (the compiled test) on 8 lanes for triangle L[kk] of each lane in m (masked lanes
 * read L[0]); returns the lanes that pass all but the t range test, their triangle ids in *tri. */
inline __attribute__((always_inline)) int8 tr_dda8_test(const tr_dda8 *p, int8 m, uint8 kk,
                                                        __global const uint *restrict L,
                                                        __global const float *restrict tris, uint8 *tri,
                                                        TRR *tt, float8 *uu, float8 *vv) {
    float8 Ax, Ay, Az, Bx, By, Bz, Qx, Qy, Qz;
#define TR_GATHER_LANE(l, j)                                                                     \
    {                                                                                            \
        uint t_ = L[kk.s##l];                                                                    \
        __global const float4 *w = (__global const float4 *)tris + 3 * (size_t)t_;               \
        float4 a_ = w[0], b_ = w[1], c_ = w[2];                                                  \
        tri->s##l = t_;                                                                          \
        Ax.s##l = a_.x, Ay.s##l = a_.y, Az.s##l = a_.z, Bx.s##l = b_.x, By.s##l = b_.y;          \
        Bz.s##l = b_.z, Qx.s##l = c_.x, Qy.s##l = c_.y, Qz.s##l = c_.z;                          \
    }
    TR_LANES(TR_GATHER_LANE)
#undef TR_GATHER_LANE
    return tr_test_lanes(m, Ax, Ay, Az, Bx, By, Bz, Qx, Qy, Qz, p->Ox, p->Oy, p->Oz, p->Dx, p->Dy, p->Dz, p->Tb,
                         &p->Pre, tt, uu, vv);
}

/* A passing test in [Rmin, Rbest), or at Rbest with a smaller triangle id, becomes the lane's
 * closest hit (tr_walk's rule); the lanes of m move to their next triangle. */
inline __attribute__((always_inline)) void tr_dda8_accept(tr_dda8 *p, int8 ok, TRR tt, float8 uu, float8 vv,
                                                          uint8 tri, int8 m) {
    ok &= TR_RM(tt >= p->Rmin) & (TR_RM(tt < p->Rbest) | (TR_RM(tt == p->Rbest) & (as_int8(tri) < p->Prim)));
    p->Rbest = TR_RS(ok) ? tt : p->Rbest;
    p->Prim = ok ? as_int8(tri) : p->Prim;
    p->Hu = ok ? uu : p->Hu;
    p->Hv = ok ? vv : p->Hv;
    p->Found |= ok;
    p->K -= as_uint8(m);
    p->Tests -= as_uint8(m);
}

/* Phase T: up to TR_TESTS triangles per lane with triangles left. The tests are independent (their
 * loads overlap) and applied in list order, so the hits are those of the one-by-one walk. */
inline __attribute__((always_inline)) void tr_dda8_phase_tests(tr_dda8 *p, __global const uint *restrict L,
                                                               __global const float *restrict tris) {
    int8 mT = p->Act & (p->K < p->Le);
    if (!tr_any8(mT))
        return;
    uint8 tri;
    TRR tt;
    float8 uu, vv;
    int8 ok = tr_dda8_test(p, mT, mT ? p->K : (uint8)0, L, tris, &tri, &tt, &uu, &vv);
#if TR_TESTS == 2
    int8 mT2 = mT & (p->K + 1u < p->Le);
    uint8 tri2;
    TRR tt2;
    float8 uu2, vv2;
    int8 ok2 = tr_dda8_test(p, mT2, mT2 ? p->K + 1u : (uint8)0, L, tris, &tri2, &tt2, &uu2, &vv2);
#endif
    tr_dda8_accept(p, ok, tt, uu, vv, tri, mT);
#if TR_TESTS == 2
    tr_dda8_accept(p, ok2, tt2, uu2, vv2, tri2, mT2);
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
    int8 mxs = adv & (p->Tnx == Tc);
    int8 mys = adv & ~mxs & (p->Tny == Tc);
    int8 mzs = adv & ~mxs & ~mys;
    p->Tb = adv ? Tc : p->Tb;
    p->Cx += mxs & p->Sx;
    p->Cy += mys & p->Sy;
    p->Cz += mzs & p->Sz;
    int8 oob = (mxs & (as_uint8(p->Cx) >= (uint)mx)) | (mys & (as_uint8(p->Cy) >= (uint)my)) |
               (mzs & (as_uint8(p->Cz) >= (uint)mz));
#if defined(TRAVERSAL_ROBUST) /* the crossing recomputed from the cell index */
    float8 Ax = (gp[GP_TRACE_LO] + convert_float8(p->Cx + p->Ox1) * gp[GP_TRACE_CELL] - p->Ox) * p->Idx;
    float8 Ay = (gp[GP_TRACE_LO + 1] + convert_float8(p->Cy + p->Oy1) * gp[GP_TRACE_CELL + 1] - p->Oy) * p->Idy;
    float8 Az = (gp[GP_TRACE_LO + 2] + convert_float8(p->Cz + p->Oz1) * gp[GP_TRACE_CELL + 2] - p->Oz) * p->Idz;
    p->Tnx = mxs ? (Ax > Tc ? Ax : Tc) : p->Tnx;
    p->Tny = mys ? (Ay > Tc ? Ay : Tc) : p->Tny;
    p->Tnz = mzs ? (Az > Tc ? Az : Tc) : p->Tnz;
#else
    p->Tnx = mxs ? p->Tnx + p->Tdx : p->Tnx;
    p->Tny = mys ? p->Tny + p->Tdy : p->Tny;
    p->Tnz = mzs ? p->Tnz + p->Tdz : p->Tnz;
#endif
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

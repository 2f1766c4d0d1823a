/* The DDA packets' lanes (TR_PACKET=8 with TRAVERSAL_DDA or TRAVERSAL_ROBUST): the state of 8 rays
 * walking a grid in the lanes of float8/int8 vectors and the steps both grids' DDA packets share,
 * each lane doing the one-ray walk's float operations in its order: the lanes' start (tr_begin per
 * lane), the 8-lane gather, the top grid's DDA step, and phase T, the triangle tests of the lanes
 * with triangles left in their cell (up to TR_TESTS a pass) under the one-ray walks' rule (the least
 * (t, id) wins). packet_dda.h is the one-level grid's packet over them, packet_two_level.h the
 * two-level grid's. */
#ifndef GRIDBENCH_DDA_LANES_H
#define GRIDBENCH_DDA_LANES_H
#include "dda.h"
#include "intersect_lanes.h"
#include "lanes.h"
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
#if defined(TRAVERSAL_ROBUST) || defined(LAYOUT_TWO_LEVEL) /* the planes' crossings: step offsets, 1 / d */
    int8 Ox1, Oy1, Oz1;
    float8 Idx, Idy, Idz;
#endif
    tr_pre_lanes Pre;
    uint8 K, Le, Cells, Tests;
#if defined(TR_RUNS)
    uint8 J; /* ids read of the run word K (tr_ref_next's j) */
#endif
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
#if defined(TRAVERSAL_ROBUST) || defined(LAYOUT_TWO_LEVEL)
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
#if defined(TR_RUNS)
    p->J = 0;
#endif
    p->Prim = -1, p->Found = 0;
    p->Hu = 0.0f, p->Hv = 0.0f;
}

/* p[ix] per lane. */
inline uint8 tr_gather8(__global const uint *restrict p, uint8 ix) {
    return (uint8)(p[ix.s0], p[ix.s1], p[ix.s2], p[ix.s3], p[ix.s4], p[ix.s5], p[ix.s6], p[ix.s7]);
}

/* The top grid's step of the lanes of adv (tr_advance on lanes, the branch order of the one-ray
 * walks: x, then y, then z on equal crossings) out of the cell they leave at Tc, which becomes their
 * entry Tb; returns the lanes that stepped out of the grid. */
inline __attribute__((always_inline)) int8 tr_dda8_advance(tr_dda8 *p, int8 adv, float8 Tc,
                                                           __global const float *restrict gp, int mx, int my,
                                                           int mz) {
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
    return oob;
}

/* The next triangle id of each lane in m (tr_ref_next per lane: the lanes of m move on; the others
 * read id 0, which exists, and stay). */
inline __attribute__((always_inline)) uint8 tr_dda8_next(tr_dda8 *p, int8 m, __global const uint *restrict L) {
    uint8 tri = 0;
#if defined(TR_RUNS)
#define TR_NEXT_LANE(l, j)                                                                       \
    if (m.s##l) {                                                                                \
        uint k_ = p->K.s##l, j_ = p->J.s##l;                                                     \
        tri.s##l = tr_ref_next(L, &k_, &j_);                                                     \
        p->K.s##l = k_, p->J.s##l = j_;                                                          \
    }
#else
#if TR_ABLATE >= 3
#define TR_NEXT_LANE(l, j) tri.s##l = m.s##l ? p->K.s##l : 0u;
#else
#define TR_NEXT_LANE(l, j) tri.s##l = L[m.s##l ? p->K.s##l : 0u];
#endif
#endif
    TR_LANES(TR_NEXT_LANE)
#undef TR_NEXT_LANE
#if !defined(TR_RUNS)
    p->K -= as_uint8(m);
#endif
    return tri;
}

/* tr_intersect (the compiled test) on 8 lanes for the triangles ids of the lanes in m; returns the
 * lanes that pass all but the t range test. */
inline __attribute__((always_inline)) int8 tr_dda8_test(const tr_dda8 *p, int8 m, uint8 ids,
                                                        __global const float *restrict tris, TRR *tt,
                                                        float8 *uu, float8 *vv) {
    float8 Ax, Ay, Az, Bx, By, Bz, Qx, Qy, Qz;
#define TR_GATHER_LANE(l, j)                                                                     \
    {                                                                                            \
        float4 a_, b_, c_;                                                                       \
        tr_corners(tris, ids.s##l, &a_, &b_, &c_);                                               \
        Ax.s##l = a_.x, Ay.s##l = a_.y, Az.s##l = a_.z, Bx.s##l = b_.x, By.s##l = b_.y;          \
        Bz.s##l = b_.z, Qx.s##l = c_.x, Qy.s##l = c_.y, Qz.s##l = c_.z;                          \
    }
    TR_LANES(TR_GATHER_LANE)
#undef TR_GATHER_LANE
    return tr_test_lanes(m, Ax, Ay, Az, Bx, By, Bz, Qx, Qy, Qz, p->Ox, p->Oy, p->Oz, p->Dx, p->Dy, p->Dz, p->Tb,
                         &p->Pre, tt, uu, vv);
}

/* A passing test in [Rmin, Rbest), or at Rbest with a smaller triangle id, becomes the lane's
 * closest hit (tr_walk's rule); the lanes of m count a test. */
inline __attribute__((always_inline)) void tr_dda8_accept(tr_dda8 *p, int8 ok, TRR tt, float8 uu, float8 vv,
                                                          uint8 tri, int8 m) {
    ok &= TR_RM(tt >= p->Rmin) & (TR_RM(tt < p->Rbest) | (TR_RM(tt == p->Rbest) & (as_int8(tri) < p->Prim)));
    p->Rbest = TR_RS(ok) ? tt : p->Rbest;
    p->Prim = ok ? as_int8(tri) : p->Prim;
    p->Hu = ok ? uu : p->Hu;
    p->Hv = ok ? vv : p->Hv;
    p->Found |= ok;
    p->Tests -= as_uint8(m);
}

/* Phase T: up to TR_TESTS triangles per lane with triangles left. The tests are independent (their
 * loads overlap) and applied in list order, so the hits are those of the one-by-one walk. */
inline __attribute__((always_inline)) void tr_dda8_phase_tests(tr_dda8 *p, __global const uint *restrict L,
                                                               __global const float *restrict tris) {
    int8 mT = p->Act & (p->K < p->Le);
    if (!tr_any8(mT))
        return;
    uint8 tri = tr_dda8_next(p, mT, L);
#if TR_TESTS == 2
    int8 mT2 = mT & (p->K < p->Le);
    uint8 tri2 = tr_dda8_next(p, mT2, L);
#endif
    TRR tt;
    float8 uu, vv;
    int8 ok = tr_dda8_test(p, mT, tri, tris, &tt, &uu, &vv);
#if TR_TESTS == 2
    TRR tt2;
    float8 uu2, vv2;
    int8 ok2 = tr_dda8_test(p, mT2, tri2, tris, &tt2, &uu2, &vv2);
#endif
    tr_dda8_accept(p, ok, tt, uu, vv, tri, mT);
#if TR_TESTS == 2
    tr_dda8_accept(p, ok2, tt2, uu2, vv2, tri2, mT2);
#endif
}

#endif

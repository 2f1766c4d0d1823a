/* The slice walk's packet (slices.h, and slices_two_level.h over the two-level grid): the state of
 * TR_PACKET coherent rays that walk a grid's K-slices together, and the steps both walks share: the
 * lanes' entry (tr_slices_begin), the cell rectangle covering the live segments of a slice (tr_rect),
 * the test of kept candidates against all live lanes (tr_slices_test_kept), the permuted axes
 * (tr_xyz) and the first slice (tr_slices_first). Moved here from slices.h unchanged, so the
 * one-level slice walk compiles to the same code. */
#ifndef GRIDBENCH_SLICE_PACKET_H
#define GRIDBENCH_SLICE_PACKET_H
#include "dda.h"
#include "intersect_lanes.h"
#include "lanes.h"
#include "trace_grid.h"
#include "trace_math.h"

#if !defined(TRAVERSAL_SLICES) || (TR_PACKET != 8 && TR_PACKET != 16)
#error "the slice walk needs TRAVERSAL_SLICES and TR_PACKET=8 or 16"
#endif

#define TR_BATCH 32 /* candidates per cull pass (faster than one at a time: docs/RESULTS.md) */
#define TR_RECT 16  /* cells per lookup pass of the boxed cull (their references prefetched together) */
#define TR_KEEP 64  /* survivors of the boxed cull per test pass (their triangles prefetched as kept) */


/* The packet: each lane's ray (O, D, its t range [Tmin, Tbest) and grid interval [T0, T1]), the
 * lanes still walking (Act), each lane's closest hit so far (Prim, Tbest, Hu, Hv) and counters, and
 * the current slice's test state: the lanes' segment starts Tb, tmin and tbest from there (Rmin,
 * Rbest), the lanes that found a hit in it (Found) and the live lanes as counter increments. */
typedef struct {
    TRF Ox, Oy, Oz, Dx, Dy, Dz, Tmin, Tbest, T0, T1;
    TRI Act;
    tr_pre_lanes Pre;
    TRU Cells, Tests, Entries;
    TRI Prim;
    TRF Hu, Hv;
    TRF Tb;
    TRR Rmin, Rbest;
    TRI Found;
    TRU live;
} tr_slices;

/* Lane j starts as tr_begin leaves ray i0 + j; an inactive lane gets a zero direction. */
inline __attribute__((always_inline)) void tr_slices_begin(tr_slices *p, uint i0, uint n,
                                                           __global const float *restrict org,
                                                           __global const float *restrict dir,
                                                           __global const float *restrict tmin,
                                                           __global const float *restrict tmax,
                                                           __global const float *restrict gp, int mx, int my,
                                                           int mz) {
    TRF Px, Py, Pz; /* the unmasked directions, from which the test's set-up is made */
#define TR_BEGIN_LANE(l, j)                                                                      \
    {                                                                                            \
        float o[3], d[3], tn, tx;                                                                \
        tr_ray r;                                                                                \
        bool ok = tr_lane_ray(i0 + j, n, org, dir, tmin, tmax, gp, mx, my, mz, o, d, &tn, &tx, &r); \
        p->Ox.s##l = o[0], p->Oy.s##l = o[1], p->Oz.s##l = o[2];                                 \
        p->Dx.s##l = ok ? d[0] : 0.0f, p->Dy.s##l = ok ? d[1] : 0.0f, p->Dz.s##l = ok ? d[2] : 0.0f; \
        Px.s##l = d[0], Py.s##l = d[1], Pz.s##l = d[2];                                          \
        p->Tmin.s##l = tn, p->Tbest.s##l = tx;                                                   \
        p->T0.s##l = ok ? r.tbase : 0.0f, p->T1.s##l = ok ? r.t1 : 0.0f;                         \
        p->Act.s##l = ok ? -1 : 0;                                                               \
    }
    TR_SLANES(TR_BEGIN_LANE)
#undef TR_BEGIN_LANE
    p->Pre = tr_setup_lanes(Px, Py, Pz);
    p->Cells = 0, p->Tests = 0, p->Entries = 0;
    p->Prim = -1;
    p->Hu = 0.0f, p->Hv = 0.0f;
}

/* The (u, v) cell rectangle [*u0, *u1] x [*v0, *v1] covering the segments [a, b] of the lanes in
 * seg; the axis parameters are lo, 1 / cell, cell and cells per axis. */
inline void tr_rect(TRI seg, TRF a, TRF b, TRF oU, TRF dU, TRF oV, TRF dV, float loU,
                    float ivU, float csU, int mU, float loV, float ivV, float csV, int mV, int *u0, int *u1,
                    int *v0, int *v1, float4 *ext) {
    TRF ua = oU + a * dU, ub = oU + b * dU, va = oV + a * dV, vb = oV + b * dV;
    TRF ulo = ua < ub ? ua : ub, uhi = ua < ub ? ub : ua, vlo = va < vb ? va : vb, vhi = va < vb ? vb : va;
    float umin = tr_hmin(seg ? ulo : (TRF)TR_INF), umax = tr_hmax(seg ? uhi : (TRF)(-TR_INF));
    float vmin = tr_hmin(seg ? vlo : (TRF)TR_INF), vmax = tr_hmax(seg ? vhi : (TRF)(-TR_INF));
    float eu = csU * (1.0f / 64.0f), ev = csV * (1.0f / 64.0f);
    *ext = (float4)(umin - eu, umax + eu, vmin - ev, vmax + ev);

    *u0 = tr_cell(umin - eu, loU, ivU, mU);
    *u1 = tr_cell(umax + eu, loU, ivU, mU);
    *v0 = tr_cell(vmin - ev, loV, ivV, mV);
    *v1 = tr_cell(vmax + ev, loV, ivV, mV);
}

/* Tests the kept candidates keep[0, nk) against the live lanes; a passing test in [Rmin, Rbest), or
 * at Rbest with a smaller id, becomes the lane's closest hit (tr_walk's rule). */
inline __attribute__((always_inline)) void tr_slices_test_kept(tr_slices *p, const uint *keep, uint nk,
                                                               __global const float *restrict tris) {
    for (uint j = 0; j < nk; j++) {
        uint tri = keep[j];
        float4 a, b, c;
        tr_corners(tris, tri, &a, &b, &c);
        TRR tt;
        TRF uu, vv;
        p->Tests += p->live;
        TRI ok = tr_test_lanes(p->Act, (TRF)a.x, (TRF)a.y, (TRF)a.z, (TRF)b.x, (TRF)b.y, (TRF)b.z, (TRF)c.x,
                               (TRF)c.y, (TRF)c.z, p->Ox, p->Oy, p->Oz, p->Dx, p->Dy, p->Dz, p->Tb, &p->Pre, &tt,
                               &uu, &vv);
        ok &= TR_RM(tt >= p->Rmin) & (TR_RM(tt < p->Rbest) | (TR_RM(tt == p->Rbest) & ((int)tri < p->Prim)));
        p->Rbest = TR_RS(ok) ? tt : p->Rbest;
        p->Prim = ok ? (TRI)(int)tri : p->Prim;
        p->Hu = ok ? uu : p->Hu;
        p->Hv = ok ? vv : p->Hv;
        p->Found |= ok;
    }
}

/* tr_slices_test_kept on survivors of a cull that read no corners (the boxed and binned
 * references): each kept triangle's vertices are requested before any is tested, since an indexed
 * triangle's corners are two dependent loads (ids, then vertices) and on a large mesh both miss. */
inline __attribute__((always_inline)) void tr_slices_fetch_and_test_kept(tr_slices *p, const uint *keep, uint nk,
                                                                         __global const float *restrict tris) {
#if defined(TR_INDEXED)
    for (uint j = 0; j < nk; j++)
        tr_prefetch_corners(tris, keep[j]);
#endif
    tr_slices_test_kept(p, keep, nk, tris);
}

/* The box [*bLo, *bHi] (x, y, z; w: -1 and 1) of a slice [kLo, kHi] along K, widened by ek, around
 * the segments' (u, v) extent ext (tr_rect: u0, u1, v0, v1, already widened); U = K + 1 mod 3. */
inline void tr_slice_box(int K, int U, float kLo, float kHi, float ek, float4 ext, float4 *bLo, float4 *bHi) {
    float4 lo, hi;
    lo.x = K == 0 ? kLo : (U == 0 ? ext.s0 : ext.s2);
    hi.x = K == 0 ? kHi : (U == 0 ? ext.s1 : ext.s3);
    lo.y = K == 1 ? kLo : (U == 1 ? ext.s0 : ext.s2);
    hi.y = K == 1 ? kHi : (U == 1 ? ext.s1 : ext.s3);
    lo.z = K == 2 ? kLo : (U == 2 ? ext.s0 : ext.s2);
    hi.z = K == 2 ? kHi : (U == 2 ? ext.s1 : ext.s3);
    lo.x -= K == 0 ? ek : 0.0f, lo.y -= K == 1 ? ek : 0.0f, lo.z -= K == 2 ? ek : 0.0f;
    hi.x += K == 0 ? ek : 0.0f, hi.y += K == 1 ? ek : 0.0f, hi.z += K == 2 ? ek : 0.0f;
    lo.w = -1.0f, hi.w = 1.0f;
    *bLo = lo, *bHi = hi;
}

/* Tests the candidates of L[lb, le) (tr_ref_next) of a cell whose bounds meet the box [bLo, bHi] (w: -1 and 1)
 * against the live lanes, in chunks: a branch-free pass keeps those whose bounds meet the box,
 * then the survivors are tested (predictable branches only). */
inline __attribute__((always_inline)) void tr_slices_test_range(tr_slices *p, uint lb, uint le, float4 bLo,
                                                                float4 bHi, __global const uint *restrict L,
                                                                __global const float *restrict tris) {
    for (uint k = lb, j = 0; k < le;) {
        uint keep[TR_BATCH], nk = 0, b = 0;
        for (; b < TR_BATCH && k < le; b++) {
            uint tri = tr_ref_next(L, &k, &j);
            float4 lo4, hi4;
            tr_tri_bounds(tris, tri, &lo4, &hi4);
            int4 out = (hi4 < bLo) | (lo4 > bHi);
            int2 o2 = out.lo | out.hi;
            keep[nk] = tri;
            nk += (o2.x | o2.y) == 0 ? 1u : 0u;
        }
        p->Entries += p->live * b; /* ids read, so run words count as the ids they hold */
        tr_slices_test_kept(p, keep, nk, tris);
    }
}

/* Cell (k, u, v) of the permuted axes (K, U = K + 1, V = K + 2, mod 3) as x, y, z. */
inline int3 tr_xyz(int K, int k, int u, int v) {
    return (int3)(K == 0 ? k : (K == 1 ? v : u), K == 0 ? u : (K == 1 ? k : v), K == 0 ? v : (K == 1 ? u : k));
}

/* The packet's frame, shared by both grids' slice walks: K, the dominant axis of its summed direction,
 * U = K + 1 and V = K + 2 (mod 3); up when every live ray moves up along K (sK = 1), else down
 * (sK = -1); per axis its cells (m), lower bound, cell size and 1 / cell size (lo, cs, iv); the lanes'
 * origins and directions along the three axes and 1 / dK (0 on inactive lanes). */
typedef struct {
    int K, U, V, sK, mK, mU, mV;
    bool up;
    float loK, csK, ivK, loU, csU, ivU, loV, csV, ivV;
    TRF oK, oU, oV, dK, dU, dV, idK;
} tr_slice_frame;

/* The frame of packet p; false when its live rays do not all move the same way along K (such a
 * packet is traced one ray at a time, and f is then incomplete). */
inline __attribute__((always_inline)) bool tr_slice_frame_of(const tr_slices *p, __global const float *restrict gp,
                                                             int mx, int my, int mz, tr_slice_frame *f) {
    float ax = tr_hsum(p->Dx), ay = tr_hsum(p->Dy), az = tr_hsum(p->Dz);
    ax = ax < 0.0f ? -ax : ax, ay = ay < 0.0f ? -ay : ay, az = az < 0.0f ? -az : az;
    const int K = (ax >= ay && ax >= az) ? 0 : (ay >= az ? 1 : 2), U = K == 2 ? 0 : K + 1, V = U == 2 ? 0 : U + 1;
    TRF dK = tr_pickv(p->Dx, p->Dy, p->Dz, K);
    bool up = !TR_ANY(p->Act & (dK <= 0.0f)), down = !TR_ANY(p->Act & (dK >= 0.0f));
    if (!up && !down)
        return false;
    f->K = K, f->U = U, f->V = V, f->up = up, f->sK = up ? 1 : -1;
    f->mK = K == 0 ? mx : (K == 1 ? my : mz), f->mU = U == 0 ? mx : (U == 1 ? my : mz);
    f->mV = V == 0 ? mx : (V == 1 ? my : mz);
    f->loK = gp[GP_TRACE_LO + K], f->csK = gp[GP_TRACE_CELL + K], f->ivK = gp[GP_TRACE_INV + K];
    f->loU = gp[GP_TRACE_LO + U], f->csU = gp[GP_TRACE_CELL + U], f->ivU = gp[GP_TRACE_INV + U];
    f->loV = gp[GP_TRACE_LO + V], f->csV = gp[GP_TRACE_CELL + V], f->ivV = gp[GP_TRACE_INV + V];
    f->oK = tr_pickv(p->Ox, p->Oy, p->Oz, K), f->oU = tr_pickv(p->Ox, p->Oy, p->Oz, U);
    f->oV = tr_pickv(p->Ox, p->Oy, p->Oz, V);
    f->dK = dK, f->dU = tr_pickv(p->Dx, p->Dy, p->Dz, U), f->dV = tr_pickv(p->Dx, p->Dy, p->Dz, V);
    f->idK = p->Act ? 1.0f / dK : (TRF)0.0f;
    return true;
}

/* The first slice: the earliest entry slice of a live lane (walking up: the lowest). */
inline __attribute__((always_inline)) int tr_slices_first(const tr_slices *p, TRF oK, TRF dK, float loK, float ivK,
                                                          int mK, bool up) {
    int kFirst = up ? mK - 1 : 0;
#define TR_FIRST_LANE(l, j)                                                                      \
    if (p->Act.s##l) {                                                                           \
        int c_ = tr_cell(oK.s##l + p->T0.s##l * dK.s##l, loK, ivK, mK);                          \
        kFirst = up ? (c_ < kFirst ? c_ : kFirst) : (c_ > kFirst ? c_ : kFirst);                 \
    }
    TR_SLANES(TR_FIRST_LANE)
#undef TR_FIRST_LANE
    return kFirst;
}

#endif

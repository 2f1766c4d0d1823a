/* Ray tracing through the grids, and shading (harness/trace/).
 *
 * trace_closest: one work-item per ray (or per 8 rays, TR_PACKET below); a 3D DDA from the ray's entry into the grid box visits
 * cells in t order, tests every triangle of each non-empty cell and keeps the closest hit over
 * all tested triangles. The walk ends only when that hit lies inside the current cell's t
 * interval (t <= the cell's exit), so a hit found in an earlier cell but lying beyond it can
 * never hide a closer one in a later cell. Equal t resolves to the smaller triangle id (a cell's
 * closest hit is the least (t, id) over its triangles and the best so far), so the hits do not
 * depend on the order of a cell's references, which INSERTINDICES's atomics leave to chance: the
 * same rays give the same hits on every run and layout. Writes t (INFINITY on a miss), prim (-1), u, v and
 * the counters (cells visited, triangles tested). The mesh is the flat triangle array tris
 * (TR_TRI = 12 floats per triangle: v0, v1, v2 as float4; harness/trace/tracer.py flat_triangles).
 *
 * Effects (EFFECT_SHADOWS, EFFECT_AO) compile in their ray generators and the any-hit walk
 * trace_occlusion; without them none of that code exists in the program.
 *
 * Grid parameters gp: lo[3], hi[3], inv_cell[3], cell[3] (harness/trace/tracer.py GRID_PARAMS);
 * mb: the block bits of empty-space skipping (TR_SKIP, below), a one-word dummy without it. */
#include "trace.h"

#define GP_LO 0
#define GP_HI 3
#define GP_INV 6
#define GP_CELL 9

#define GRID_ARGS                                                                               \
    __global const float *restrict gp, int mx, int my, int mz, __global const uint *restrict g0, \
        __global const uint *restrict g1, __global const uint *restrict g2,                      \
        __global const uint *restrict L, __global const float *restrict tris,                    \
        __global const uint *restrict mb, __global const uint *restrict rb

/* Traversal variants, one walk (tr_walk) with the step chosen at compile time:
 *   TRAVERSAL_DDA     Amanatides-Woo as in the paper: the first plane crossing per axis from the
 *                     entry cell, then t_next += t_delta per step (float error accumulates along
 *                     long walks, so near cell edges and corners the axis order can go wrong).
 *   TRAVERSAL_ROBUST  each next crossing is recomputed from the integer cell index (the plane's
 *                     position lo + i * cell, no accumulated error) and clamped to be no earlier
 *                     than the current cell's entry, so the walk never steps backwards in t and
 *                     every cell interval [tbase, tc] is well ordered. */
#if defined(TRAVERSAL_DDA) || defined(TRAVERSAL_SLICES) /* slices: tr_walk is its fallback */
#define TR_ADVANCE(tn, c, o1, lo, cs, o, id, td, tc) ((tn) + (td))
#elif defined(TRAVERSAL_ROBUST)
#define TR_ADVANCE(tn, c, o1, lo, cs, o, id, td, tc) tr_max(((lo) + (float)((c) + (o1)) * (cs) - (o)) * (id), (tc))
#else
#error "define a traversal variant (TRAVERSAL_DDA, TRAVERSAL_ROBUST)"
#endif

/* A ray's walk state at its entry cell: the cell, the step and the first plane crossing per axis
 * (tn*), the crossing spacing (td*) and the t range [tbase, t1] inside the grid box. */
typedef struct {
    int cx, cy, cz, sx, sy, sz, ox1, oy1, oz1;
    float idx, idy, idz, tdx, tdy, tdz, tnx, tny, tnz, tbase, t1;
    float itdx, itdy, itdz; /* 1 / td (0 for a zero component), for the block jump of TR_SKIP */
} tr_ray;

/* False (and a zeroed state) when the ray has a non-finite component or misses the grid box in
 * [tmin, tmax]. */
inline __attribute__((always_inline)) bool tr_begin(float ox, float oy, float oz, float dx, float dy, float dz, float tmin,
                     float tmax, __global const float *restrict gp, int mx, int my, int mz, tr_ray *r) {
    r->cx = r->cy = r->cz = r->sx = r->sy = r->sz = r->ox1 = r->oy1 = r->oz1 = 0;
    r->idx = r->idy = r->idz = r->tdx = r->tdy = r->tdz = r->tnx = r->tny = r->tnz = r->tbase = r->t1 = 0.0f;
    r->itdx = r->itdy = r->itdz = 0.0f;
    if (!(tr_finite(ox) && tr_finite(oy) && tr_finite(oz) && tr_finite(dx) && tr_finite(dy) &&
          tr_finite(dz)))
        return false;
    float lox = gp[GP_LO], loy = gp[GP_LO + 1], loz = gp[GP_LO + 2];
    float tn, tf, a, b;
    tr_slab(ox, dx, lox, gp[GP_HI], &tn, &tf);
    tr_slab(oy, dy, loy, gp[GP_HI + 1], &a, &b);
    tn = tr_max(tn, a);
    tf = tr_min(tf, b);
    tr_slab(oz, dz, loz, gp[GP_HI + 2], &a, &b);
    tn = tr_max(tn, a);
    tf = tr_min(tf, b);
    float t0 = tr_max(tn, tmin), t1 = tr_min(tf, tmax);
    if (!(t0 <= t1))
        return false;

    /* Entry cell; an axis with zero direction keeps the origin's coordinate exactly. */
    float csx = gp[GP_CELL], csy = gp[GP_CELL + 1], csz = gp[GP_CELL + 2];
    int cx = tr_cell(dx == 0.0f ? ox : ox + t0 * dx, lox, gp[GP_INV], mx);
    int cy = tr_cell(dy == 0.0f ? oy : oy + t0 * dy, loy, gp[GP_INV + 1], my);
    int cz = tr_cell(dz == 0.0f ? oz : oz + t0 * dz, loz, gp[GP_INV + 2], mz);

    /* First plane crossing per axis from the plane position; zero components never step. */
    float idx = dx == 0.0f ? 0.0f : 1.0f / dx;
    float idy = dy == 0.0f ? 0.0f : 1.0f / dy;
    float idz = dz == 0.0f ? 0.0f : 1.0f / dz;
    int ox1 = dx > 0.0f ? 1 : 0, oy1 = dy > 0.0f ? 1 : 0, oz1 = dz > 0.0f ? 1 : 0;
    r->cx = cx;
    r->cy = cy;
    r->cz = cz;
    r->sx = dx > 0.0f ? 1 : -1;
    r->sy = dy > 0.0f ? 1 : -1;
    r->sz = dz > 0.0f ? 1 : -1;
    r->ox1 = ox1;
    r->oy1 = oy1;
    r->oz1 = oz1;
    r->idx = idx;
    r->idy = idy;
    r->idz = idz;
    r->tdx = dx == 0.0f ? TR_INF : csx * (idx < 0.0f ? -idx : idx);
    r->tdy = dy == 0.0f ? TR_INF : csy * (idy < 0.0f ? -idy : idy);
    r->tdz = dz == 0.0f ? TR_INF : csz * (idz < 0.0f ? -idz : idz);
    r->itdx = dx == 0.0f ? 0.0f : 1.0f / r->tdx;
    r->itdy = dy == 0.0f ? 0.0f : 1.0f / r->tdy;
    r->itdz = dz == 0.0f ? 0.0f : 1.0f / r->tdz;
    float tbase = tr_finite(t0) ? t0 : 0.0f;
    float tnx = dx == 0.0f ? TR_INF : (lox + (float)(cx + ox1) * csx - ox) * idx;
    float tny = dy == 0.0f ? TR_INF : (loy + (float)(cy + oy1) * csy - oy) * idy;
    float tnz = dz == 0.0f ? TR_INF : (loz + (float)(cz + oz1) * csz - oz) * idz;
#if defined(TRAVERSAL_ROBUST)
    tnx = tr_max(tnx, tbase);
    tny = tr_max(tny, tbase);
    tnz = tr_max(tnz, tbase);
#endif
    r->tnx = tnx;
    r->tny = tny;
    r->tnz = tnz;
    r->tbase = tbase;
    r->t1 = t1;
    return true;
}

/* Empty-space skipping (TR_SKIP = log2 of a block's edge in cells; a variant beyond the paper,
 * for the DDA walk and the slice walk, trace_slices.h, which checks whole block layers). mb has one bit per block of 2^TR_SKIP x 2^TR_SKIP x 2^TR_SKIP cells, set
 * when any cell of the block is non-empty (kernel block_bits, built from the layout's own cell
 * lookup, so every layout gets the same bits and the same hits). A walk that enters a cell of an
 * empty block jumps, without looking any cell up, to the block's last cell on its path: each axis
 * advances by the number of its plane crossings that come before the block's exit (the first
 * crossing that leaves the block), so the next ordinary DDA step leaves the block. The crossings
 * after a jump are tn + j * td instead of j additions of td: the same planes, rounded once.
 * Without TR_SKIP mb is a one-word dummy and none of this is compiled. */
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
    int kx = tr_block_steps(r->cx, r->sx, mx), ky = tr_block_steps(r->cy, r->sy, my), kz = tr_block_steps(r->cz, r->sz, mz);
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
#endif

/* Returns the closest hit's triangle id (or, with any_hit, the first found) or -1. any_hit is a
 * compile-time constant at every call site, so each kernel gets its own specialised loop. */
inline int tr_walk(float ox, float oy, float oz, float dx, float dy, float dz, float tmin,
                   float tmax, GRID_ARGS, const bool any_hit, float *t_out, float *u_out,
                   float *v_out, uint *cells_out, uint *tests_out) {
    uint cells = 0, tests = 0;
    int prim = -1;
    float tbest = tmax, hu = 0.0f, hv = 0.0f;
    *cells_out = 0;
    *tests_out = 0;
    tr_ray r;
    if (!tr_begin(ox, oy, oz, dx, dy, dz, tmin, tmax, gp, mx, my, mz, &r))
        return -1;
    float lox = gp[GP_LO], loy = gp[GP_LO + 1], loz = gp[GP_LO + 2];
    float csx = gp[GP_CELL], csy = gp[GP_CELL + 1], csz = gp[GP_CELL + 2];
    int cx = r.cx, cy = r.cy, cz = r.cz, sx = r.sx, sy = r.sy, sz = r.sz;
    int ox1 = r.ox1, oy1 = r.oy1, oz1 = r.oz1;
    float idx = r.idx, idy = r.idy, idz = r.idz, tdx = r.tdx, tdy = r.tdy, tdz = r.tdz;
    float tnx = r.tnx, tny = r.tny, tnz = r.tnz, tbase = r.tbase, t1 = r.t1;
    tr_pre pre;
    tr_setup(dx, dy, dz, &pre);

    /* Each cell's triangles are intersected from the ray's point at the cell entry, tbase: the
     * same ray, but |origin - vertex| is then about a cell, not the camera distance, which keeps
     * Moller-Trumbore's barycentric rounding (~ ulp * |s| / triangle size) small enough that rays
     * through shared edges do not slip between two triangles. All triangles of one cell share
     * that origin, which is what the watertight test needs. */
    for (;;) {
        float tc = tr_min(tr_min(tnx, tny), tnz);
        uint lb = 0, le = 0;
#if defined(TR_SKIP)
        if (!tr_block_set(mb, cx, cy, cz, mx, my)) {
            r.cx = cx, r.cy = cy, r.cz = cz, r.tnx = tnx, r.tny = tny, r.tnz = tnz;
            tc = tr_jump(&r, mx, my, mz);
            cx = r.cx, cy = r.cy, cz = r.cz, tnx = r.tnx, tny = r.tny, tnz = r.tnz;
        } else
#endif
        {
            tr_cell_range(g0, g1, g2, cx, cy, cz, mx, my, &lb, &le);
            cells++;
        }
        if (lb < le) {
            TR_REAL tb = tbase;
            TR_REAL rmin = (TR_REAL)tmin - tb, rbest = (TR_REAL)tbest - tb;
            bool found = false;
            for (uint k = lb; k < le; k++) {
                uint tri = L[k];
                TR_REAL tt;
                float uu, vv;
                tests++;
                if (tr_intersect(ox, oy, oz, tb, dx, dy, dz, &pre, tris, tri, rmin, rbest, (int)tri < prim, &tt, &uu, &vv)) {
                    prim = (int)tri;
                    found = true;
                    rbest = tt;
                    hu = uu;
                    hv = vv;
                    if (any_hit)
                        break;
                }
            }
            tbest = found ? (float)(tb + rbest) : tbest;
        }
        if (prim >= 0 && (any_hit || tbest <= tc))
            break;
        if (tc >= t1)
            break;
        tbase = tc;
        if (tnx == tc) {
            cx += sx;
            if ((uint)cx >= (uint)mx)
                break;
            tnx = TR_ADVANCE(tnx, cx, ox1, lox, csx, ox, idx, tdx, tc);
        } else if (tny == tc) {
            cy += sy;
            if ((uint)cy >= (uint)my)
                break;
            tny = TR_ADVANCE(tny, cy, oy1, loy, csy, oy, idy, tdy, tc);
        } else {
            cz += sz;
            if ((uint)cz >= (uint)mz)
                break;
            tnz = TR_ADVANCE(tnz, cz, oz1, loz, csz, oz, idz, tdz, tc);
        }
    }
    *cells_out = cells;
    *tests_out = tests;
    *t_out = tbest;
    *u_out = hu;
    *v_out = hv;
    return prim;
}

/* trace_closest's work for ray i alone: tr_walk, then its hit record and counters. */
inline void tr_trace_one(uint i, __global const float *restrict org, __global const float *restrict dir,
                         __global const float *restrict tmin, __global const float *restrict tmax, GRID_ARGS,
                         __global float *restrict hit_t, __global int *restrict hit_prim,
                         __global float *restrict hit_u, __global float *restrict hit_v,
                         __global uint *restrict counters) {
    float t, u, v;
    uint cells, tests;
    int prim = tr_walk(org[3 * i], org[3 * i + 1], org[3 * i + 2], dir[3 * i], dir[3 * i + 1],
                       dir[3 * i + 2], tmin[i], tmax[i], gp, mx, my, mz, g0, g1, g2, L, tris, mb, rb,
                       false, &t, &u, &v, &cells, &tests);
    hit_t[i] = prim >= 0 ? t : TR_INF;
    hit_prim[i] = prim;
    hit_u[i] = prim >= 0 ? u : 0.0f;
    hit_v[i] = prim >= 0 ? v : 0.0f;
    counters[2 * i] = cells;
    counters[2 * i + 1] = tests;
}

/* Helpers of the packet kernels: a statement per lane, any() without the builtin (a call on PoCL,
 * see trace.h), an 8-lane min. */
#define TR_LANES(X) X(0, 0) X(1, 1) X(2, 2) X(3, 3) X(4, 4) X(5, 5) X(6, 6) X(7, 7) /* (component, index) */
inline bool tr_any8(int8 m) {
    int4 a = m.lo | m.hi;
    int2 b = a.lo | a.hi;
    return (b.x | b.y) != 0;
}
inline float8 tr_min8(float8 a, float8 b) { return a < b ? a : b; }
/* tr_intersect (INTERSECT_MT) on the lanes of a packet, operation for operation, as statements
 * that end with `ok` (lanes of m that pass all but the t range test) declared and t, u, v
 * written to tt, uu, vv. The corners are vectors when each lane has its own triangle (the DDA
 * packet) or floats when the packet shares one (the slice walk: the edges are then formed once and
 * broadcast); V and M are the lanes' float and mask types; the ray is Ox.., Dx.., Tb. */
#define TR_MT_LANES(V, M, ax, ay, az, bx, by, bz, cx, cy, cz, m, tt, uu, vv)                      \
    V e1x_ = (V)((bx) - (ax)), e1y_ = (V)((by) - (ay)), e1z_ = (V)((bz) - (az));                   \
    V e2x_ = (V)((cx) - (ax)), e2y_ = (V)((cy) - (ay)), e2z_ = (V)((cz) - (az));                   \
    V px_ = Dy * e2z_ - Dz * e2y_, py_ = Dz * e2x_ - Dx * e2z_, pz_ = Dx * e2y_ - Dy * e2x_;       \
    V det_ = e1x_ * px_ + e1y_ * py_ + e1z_ * pz_;                                                 \
    M ok = (m) & ((det_ > (float)MT_DET_EPS) | (det_ < -(float)MT_DET_EPS));                        \
    V inv_ = 1.0f / det_;                                                                        \
    V sx_ = (Ox - (ax)) + Tb * Dx, sy_ = (Oy - (ay)) + Tb * Dy, sz_ = (Oz - (az)) + Tb * Dz;       \
    V u_ = (sx_ * px_ + sy_ * py_ + sz_ * pz_) * inv_;                                             \
    ok &= (u_ >= -(float)MT_EPS) & (u_ <= 1.0f + (float)MT_EPS);                                 \
    V qx_ = sy_ * e1z_ - sz_ * e1y_, qy_ = sz_ * e1x_ - sx_ * e1z_, qz_ = sx_ * e1y_ - sy_ * e1x_;  \
    V v_ = (Dx * qx_ + Dy * qy_ + Dz * qz_) * inv_;                                                \
    ok &= (v_ >= -(float)MT_EPS) & (u_ + v_ <= 1.0f + (float)MT_EPS);                            \
    tt = (e2x_ * qx_ + e2y_ * qy_ + e2z_ * qz_) * inv_;                                            \
    uu = u_;                                                                                     \
    vv = v_;

/* A packet lane's ray i and its walk state (tr_begin); past n a ray with an empty t range, which
 * tr_begin rejects with a zeroed state. */
inline __attribute__((always_inline)) bool tr_lane_ray(uint i, uint n, __global const float *restrict org,
                                                       __global const float *restrict dir,
                                                       __global const float *restrict tmin,
                                                       __global const float *restrict tmax,
                                                       __global const float *restrict gp, int mx, int my, int mz,
                                                       float *o, float *d, float *tn, float *tx, tr_ray *r) {
    o[0] = o[1] = o[2] = d[0] = d[1] = d[2] = 0.0f;
    *tn = 0.0f, *tx = -1.0f;
    if (i < n) {
        o[0] = org[3 * i], o[1] = org[3 * i + 1], o[2] = org[3 * i + 2];
        d[0] = dir[3 * i], d[1] = dir[3 * i + 1], d[2] = dir[3 * i + 2];
        *tn = tmin[i], *tx = tmax[i];
    }
    return tr_begin(o[0], o[1], o[2], d[0], d[1], d[2], *tn, *tx, gp, mx, my, mz, r);
}
/* A packet kernel's end: lane l (ray i0 + j) writes its hit record from Prim, Tbest, Hu, Hv and
 * its counters from Cells, Tests. */
#define TR_STORE(l, j)                                                                           \
    if (i0 + j < n) {                                                                            \
        uint i = i0 + j;                                                                         \
        bool h = Prim.s##l >= 0;                                                                 \
        hit_t[i] = h ? Tbest.s##l : TR_INF;                                                      \
        hit_prim[i] = Prim.s##l;                                                                 \
        hit_u[i] = h ? Hu.s##l : 0.0f;                                                           \
        hit_v[i] = h ? Hv.s##l : 0.0f;                                                           \
        counters[2 * i] = Cells.s##l;                                                            \
        counters[2 * i + 1] = Tests.s##l;                                                        \
    }

#if defined(TR_PACKET)
#include "trace_lanes.h"
#endif
#if defined(TRAVERSAL_SLICES)
#include "trace_slices.h"
#elif defined(TR_PACKET)
/* Packet variant (TR_PACKET=8, the host's default for dda and robust): one work-item traces 8
 * consecutive rays (neighbours in a 16 x 16 pixel tile) in the lanes of float8/int8 vectors.
 * PoCL cannot vectorise across work-items here (the walk's trip count varies per ray, so it runs
 * one ray at a time); the explicit lanes get the 8-wide arithmetic back, and the lanes' loads
 * overlap. Each lane does exactly the scalar walk's float operations in the same order, so the
 * hits and counters are those of tr_walk bit for bit. Every pass of the loop gives each active
 * lane one step: a lane with triangles left in its cell tests the next one (phase T), a lane
 * whose cell is done closes it, stops or advances to the next cell and looks its range up
 * (phase C); a phase no lane needs is skipped. Lanes are int8 masks (-1 / 0). */
#if TR_PACKET != 8 || !(defined(TRAVERSAL_DDA) || defined(TRAVERSAL_ROBUST))
#error "TR_PACKET=8 needs TRAVERSAL_DDA or TRAVERSAL_ROBUST"
#endif
#ifndef TR_CSTEPS /* cell steps per pass: lanes in empty cells step on while others wait */
#define TR_CSTEPS 4
#endif

#ifndef TR_TESTS /* triangle tests per lane and pass of the packet loop, 1 or 2 */
#define TR_TESTS 2
#endif

/* tr_intersect (the compiled variant) on 8 lanes, operation for operation, for triangle L[kk] of
 * each lane in m (masked lanes read L[0]); returns the lanes that pass all but the t range test,
 * whose t, u, v and triangle id are written out. */
inline __attribute__((always_inline)) int8 tr_test8(int8 m, uint8 kk, __global const uint *restrict L, __global const float *restrict tris,
                   float8 Ox, float8 Oy, float8 Oz, float8 Dx, float8 Dy, float8 Dz, float8 Tb,
                   const tr_pre_lanes *pre, uint8 *tri_out, TRR *tt_out, float8 *uu_out, float8 *vv_out) {
    uint8 tri;
    float8 Ax, Ay, Az, Bx, By, Bz, Qx, Qy, Qz;
#define TR_GATHER(l, j)                                                                           \
    {                                                                                            \
        uint t_ = L[kk.s##l];                                                                    \
        __global const float4 *w = (__global const float4 *)tris + 3 * (size_t)t_;               \
        float4 a_ = w[0], b_ = w[1], c_ = w[2];                                                  \
        tri.s##l = t_;                                                                           \
        Ax.s##l = a_.x, Ay.s##l = a_.y, Az.s##l = a_.z, Bx.s##l = b_.x, By.s##l = b_.y;          \
        Bz.s##l = b_.z, Qx.s##l = c_.x, Qy.s##l = c_.y, Qz.s##l = c_.z;                          \
    }
    TR_LANES(TR_GATHER)
#undef TR_GATHER
#if defined(INTERSECT_MT)
    TR_MT_LANES(float8, int8, Ax, Ay, Az, Bx, By, Bz, Qx, Qy, Qz, m, *tt_out, *uu_out, *vv_out)
#else
    int8 ok = tr_test_lanes(m, Ax, Ay, Az, Bx, By, Bz, Qx, Qy, Qz, Ox, Oy, Oz, Dx, Dy, Dz, Tb, pre, tt_out, uu_out, vv_out);
#endif
    *tri_out = tri;
    return ok;
}

__kernel void trace_closest(__global const float *restrict org, __global const float *restrict dir,
                            __global const float *restrict tmin, __global const float *restrict tmax,
                            uint n, GRID_ARGS, __global float *restrict hit_t,
                            __global int *restrict hit_prim, __global float *restrict hit_u,
                            __global float *restrict hit_v, __global uint *restrict counters) {
    uint i0 = get_global_id(0) * 8u;
    if (i0 >= n)
        return;
    float8 Ox, Oy, Oz, Dx, Dy, Dz, Tmin, Tbest, T1, Tb, Tnx, Tny, Tnz, Tdx, Tdy, Tdz, Itdx, Itdy, Itdz;
    int8 Cx, Cy, Cz, Sx, Sy, Sz, Act;
#if defined(TRAVERSAL_ROBUST) /* TR_ADVANCE's plane positions need the step offsets and 1 / d */
    int8 Ox1, Oy1, Oz1;
    float8 Idx, Idy, Idz;
#define TR_ROBUST_LANE(l) Ox1.s##l = r.ox1, Oy1.s##l = r.oy1, Oz1.s##l = r.oz1, Idx.s##l = r.idx, Idy.s##l = r.idy, Idz.s##l = r.idz;
#else
#define TR_ROBUST_LANE(l)
#endif
#define TR_SETUP(l, j)                                                                           \
    {                                                                                            \
        float o[3], d[3], tn, tx;                                                                \
        tr_ray r;                                                                                \
        bool ok = tr_lane_ray(i0 + j, n, org, dir, tmin, tmax, gp, mx, my, mz, o, d, &tn, &tx, &r); \
        Ox.s##l = o[0], Oy.s##l = o[1], Oz.s##l = o[2], Dx.s##l = d[0], Dy.s##l = d[1], Dz.s##l = d[2]; \
        Tmin.s##l = tn, Tbest.s##l = tx, T1.s##l = r.t1, Tb.s##l = r.tbase;                      \
        Tnx.s##l = r.tnx, Tny.s##l = r.tny, Tnz.s##l = r.tnz;                                    \
        Tdx.s##l = r.tdx, Tdy.s##l = r.tdy, Tdz.s##l = r.tdz;                                    \
        Itdx.s##l = r.itdx, Itdy.s##l = r.itdy, Itdz.s##l = r.itdz;                              \
        TR_ROBUST_LANE(l)                                                                        \
        Cx.s##l = r.cx, Cy.s##l = r.cy, Cz.s##l = r.cz, Sx.s##l = r.sx, Sy.s##l = r.sy, Sz.s##l = r.sz; \
        Act.s##l = ok ? -1 : 0;                                                                  \
        TR_PRE_LANE(Pre, l, d[0], d[1], d[2])                                                    \
    }
    tr_pre_lanes Pre;
    TR_LANES(TR_SETUP)
#undef TR_SETUP
    uint8 K = 0, Le = 0, Cells = 0, Tests = 0;
    int8 Prim = -1, Found = 0;
    float8 Hu = 0.0f, Hv = 0.0f;
/* Cell ranges of the lanes in nw as 8-lane gathers (masked lanes read index 0, which exists);
 * the rank layout looks each lane up with tr_cell_range. */
#define TR_G8(p, ix) ((uint8)((p)[(ix).s0], (p)[(ix).s1], (p)[(ix).s2], (p)[(ix).s3], (p)[(ix).s4], (p)[(ix).s5], (p)[(ix).s6], (p)[(ix).s7]))
#if defined(LAYOUT_COMPRESSED)
#define TR_LOOKUP_ALL                                                                            \
    {                                                                                            \
        uint8 row_ = as_uint8(Cy) + (uint)my * as_uint8(Cz);                                     \
        uint8 c_ = as_uint8(Cx) + (uint)mx * row_;                                               \
        c_ = nl ? c_ : (uint8)0;                                                                 \
        row_ = nl ? row_ : (uint8)0;                                                             \
        uint8 wd_ = TR_G8(g0, c_ >> 5u);                                                         \
        int8 bit_ = nl & (((wd_ >> (c_ & 31u)) & 1u) != 0u);                                     \
        uint8 b_ = 0, e_ = 0;                                                                    \
        if (tr_any8(bit_)) { /* then NH >= 1, so H[0] and H[1] exist */                          \
            uint8 s_ = TR_G8(g1, row_) + as_uint8(Cx);                                           \
            s_ = bit_ ? s_ : (uint8)0;                                                           \
            b_ = TR_G8(g2, s_);                                                                  \
            e_ = TR_G8(g2, s_ + 1u);                                                             \
            b_ = bit_ ? b_ : (uint8)0;                                                           \
            e_ = bit_ ? e_ : (uint8)0;                                                           \
        }                                                                                        \
        K = nl ? b_ : K;                                                                         \
        Le = nl ? e_ : Le;                                                                       \
    }
#elif defined(LAYOUT_UNCOMPRESSED) || defined(LAYOUT_COMPACT)
#if defined(LAYOUT_UNCOMPRESSED)
#define TR_CELL_B(c) (2u * (c))
#define TR_CELL_E(c) (2u * (c) + 1u)
#else
#define TR_CELL_B(c) (c)
#define TR_CELL_E(c) ((c) + 1u)
#endif
#define TR_LOOKUP_ALL                                                                            \
    {                                                                                            \
        uint8 c_ = as_uint8(Cx) + (uint)mx * (as_uint8(Cy) + (uint)my * as_uint8(Cz));           \
        c_ = nl ? c_ : (uint8)0;                                                                 \
        uint8 b_ = TR_G8(g0, TR_CELL_B(c_)), e_ = TR_G8(g0, TR_CELL_E(c_));                      \
        K = nl ? b_ : K;                                                                         \
        Le = nl ? e_ : Le;                                                                       \
    }
#else
#define TR_LOOKUP(l, j)                                                                           \
    if (nl.s##l) {                                                                               \
        uint b, e;                                                                               \
        tr_cell_range(g0, g1, g2, Cx.s##l, Cy.s##l, Cz.s##l, mx, my, &b, &e);                    \
        K.s##l = b, Le.s##l = e;                                                                 \
    }
#define TR_LOOKUP_ALL TR_LANES(TR_LOOKUP)
#endif
/* TR_SKIP on 8 lanes (tr_jump, operation for operation): the lanes of nw whose new cell lies in
 * an empty block jump to the block's last cell on their path; nl: the lanes that look a cell up. */
#if defined(TR_SKIP)
#define TR_F8(k) convert_float8(k)
#define TR_AFTER8(tn, td, k) ((k) > 0 ? (tn) + TR_F8(k) * (td) : (tn))
#define TR_CROSS8(tn, itd, te, k, j)                                                             \
    {                                                                                            \
        float8 q_ = ((te) - (tn)) * (itd);                                                       \
        q_ = q_ < TR_F8(k) ? q_ : TR_F8(k);                                                      \
        int8 j_ = convert_int8(q_) + 1;                                                          \
        j_ = j_ < (k) ? j_ : (k);                                                                \
        j = (tn) < (te) ? j_ : (int8)0;                                                          \
    }
#define TR_STEPS8(C, S, m, k)                                                                    \
    {                                                                                            \
        int8 b0_ = ((C) >> TR_SKIP) << TR_SKIP;                                                  \
        int8 b1_ = (b0_ + TR_B < (m) ? b0_ + TR_B : (int8)(m)) - 1;                              \
        k = (S) > 0 ? b1_ - (C) : (C) - b0_;                                                     \
    }
#define TR_SKIP_EMPTY                                                                            \
    {                                                                                            \
        uint8 bi_ = (as_uint8(Cx) >> TR_SKIP) + tr_blocks(mx) * ((as_uint8(Cy) >> TR_SKIP) +     \
                                                                 tr_blocks(my) * (as_uint8(Cz) >> TR_SKIP)); \
        bi_ = nw ? bi_ : (uint8)0;                                                               \
        uint8 bw_ = TR_G8(mb, bi_ >> 5u);                                                        \
        int8 emp_ = nw & (((bw_ >> (bi_ & 31u)) & 1u) == 0u);                                    \
        if (tr_any8(emp_)) {                                                                     \
            int8 kx_, ky_, kz_, jx_, jy_, jz_;                                                   \
            TR_STEPS8(Cx, Sx, mx, kx_)                                                           \
            TR_STEPS8(Cy, Sy, my, ky_)                                                           \
            TR_STEPS8(Cz, Sz, mz, kz_)                                                           \
            float8 ex_ = TR_AFTER8(Tnx, Tdx, kx_), ey_ = TR_AFTER8(Tny, Tdy, ky_), ez_ = TR_AFTER8(Tnz, Tdz, kz_); \
            float8 te_ = tr_min8(tr_min8(ex_, ey_), ez_);                                        \
            int8 xe_ = ex_ == te_, ye_ = ~xe_ & (ey_ == te_), ze_ = ~xe_ & ~ye_;                 \
            TR_CROSS8(Tnx, Itdx, te_, kx_, jx_)                                                  \
            TR_CROSS8(Tny, Itdy, te_, ky_, jy_)                                                  \
            TR_CROSS8(Tnz, Itdz, te_, kz_, jz_)                                                  \
            jx_ = emp_ ? (xe_ ? kx_ : jx_) : (int8)0;                                            \
            jy_ = emp_ ? (ye_ ? ky_ : jy_) : (int8)0;                                            \
            jz_ = emp_ ? (ze_ ? kz_ : jz_) : (int8)0;                                            \
            Cx += Sx > 0 ? jx_ : -jx_;                                                           \
            Cy += Sy > 0 ? jy_ : -jy_;                                                           \
            Cz += Sz > 0 ? jz_ : -jz_;                                                           \
            Tnx = TR_AFTER8(Tnx, Tdx, jx_);                                                      \
            Tny = TR_AFTER8(Tny, Tdy, jy_);                                                      \
            Tnz = TR_AFTER8(Tnz, Tdz, jz_);                                                      \
        }                                                                                        \
        nl = nw & ~emp_;                                                                         \
    }
#else
#define TR_SKIP_EMPTY nl = nw;
#endif
    {
        int8 nw = Act, nl;
        TR_SKIP_EMPTY
        TR_LOOKUP_ALL
        Cells -= as_uint8(nl);
    }
    TRR Rmin = TR_R(Tmin) - TR_R(Tb), Rbest = TR_R(Tbest) - TR_R(Tb);
    while (tr_any8(Act)) {
        int8 mT = Act & (K < Le);
        if (tr_any8(mT)) {
            /* Up to TR_TESTS triangles per lane and pass: the tests are independent (their loads
             * overlap), and their results are applied in list order, so the hits are those of the
             * one-by-one walk. */
            uint8 tri;
            TRR tt;
            float8 uu, vv;
            int8 ok = tr_test8(mT, mT ? K : (uint8)0, L, tris, Ox, Oy, Oz, Dx, Dy, Dz, Tb, &Pre, &tri, &tt, &uu, &vv);
#if TR_TESTS == 2
            int8 mT2 = mT & (K + 1u < Le);
            uint8 tri2;
            TRR tt2;
            float8 uu2, vv2;
            int8 ok2 = tr_test8(mT2, mT2 ? K + 1u : (uint8)0, L, tris, Ox, Oy, Oz, Dx, Dy, Dz, Tb, &Pre, &tri2, &tt2, &uu2, &vv2);
#endif
/* A passing test in [Rmin, Rbest), or at Rbest with a smaller triangle id, becomes the lane's
 * closest hit (tr_walk's rule); the lane moves to its next triangle. */
#define TR_ACCEPT(ok, tt, uu, vv, tri, m)                                                        \
    {                                                                                            \
        ok &= TR_RM(tt >= Rmin) & (TR_RM(tt < Rbest) | (TR_RM(tt == Rbest) & (as_int8(tri) < Prim))); \
        Rbest = TR_RS(ok) ? tt : Rbest;                                                          \
        Prim = ok ? as_int8(tri) : Prim;                                                         \
        Hu = ok ? uu : Hu;                                                                       \
        Hv = ok ? vv : Hv;                                                                       \
        Found |= ok;                                                                             \
        K -= as_uint8(m);                                                                        \
        Tests -= as_uint8(m);                                                                    \
    }
            TR_ACCEPT(ok, tt, uu, vv, tri, mT)
#if TR_TESTS == 2
            TR_ACCEPT(ok2, tt2, uu2, vv2, tri2, mT2)
#endif
#undef TR_ACCEPT
        }
        for (int cs = 0; cs < TR_CSTEPS; cs++) {
            int8 mC = Act & (K >= Le);
            if (!tr_any8(mC))
                break;
            float8 Tc = tr_min8(tr_min8(Tnx, Tny), Tnz);
            Tbest = (mC & Found) ? TR_RF(TR_R(Tb) + Rbest) : Tbest;
            int8 stop = mC & (((Prim >= 0) & (Tbest <= Tc)) | (Tc >= T1));
            int8 adv = mC & ~stop;
            int8 mxs = adv & (Tnx == Tc);
            int8 mys = adv & ~mxs & (Tny == Tc);
            int8 mzs = adv & ~mxs & ~mys;
            Tb = adv ? Tc : Tb;
            Cx += mxs & Sx;
            Cy += mys & Sy;
            Cz += mzs & Sz;
            int8 oob = (mxs & (as_uint8(Cx) >= (uint)mx)) | (mys & (as_uint8(Cy) >= (uint)my)) |
                       (mzs & (as_uint8(Cz) >= (uint)mz));
#if defined(TRAVERSAL_ROBUST) /* TR_ADVANCE on lanes: the crossing recomputed from the cell index */
            float8 Ax_ = (gp[GP_LO] + convert_float8(Cx + Ox1) * gp[GP_CELL] - Ox) * Idx;
            float8 Ay_ = (gp[GP_LO + 1] + convert_float8(Cy + Oy1) * gp[GP_CELL + 1] - Oy) * Idy;
            float8 Az_ = (gp[GP_LO + 2] + convert_float8(Cz + Oz1) * gp[GP_CELL + 2] - Oz) * Idz;
            Tnx = mxs ? (Ax_ > Tc ? Ax_ : Tc) : Tnx;
            Tny = mys ? (Ay_ > Tc ? Ay_ : Tc) : Tny;
            Tnz = mzs ? (Az_ > Tc ? Az_ : Tc) : Tnz;
#else
            Tnx = mxs ? Tnx + Tdx : Tnx;
            Tny = mys ? Tny + Tdy : Tny;
            Tnz = mzs ? Tnz + Tdz : Tnz;
#endif
            Act &= ~(stop | oob);
            int8 nw = adv & ~oob, nl;
            TR_SKIP_EMPTY
            TR_LOOKUP_ALL
            Cells -= as_uint8(nl);
            Found = nw ? (int8)0 : Found;
            Rmin = TR_RS(nw) ? TR_R(Tmin) - TR_R(Tb) : Rmin;
            Rbest = TR_RS(nw) ? TR_R(Tbest) - TR_R(Tb) : Rbest;
        }
    }
#undef TR_LOOKUP
#undef TR_LOOKUP_ALL
    TR_LANES(TR_STORE)
}
#else
__kernel void trace_closest(__global const float *restrict org, __global const float *restrict dir,
                            __global const float *restrict tmin, __global const float *restrict tmax,
                            uint n, GRID_ARGS, __global float *restrict hit_t,
                            __global int *restrict hit_prim, __global float *restrict hit_u,
                            __global float *restrict hit_v, __global uint *restrict counters) {
    uint i = get_global_id(0);
    if (i < n)
        tr_trace_one(i, org, dir, tmin, tmax, gp, mx, my, mz, g0, g1, g2, L, tris, mb, rb, hit_t, hit_prim,
                     hit_u, hit_v, counters);
}
#endif

/* ---------------------------------------------------------------- shading */

/* Unit geometric normal of triangle prim, turned to face against the ray direction. */
inline void tr_facing_normal(__global const float *tris, int prim, float dx, float dy, float dz,
                             float *nx, float *ny, float *nz) {
    __global const float *w = tris + TR_TRI * (size_t)prim;
    float ax = w[0], ay = w[1], az = w[2];
    float e1x = w[4] - ax, e1y = w[5] - ay, e1z = w[6] - az;
    float e2x = w[8] - ax, e2y = w[9] - ay, e2z = w[10] - az;
    float x = e1y * e2z - e1z * e2y, y = e1z * e2x - e1x * e2z, z = e1x * e2y - e1y * e2x;
    float len2 = x * x + y * y + z * z;
    float s = len2 > 0.0f ? rsqrt(len2) : 0.0f;
    if (x * dx + y * dy + z * dz > 0.0f)
        s = -s;
    *nx = x * s;
    *ny = y * s;
    *nz = z * s;
}

#if defined(EFFECT_SHADOWS) || defined(EFFECT_AO)
__kernel void trace_occlusion(__global const float *restrict org, __global const float *restrict dir,
                              __global const float *restrict tmin, __global const float *restrict tmax,
                              uint n, GRID_ARGS, __global uchar *restrict occluded,
                              __global uint *restrict counters) {
    uint i = get_global_id(0);
    if (i >= n)
        return;
    float t, u, v;
    uint cells, tests;
    int prim = tr_walk(org[3 * i], org[3 * i + 1], org[3 * i + 2], dir[3 * i], dir[3 * i + 1],
                       dir[3 * i + 2], tmin[i], tmax[i], gp, mx, my, mz, g0, g1, g2, L, tris, mb, rb,
                       true, &t, &u, &v, &cells, &tests);
    occluded[i] = prim >= 0 ? 1 : 0;
    counters[2 * i] = cells;
    counters[2 * i + 1] = tests;
}

/* Secondary ray origin: the hit point moved off the surface along the facing normal by `offset`
 * (a fixed fraction of the scene diagonal, set by the host). Misses get an empty t range. */
inline bool tr_hit_frame(__global const float *org, __global const float *dir,
                         __global const float *hit_t, __global const int *hit_prim,
                         __global const float *tris, uint i,
                         float offset, float *p, float *nrm) {
    int prim = hit_prim[i];
    if (prim < 0)
        return false;
    float dx = dir[3 * i], dy = dir[3 * i + 1], dz = dir[3 * i + 2], t = hit_t[i];
    tr_facing_normal(tris, prim, dx, dy, dz, &nrm[0], &nrm[1], &nrm[2]);
    p[0] = org[3 * i] + t * dx + offset * nrm[0];
    p[1] = org[3 * i + 1] + t * dy + offset * nrm[1];
    p[2] = org[3 * i + 2] + t * dz + offset * nrm[2];
    return true;
}
#endif

#if defined(EFFECT_SHADOWS)
/* One shadow ray per primary ray towards the point light; direction unnormalised, t in [0, 1). */
__kernel void make_shadow_rays(__global const float *restrict org, __global const float *restrict dir,
                               __global const float *restrict hit_t, __global const int *restrict hit_prim,
                               __global const float *restrict tris,
                               uint n, float lx, float ly, float lz, float offset,
                               __global float *restrict sorg, __global float *restrict sdir,
                               __global float *restrict stmin, __global float *restrict stmax) {
    uint i = get_global_id(0);
    if (i >= n)
        return;
    float p[3], nrm[3];
    bool hit = tr_hit_frame(org, dir, hit_t, hit_prim, tris, i, offset, p, nrm);
    sorg[3 * i] = hit ? p[0] : 0.0f;
    sorg[3 * i + 1] = hit ? p[1] : 0.0f;
    sorg[3 * i + 2] = hit ? p[2] : 0.0f;
    sdir[3 * i] = hit ? lx - p[0] : 0.0f;
    sdir[3 * i + 1] = hit ? ly - p[1] : 0.0f;
    sdir[3 * i + 2] = hit ? lz - p[2] : 0.0f;
    stmin[i] = 0.0f;
    stmax[i] = hit ? 0.9999f : -1.0f;
}
#endif

#if defined(EFFECT_AO)
#ifndef AO_SAMPLES
#error "EFFECT_AO needs AO_SAMPLES"
#endif
inline uint tr_hash(uint x) {
    x ^= x >> 16;
    x *= 0x7feb352du;
    x ^= x >> 15;
    x *= 0x846ca68bu;
    x ^= x >> 16;
    return x;
}

/* AO_SAMPLES cosine-weighted rays per primary ray in the hemisphere of the facing normal,
 * t in [0, radius); ray i * AO_SAMPLES + k. Deterministic (hash of the ray and sample index). */
__kernel void make_ao_rays(__global const float *restrict org, __global const float *restrict dir,
                           __global const float *restrict hit_t, __global const int *restrict hit_prim,
                           __global const float *restrict tris,
                           uint n, float radius, float offset, uint seed,
                           __global float *restrict aorg, __global float *restrict adir,
                           __global float *restrict atmin, __global float *restrict atmax) {
    uint i = get_global_id(0);
    if (i >= n)
        return;
    float p[3], nrm[3];
    bool hit = tr_hit_frame(org, dir, hit_t, hit_prim, tris, i, offset, p, nrm);
    /* Orthonormal basis (Frisvad / Duff et al.) around the normal. */
    float sign = nrm[2] >= 0.0f ? 1.0f : -1.0f;
    float a = -1.0f / (sign + nrm[2]);
    float b = nrm[0] * nrm[1] * a;
    float t1x = 1.0f + sign * nrm[0] * nrm[0] * a, t1y = sign * b, t1z = -sign * nrm[0];
    float t2x = b, t2y = sign + nrm[1] * nrm[1] * a, t2z = -nrm[1];
    for (uint k = 0; k < AO_SAMPLES; k++) {
        uint j = i * AO_SAMPLES + k;
        uint h1 = tr_hash(j ^ seed), h2 = tr_hash(h1 + 0x9e3779b9u);
        float r1 = (float)(h1 >> 8) * (1.0f / 16777216.0f), r2 = (float)(h2 >> 8) * (1.0f / 16777216.0f);
        float r = sqrt(r1), phi = 6.2831853f * r2;
        float x = r * cos(phi), y = r * sin(phi), z = sqrt(tr_max(0.0f, 1.0f - r1));
        aorg[3 * j] = hit ? p[0] : 0.0f;
        aorg[3 * j + 1] = hit ? p[1] : 0.0f;
        aorg[3 * j + 2] = hit ? p[2] : 0.0f;
        adir[3 * j] = x * t1x + y * t2x + z * nrm[0];
        adir[3 * j + 1] = x * t1y + y * t2y + z * nrm[1];
        adir[3 * j + 2] = x * t1z + y * t2z + z * nrm[2];
        atmin[j] = 0.0f;
        atmax[j] = hit ? radius : -1.0f;
    }
}
#endif

/* Diffuse shading as in the paper: albedo * (ambient + (1 - ambient) * max(0, n . l)) with the
 * geometric normal facing the viewer and a point light; declared effects multiply in shadow
 * visibility (direct term) and the unoccluded AO fraction (ambient term). RGBA8, gamma 2. */
__kernel void shade_diffuse(__global const float *restrict org, __global const float *restrict dir,
                            __global const float *restrict hit_t, __global const int *restrict hit_prim,
                            __global const float *restrict tris,
                            uint n, float lx, float ly, float lz, float ambient,
#if defined(EFFECT_SHADOWS)
                            __global const uchar *restrict shadowed,
#endif
#if defined(EFFECT_AO)
                            __global const uchar *restrict ao_occluded,
#endif
                            __global uchar4 *restrict rgba) {
    uint i = get_global_id(0);
    if (i >= n)
        return;
    int prim = hit_prim[i];
    if (prim < 0) {
        rgba[i] = (uchar4)(40, 44, 56, 255);
        return;
    }
    float dx = dir[3 * i], dy = dir[3 * i + 1], dz = dir[3 * i + 2], t = hit_t[i];
    float nx, ny, nz;
    tr_facing_normal(tris, prim, dx, dy, dz, &nx, &ny, &nz);
    float px = org[3 * i] + t * dx, py = org[3 * i + 1] + t * dy, pz = org[3 * i + 2] + t * dz;
    float wx = lx - px, wy = ly - py, wz = lz - pz;
    float w2 = wx * wx + wy * wy + wz * wz;
    float cosl = w2 > 0.0f ? (nx * wx + ny * wy + nz * wz) * rsqrt(w2) : 1.0f;
    float direct = (1.0f - ambient) * tr_max(cosl, 0.0f);
    float amb = ambient;
#if defined(EFFECT_SHADOWS)
    direct = shadowed[i] ? 0.0f : direct;
#endif
#if defined(EFFECT_AO)
    uint occ = 0;
    for (uint k = 0; k < AO_SAMPLES; k++)
        occ += ao_occluded[i * AO_SAMPLES + k];
    float open = 1.0f - (float)occ / (float)AO_SAMPLES;
    amb = ambient * (0.25f + 0.75f * open) * 2.0f;
    direct *= 0.5f + 0.5f * open;
#endif
    float c = tr_min(0.85f * (amb + direct), 1.0f);
    float g = sqrt(c);
    uchar r = (uchar)(255.0f * g + 0.5f), gg = (uchar)(250.0f * g + 0.5f), bb = (uchar)(238.0f * g + 0.5f);
    rgba[i] = (uchar4)(r, gg, bb, 255);
}

#if defined(TR_REFBOX)
/* The boxed references rb of TR_REFBOX (trace_slices.h), one work-item per x-row of cells: for
 * reference j of cell c, rb[2j] is its triangle (L[j]) and rb[2j + 1] the bins (tr_bin4, 16 per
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
    __global const float4 *restrict tris4 = (__global const float4 *)tris;
    const float4 lo = (float4)(gp[GP_LO], gp[GP_LO + 1], gp[GP_LO + 2], 0.0f);
    const float4 iv = (float4)(gp[GP_INV], gp[GP_INV + 1], gp[GP_INV + 2], 0.0f);
    for (int x = 0; x < mx; x++) {
        uint lb, le;
        tr_cell_range(g0, g1, g2, x, y, z, mx, my, &lb, &le);
        const float4 c = (float4)((float)x, (float)y, (float)z, 0.0f);
        for (uint j = lb; j < le; j++) {
            uint tri = L[j];
            float4 bl, bh;
            tr_tri_bounds(tris4 + 3 * (size_t)tri, &bl, &bh);
            int4 l = tr_bin4(bl, lo, iv, c), h = tr_bin4(bh, lo, iv, c);
            rb[2 * (size_t)j] = tri;
            rb[2 * (size_t)j + 1] = (uint)(l.x | (h.x << 4)) | ((uint)(l.y | (h.y << 4)) << 8) |
                                    ((uint)(l.z | (h.z << 4)) << 16) | (0xF0u << 24);
        }
    }
}
#endif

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
        int x0 = (int)(b % nbx) << TR_SKIP, y0 = (int)((b / nbx) % nby) << TR_SKIP, z0 = (int)(b / (nbx * nby)) << TR_SKIP;
        int x1 = x0 + TR_B < mx ? x0 + TR_B : mx, y1 = y0 + TR_B < my ? y0 + TR_B : my, z1 = z0 + TR_B < mz ? z0 + TR_B : mz;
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

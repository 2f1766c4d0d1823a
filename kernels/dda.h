/* A ray's DDA state: tr_begin clips the ray to the grid box and finds its entry cell, first plane
 * crossing per axis and crossing spacing; tr_advance is the step of the compiled traversal. Shared
 * by the one-ray walk (walk.h), both packets (their lanes start from the same state, so they take
 * the same steps) and empty-space skipping (skip.h), which moves this state. */
#ifndef GRIDBENCH_DDA_H
#define GRIDBENCH_DDA_H
#include "trace_grid.h"
#include "trace_math.h"

/* Traversal variants, one walk (tr_walk) with the step chosen at compile time:
 *   TRAVERSAL_DDA     Amanatides-Woo as in the paper: the first plane crossing per axis from the
 *                     entry cell, then t_next += t_delta per step (float error accumulates along
 *                     long walks, so near cell edges and corners the axis order can go wrong).
 *   TRAVERSAL_ROBUST  each next crossing is recomputed from the integer cell index (the plane's
 *                     position lo + i * cell, no accumulated error) and clamped to be no earlier
 *                     than the current cell's entry, so the walk never steps backwards in t and
 *                     every cell interval [tbase, tc] is well ordered. */
#if !defined(TRAVERSAL_DDA) && !defined(TRAVERSAL_ROBUST) && !defined(TRAVERSAL_SLICES)
#error "define a traversal variant (TRAVERSAL_DDA, TRAVERSAL_ROBUST, TRAVERSAL_SLICES)"
#endif
/* The next crossing along an axis after the walk entered cell c there (tn: this crossing, td: the
 * spacing, tc: the current cell's exit); the slice walk's one-ray fallback steps as TRAVERSAL_DDA. */
inline float tr_advance(float tn, int c, int o1, float lo, float cs, float o, float id, float td, float tc) {
#if defined(TRAVERSAL_ROBUST)
    return tr_max((lo + (float)(c + o1) * cs - o) * id, tc);
#else
    return tn + td;
#endif
}

/* A ray's walk state at its entry cell: the cell, the step and the first plane crossing per axis
 * (tn*), the crossing spacing (td*) and the t range [tbase, t1] inside the grid box. */
typedef struct {
    int cx, cy, cz, sx, sy, sz, ox1, oy1, oz1;
    float idx, idy, idz, tdx, tdy, tdz, tnx, tny, tnz, tbase, t1;
    float itdx, itdy, itdz; /* 1 / td (0 for a zero component), for the block jump of TR_SKIP */
} tr_ray;

/* False (and a zeroed state) when the ray has a non-finite component or misses the grid box in
 * [tmin, tmax]. */
inline __attribute__((always_inline)) bool tr_begin(float ox, float oy, float oz, float dx, float dy, float dz,
                                                    float tmin, float tmax, __global const float *restrict gp,
                                                    int mx, int my, int mz, tr_ray *r) {
    r->cx = r->cy = r->cz = r->sx = r->sy = r->sz = r->ox1 = r->oy1 = r->oz1 = 0;
    r->idx = r->idy = r->idz = r->tdx = r->tdy = r->tdz = r->tnx = r->tny = r->tnz = r->tbase = r->t1 = 0.0f;
    r->itdx = r->itdy = r->itdz = 0.0f;
    if (!(tr_finite(ox) && tr_finite(oy) && tr_finite(oz) && tr_finite(dx) && tr_finite(dy) &&
          tr_finite(dz)))
        return false;
    float lox = gp[GP_TRACE_LO], loy = gp[GP_TRACE_LO + 1], loz = gp[GP_TRACE_LO + 2];
    float tn, tf, a, b;
    tr_slab(ox, dx, lox, gp[GP_TRACE_HI], &tn, &tf);
    tr_slab(oy, dy, loy, gp[GP_TRACE_HI + 1], &a, &b);
    tn = tr_max(tn, a);
    tf = tr_min(tf, b);
    tr_slab(oz, dz, loz, gp[GP_TRACE_HI + 2], &a, &b);
    tn = tr_max(tn, a);
    tf = tr_min(tf, b);
    float t0 = tr_max(tn, tmin), t1 = tr_min(tf, tmax);
    if (!(t0 <= t1))
        return false;

    /* Entry cell; an axis with zero direction keeps the origin's coordinate exactly. */
    float csx = gp[GP_TRACE_CELL], csy = gp[GP_TRACE_CELL + 1], csz = gp[GP_TRACE_CELL + 2];
    int cx = tr_cell(dx == 0.0f ? ox : ox + t0 * dx, lox, gp[GP_TRACE_INV], mx);
    int cy = tr_cell(dy == 0.0f ? oy : oy + t0 * dy, loy, gp[GP_TRACE_INV + 1], my);
    int cz = tr_cell(dz == 0.0f ? oz : oz + t0 * dz, loz, gp[GP_TRACE_INV + 2], mz);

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

#endif

/* The one-ray walk: tr_walk visits the cells of one ray in t order (tr_begin, then the compiled
 * step, tr_advance; with TR_SKIP it jumps over empty blocks), tests every triangle of each non-empty
 * cell and keeps the least (t, id). The walk ends only when that hit lies inside the current cell,
 * so a hit found early but lying beyond the cell never hides a closer one; equal t goes to the
 * smaller id, so hits do not depend on the order of L. It is trace_closest with packet 1, the
 * any-hit walk of every secondary ray and the slice walk's fallback for incoherent packets. */
#ifndef GRIDBENCH_WALK_H
#define GRIDBENCH_WALK_H
#include "hit_record.h"
#include "dda.h"
#include "intersect.h"
#include "skip.h"
#include "trace_grid.h"
#include "trace_math.h"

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
    float lox = gp[GP_TRACE_LO], loy = gp[GP_TRACE_LO + 1], loz = gp[GP_TRACE_LO + 2];
    float csx = gp[GP_TRACE_CELL], csy = gp[GP_TRACE_CELL + 1], csz = gp[GP_TRACE_CELL + 2];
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
            TR_FOR_REFS(L, lb, le, tri) {
                TR_REAL tt;
                float uu, vv;
                tests++;
                if (tr_intersect(ox, oy, oz, tb, dx, dy, dz, &pre, tris, tri, rmin, rbest, (int)tri < prim, &tt, &uu,
                                 &vv)) {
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
            tnx = tr_advance(tnx, cx, ox1, lox, csx, ox, idx, tdx, tc);
        } else if (tny == tc) {
            cy += sy;
            if ((uint)cy >= (uint)my)
                break;
            tny = tr_advance(tny, cy, oy1, loy, csy, oy, idy, tdy, tc);
        } else {
            cz += sz;
            if ((uint)cz >= (uint)mz)
                break;
            tnz = tr_advance(tnz, cz, oz1, loz, csz, oz, idz, tdz, tc);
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
    tr_store_record(i, prim, t, u, v, cells, tests, 0, tests, hit_t, hit_prim, hit_u, hit_v,
                    counters); /* one entry read per test */
}

#endif

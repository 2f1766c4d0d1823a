/* The one-ray walk of the two-level grid (harness/grids/two_level.py): the top grid's DDA
 * (tr_begin, tr_advance of the compiled traversal) and, in each non-empty top cell, a DDA over its
 * sub-grid on the ray's part inside that cell, recomputing each crossing from its plane as the
 * robust walk does (a sub-grid's walk is short; its first crossings come from the entry point).
 * The rules of walk.h: leaves in t order, a leaf's triangles tested from the ray's point at the
 * leaf's entry, the least (t, id) wins, and the walk ends only when that hit lies inside the
 * current leaf. Both levels are rank-stored; the host binds them as three arrays, each word 0 the
 * offset of the leaf half (tracer.py, TwoLevelLayout.device_arrays):
 *   g0 = [off, TD.., LD..]   g1 = [off, TR.., LR..]   g2 = [off, TS.., LC..]
 * Counters per ray (hit_record.h): cells looked up (top cells and leaves), of them the leaves, and
 * triangles tested (one per entry read). */
#ifndef GRIDBENCH_WALK_TWO_LEVEL_H
#define GRIDBENCH_WALK_TWO_LEVEL_H
#include "hit_record.h"
#include "dda.h"
#include "intersect.h"
#include "rank.h"
#include "trace_grid.h"
#include "trace_math.h"

#define TL_RES_BITS 10
#define TL_RES_MASK ((1u << TL_RES_BITS) - 1u)

inline bool tl_bit(__global const uint *restrict bits, uint c) { return (bits[c >> 5] >> (c & 31u)) & 1u; }

/* The first crossing after t0 of the sub-grid plane next to cell c along one axis (o1: 1 when the
 * ray goes up), never before t0; TR_INF for a zero direction. */
inline float tl_crossing(float lo, float cs, int c, int o1, float o, float id, float d, float t0) {
    return d == 0.0f ? TR_INF : tr_max((lo + (float)(c + o1) * cs - o) * id, t0);
}

inline int tl_walk(float ox, float oy, float oz, float dx, float dy, float dz, float tmin, float tmax, GRID_ARGS,
                   float *t_out, float *u_out, float *v_out, uint *cells_out, uint *tests_out, uint *leaves_out) {
    uint cells = 0, tests = 0, leaves = 0;
    int prim = -1;
    float tbest = tmax, hu = 0.0f, hv = 0.0f;
    *cells_out = 0;
    *tests_out = 0;
    *leaves_out = 0;
    tr_ray r;
    if (!tr_begin(ox, oy, oz, dx, dy, dz, tmin, tmax, gp, mx, my, mz, &r))
        return -1;
    __global const uint *restrict TD = g0 + 1, *restrict LD = g0 + g0[0];
    __global const uint *restrict TR = g1 + 1, *restrict LR = g1 + g1[0];
    __global const uint *restrict TS = g2 + 1, *restrict LC = g2 + g2[0];
    float lox = gp[GP_TRACE_LO], loy = gp[GP_TRACE_LO + 1], loz = gp[GP_TRACE_LO + 2];
    float csx = gp[GP_TRACE_CELL], csy = gp[GP_TRACE_CELL + 1], csz = gp[GP_TRACE_CELL + 2];
    int cx = r.cx, cy = r.cy, cz = r.cz, sx = r.sx, sy = r.sy, sz = r.sz;
    int ox1 = r.ox1, oy1 = r.oy1, oz1 = r.oz1;
    float idx = r.idx, idy = r.idy, idz = r.idz, tdx = r.tdx, tdy = r.tdy, tdz = r.tdz;
    float tnx = r.tnx, tny = r.tny, tnz = r.tnz, tbase = r.tbase, t1 = r.t1;
    tr_pre pre;
    tr_setup(dx, dy, dz, &pre);
    bool done = false;
    for (;;) {
        float tc = tr_min(tr_min(tnx, tny), tnz);
        uint c = (uint)cx + (uint)mx * ((uint)cy + (uint)my * (uint)cz);
        cells++;
        if (tl_bit(TD, c)) {
            uint k = rank_index(TD, TR, c), base = TS[2 * k], packed = TS[2 * k + 1];
            int m0 = (int)(packed & TL_RES_MASK), m1 = (int)((packed >> TL_RES_BITS) & TL_RES_MASK);
            int m2 = (int)(packed >> (2 * TL_RES_BITS));
            /* the sub-grid's box and cells in float32, as the build's (two_level.sub_geometry) */
            float sl0 = lox + (float)cx * csx, sl1 = loy + (float)cy * csy, sl2 = loz + (float)cz * csz;
            float e0 = (lox + (float)(cx + 1) * csx) - sl0, e1 = (loy + (float)(cy + 1) * csy) - sl1;
            float e2 = (loz + (float)(cz + 1) * csz) - sl2;
            float c0 = e0 / (float)m0, c1 = e1 / (float)m1, c2 = e2 / (float)m2;
            float i0 = (float)m0 / e0, i1 = (float)m1 / e1, i2 = (float)m2 / e2;
            int ax = tr_cell(dx == 0.0f ? ox : ox + tbase * dx, sl0, i0, m0);
            int ay = tr_cell(dy == 0.0f ? oy : oy + tbase * dy, sl1, i1, m1);
            int az = tr_cell(dz == 0.0f ? oz : oz + tbase * dz, sl2, i2, m2);
            float snx = tl_crossing(sl0, c0, ax, ox1, ox, idx, dx, tbase);
            float sny = tl_crossing(sl1, c1, ay, oy1, oy, idy, dy, tbase);
            float snz = tl_crossing(sl2, c2, az, oz1, oz, idz, dz, tbase);
            float sb = tbase;
            for (;;) {
                float sc = tr_min(tr_min(tr_min(snx, sny), snz), tc); /* the leaf's exit, inside the top cell */
                uint leaf = base + (uint)ax + (uint)m0 * ((uint)ay + (uint)m1 * (uint)az);
                cells++;
                leaves++;
                if (tl_bit(LD, leaf)) {
                    uint j = rank_index(LD, LR, leaf), lb = LC[j], le = LC[j + 1];
                    TR_REAL tb = sb;
                    TR_REAL rmin = (TR_REAL)tmin - tb, rbest = (TR_REAL)tbest - tb;
                    bool found = false;
                    for (uint q = lb; q < le; q++) {
                        uint tri = L[q];
                        TR_REAL tt;
                        float uu, vv;
                        tests++;
                        if (tr_intersect(ox, oy, oz, tb, dx, dy, dz, &pre, tris, tri, rmin, rbest, (int)tri < prim,
                                         &tt, &uu, &vv)) {
                            prim = (int)tri;
                            found = true;
                            rbest = tt;
                            hu = uu;
                            hv = vv;
                        }
                    }
                    tbest = found ? (float)(tb + rbest) : tbest;
                }
                if (prim >= 0 && tbest <= sc) {
                    done = true;
                    break;
                }
                if (sc >= tc)
                    break;
                sb = sc;
                if (snx == sc) {
                    ax += sx;
                    if ((uint)ax >= (uint)m0)
                        break;
                    snx = tl_crossing(sl0, c0, ax, ox1, ox, idx, dx, sc);
                } else if (sny == sc) {
                    ay += sy;
                    if ((uint)ay >= (uint)m1)
                        break;
                    sny = tl_crossing(sl1, c1, ay, oy1, oy, idy, dy, sc);
                } else {
                    az += sz;
                    if ((uint)az >= (uint)m2)
                        break;
                    snz = tl_crossing(sl2, c2, az, oz1, oz, idz, dz, sc);
                }
            }
        }
        if (done || (prim >= 0 && tbest <= tc))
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
    *leaves_out = leaves;
    *t_out = tbest;
    *u_out = hu;
    *v_out = hv;
    return prim;
}

/* trace_closest's work for ray i alone: tl_walk, then its hit record and counters (the one-ray
 * kernel below, and the fallback of the slice walk, slices_two_level.h, for incoherent packets). */
inline void tl_trace_one(uint i, __global const float *restrict org, __global const float *restrict dir,
                         __global const float *restrict tmin, __global const float *restrict tmax, GRID_ARGS,
                         __global float *restrict hit_t, __global int *restrict hit_prim,
                         __global float *restrict hit_u, __global float *restrict hit_v,
                         __global uint *restrict counters) {
    float t, u, v;
    uint cells, tests, leaves;
    int prim = tl_walk(org[3 * i], org[3 * i + 1], org[3 * i + 2], dir[3 * i], dir[3 * i + 1], dir[3 * i + 2],
                       tmin[i], tmax[i], gp, mx, my, mz, g0, g1, g2, L, tris, mb, rb, &t, &u, &v, &cells, &tests,
                       &leaves);
    tr_store_record(i, prim, t, u, v, cells, tests, leaves, tests, hit_t, hit_prim, hit_u, hit_v, counters);
}

#if !defined(TR_PACKET) /* the packets (slices_two_level.h, packet_two_level.h) are trace_closest there */
/* One ray per work-item over the two-level grid. */
__kernel void trace_closest(__global const float *restrict org, __global const float *restrict dir,
                            __global const float *restrict tmin, __global const float *restrict tmax, uint n,
                            GRID_ARGS, __global float *restrict hit_t, __global int *restrict hit_prim,
                            __global float *restrict hit_u, __global float *restrict hit_v,
                            __global uint *restrict counters) {
    uint i = get_global_id(0);
    if (i < n)
        tl_trace_one(i, org, dir, tmin, tmax, gp, mx, my, mz, g0, g1, g2, L, tris, mb, rb, hit_t, hit_prim, hit_u,
                     hit_v, counters);
}
#endif

#endif

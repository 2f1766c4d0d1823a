/* Ray tracing helpers: the ray-box slab test, the cell-coordinate formula, the cell lookup of
 * each layout and the ray-triangle intersection variants. Self-contained (the build kernels'
 * common.h is not needed) and prefixed tr_ so that both headers can share a program.
 *
 * Everything is written with plain scalar float arithmetic and ternaries on purpose: on the
 * PoCL 3.0 CPU device builtins such as fma, dot, cross, fabs, fmin and floor become out-of-line
 * calls (DESIGN.md, "Platform notes"), which costs far more than the arithmetic itself.
 *
 * Compile-time selection (harness/trace/tracer.py sets exactly one of each group):
 *   layout:       LAYOUT_COMPRESSED | LAYOUT_UNCOMPRESSED | LAYOUT_COMPACT | LAYOUT_RANK (rank.h)
 *   intersection: INTERSECT_MT (Moller-Trumbore, as in the paper) | INTERSECT_WATERTIGHT |
 *                 INTERSECT_MT64 (below)
 *   traversal:    TRAVERSAL_DDA (incremental, as the paper) | TRAVERSAL_ROBUST (trace.cl)
 *   optional:     TR_PACKET=8 or 16 (rays per work-item: the DDA packet, dda or robust, 8; the slice
 *                 walk, 8 or 16; any intersection test, trace_lanes.h), TR_SKIP (empty-space skipping)
 * A later variant adds its own #elif branch next to the one it replaces. */
#ifndef GRIDBENCH_TRACE_H
#define GRIDBENCH_TRACE_H

#define TR_INF INFINITY
#define TR_TRI 12 /* floats per triangle of the flat array: v0, v1, v2 as float4 (w = 0) */
#if defined(LAYOUT_RANK)
#include "rank.h"
#endif

inline float tr_min(float a, float b) { return a < b ? a : b; }
inline float tr_max(float a, float b) { return a > b ? a : b; }

/* Finite and not NaN (x - x is NaN for both inf and NaN). */
inline bool tr_finite(float x) { return (x - x) == 0.0f; }

/* The entry and exit of one slab, [lo, hi] along an axis. A zero direction (0 or -0.0) never
 * divides: the slab is the whole line if the origin lies in it, else empty. */
inline void tr_slab(float o, float d, float lo, float hi, float *tn, float *tf) {
    if (d == 0.0f) {
        bool inside = (o >= lo) && (o <= hi);
        *tn = inside ? -TR_INF : TR_INF;
        *tf = inside ? TR_INF : -TR_INF;
    } else {
        float inv = 1.0f / d;
        float a = (lo - o) * inv, b = (hi - o) * inv;
        *tn = tr_min(a, b);
        *tf = tr_max(a, b);
    }
}

/* clamp(floor((p - lo) * inv), 0, m - 1), the project's one cell-coordinate formula. Clamping
 * in float before the conversion keeps huge values defined; truncation equals floor for the
 * non-negative values that survive the clamp. */
inline int tr_cell(float p, float lo, float inv, int m) {
    float f = (p - lo) * inv;
    f = f > 0.0f ? f : 0.0f;
    f = f < (float)(m - 1) ? f : (float)(m - 1);
    return (int)f;
}

/* The bounds [*lo, *hi] of the triangle whose corners are the three float4 at w. */
inline void tr_tri_bounds(__global const float4 *w, float4 *lo, float4 *hi) {
    float4 p0 = w[0], p1 = w[1], p2 = w[2];
    float4 l = p0 < p1 ? p0 : p1, h = p0 < p1 ? p1 : p0;
    *lo = l < p2 ? l : p2;
    *hi = h < p2 ? p2 : h;
}

/* The bin, of TR_BINS (16) per cell and axis, of point p inside cell c (both per axis, x y z in
 * .xyz): from the same (p - lo) * inv as tr_cell, clamped to the cell's first and last bin.
 * Monotonic in p, so a point inside a box has its bin between the bins of the box's corners. */
#define TR_BINS 16
inline int4 tr_bin4(float4 p, float4 lo, float4 inv, float4 c) {
    float4 f = ((p - lo) * inv - c) * (float)TR_BINS;
    f = f > 0.0f ? f : 0.0f;
    f = f < (float)(TR_BINS - 1) ? f : (float)(TR_BINS - 1);
    return convert_int4(f);
}

/* The triangle range [*b, *e) of cell (x, y, z); the layouts differ only here.
 * g0, g1, g2: compressed D, O, H; uncompressed cells (M x 2); compact cells (M + 1); rank D, R, C. */
inline void tr_cell_range(__global const uint *restrict g0, __global const uint *restrict g1,
                          __global const uint *restrict g2, int x, int y, int z, int mx, int my,
                          uint *b, uint *e) {
    uint row = (uint)y + (uint)my * (uint)z;
    uint c = (uint)x + (uint)mx * row;
#if defined(LAYOUT_COMPRESSED)
    if (g0[c >> 5] & (1u << (c & 31u))) {
        uint s = g1[row] + (uint)x;
        *b = g2[s];
        *e = g2[s + 1];
    } else {
        *b = 0;
        *e = 0;
    }
#elif defined(LAYOUT_RANK)
    if (g0[c >> 5] & (1u << (c & 31u))) {
        uint k = rank_index(g0, g1, c);
        *b = g2[k];
        *e = g2[k + 1];
    } else {
        *b = 0;
        *e = 0;
    }
#elif defined(LAYOUT_UNCOMPRESSED)
    *b = g0[2 * c];
    *e = g0[2 * c + 1];
#elif defined(LAYOUT_COMPACT)
    *b = g0[c];
    *e = g0[c + 1];
#else
#error "define one of LAYOUT_COMPRESSED, LAYOUT_UNCOMPRESSED, LAYOUT_COMPACT, LAYOUT_RANK"
#endif
}

/* ---------------------------------------------------------------- intersection variants
 * Each variant provides TR_REAL (the type of the per-cell origin and of t inside the test), a
 * per-ray precomputation tr_pre / tr_setup (done once per ray, outside the cell loop) and
 * tr_intersect, which accepts t in [tmin, tbest) (and t == tbest when `tie`: the caller's rule
 * that equal t goes to the smaller triangle id) measured from the point o + tb * d, the ray's
 * point at the current cell's entry (see trace.cl). That point is never rounded to a float:
 * vertex - o is formed first (exact or nearly so when both are far from 0, as in the offset_1e6
 * hard case, where rounding o + tb * d to float moved it off the ray by 0.06 units and gave t
 * errors of 1.5 units), then tb * d is subtracted.
 *
 *   INTERSECT_MT         Moller-Trumbore in float32 with the paper's (MT97's) epsilon handling:
 *                        the triangle is rejected only when det == 0 exactly (MT97's absolute
 *                        EPSILON = 1e-6 on det is scale dependent: it rejects every triangle of
 *                        the scaled_1e-6 hard case, so it is 0 here unless MT_DET_EPS is set),
 *                        barycentrics inclusive on [0, 1] widened by MT_EPS (0), t >= tmin.
 *   INTERSECT_MT64       the same test in float64 (needs cl_khr_fp64; the host checks).
 *   INTERSECT_WATERTIGHT Woop, Benthin and Wald 2013: shear so that the ray is the +z axis,
 *                        2D edge functions U, V, W whose signs are computed consistently for the
 *                        two triangles of a shared edge, recomputed in float64 when one is exactly
 *                        0 (TR_FP64, defined by the host when the device has cl_khr_fp64); an
 *                        edge or vertex hit (a 0 among U, V, W) counts as a hit. */
#if defined(INTERSECT_MT64) || defined(INTERSECT_WATERTIGHT) && defined(TR_FP64)
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#endif

#if defined(INTERSECT_MT) || defined(INTERSECT_MT64)
#if defined(INTERSECT_MT64)
typedef double TR_REAL;
#else
typedef float TR_REAL;
#endif
#ifndef MT_EPS
#define MT_EPS 0.0f
#endif
#ifndef MT_DET_EPS
#define MT_DET_EPS 0.0f
#endif
typedef struct { int unused; } tr_pre;
inline void tr_setup(float dx, float dy, float dz, tr_pre *p) { p->unused = 0; }

/* Moller-Trumbore, no culling. Accepts t in [tmin, tbest); the barycentric tests are written
 * so that NaN fails them. */
inline bool tr_intersect(float ox, float oy, float oz, TR_REAL tb, float fdx, float fdy, float fdz,
                         const tr_pre *pre, __global const float *restrict tris, uint tri,
                         TR_REAL tmin, TR_REAL tbest, bool tie, TR_REAL *t, float *u, float *v) {
    __global const float *w = tris + TR_TRI * (size_t)tri;
    TR_REAL dx = fdx, dy = fdy, dz = fdz;
    TR_REAL ax = w[0], ay = w[1], az = w[2];
    TR_REAL e1x = (TR_REAL)w[4] - ax, e1y = (TR_REAL)w[5] - ay, e1z = (TR_REAL)w[6] - az;
    TR_REAL e2x = (TR_REAL)w[8] - ax, e2y = (TR_REAL)w[9] - ay, e2z = (TR_REAL)w[10] - az;
    TR_REAL px = dy * e2z - dz * e2y, py = dz * e2x - dx * e2z, pz = dx * e2y - dy * e2x;
    TR_REAL det = e1x * px + e1y * py + e1z * pz;
    if (!(det > (TR_REAL)MT_DET_EPS || det < -(TR_REAL)MT_DET_EPS))
        return false;
    TR_REAL inv = (TR_REAL)1 / det;
    TR_REAL sx = ((TR_REAL)ox - ax) + tb * dx, sy = ((TR_REAL)oy - ay) + tb * dy, sz = ((TR_REAL)oz - az) + tb * dz;
    TR_REAL uu = (sx * px + sy * py + sz * pz) * inv;
    if (!(uu >= -(TR_REAL)MT_EPS && uu <= (TR_REAL)1 + (TR_REAL)MT_EPS))
        return false;
    TR_REAL qx = sy * e1z - sz * e1y, qy = sz * e1x - sx * e1z, qz = sx * e1y - sy * e1x;
    TR_REAL vv = (dx * qx + dy * qy + dz * qz) * inv;
    if (!(vv >= -(TR_REAL)MT_EPS && uu + vv <= (TR_REAL)1 + (TR_REAL)MT_EPS))
        return false;
    TR_REAL tt = (e2x * qx + e2y * qy + e2z * qz) * inv;
    if (!(tt >= tmin && (tt < tbest || (tie && tt == tbest))))
        return false;
    *t = tt;
    *u = (float)uu;
    *v = (float)vv;
    return true;
}

#elif defined(INTERSECT_WATERTIGHT)
typedef float TR_REAL;
typedef struct {
    int kx, ky, kz;
    float sx, sy, sz;
} tr_pre;

inline float tr_pick(float x, float y, float z, int k) { return k == 0 ? x : (k == 1 ? y : z); }

/* The dominant axis kz of the direction becomes z; kx, ky are swapped when d[kz] < 0 so that the
 * winding (and so the sign of U, V, W) is preserved. */
inline void tr_setup(float dx, float dy, float dz, tr_pre *p) {
    float ax = dx < 0.0f ? -dx : dx, ay = dy < 0.0f ? -dy : dy, az = dz < 0.0f ? -dz : dz;
    int kz = (ax >= ay && ax >= az) ? 0 : (ay >= az ? 1 : 2);
    int kx = kz == 2 ? 0 : kz + 1;
    int ky = kx == 2 ? 0 : kx + 1;
    float dkz = tr_pick(dx, dy, dz, kz);
    if (dkz < 0.0f) {
        int s = kx;
        kx = ky;
        ky = s;
    }
    p->kx = kx;
    p->ky = ky;
    p->kz = kz;
    p->sx = tr_pick(dx, dy, dz, kx) / dkz;
    p->sy = tr_pick(dx, dy, dz, ky) / dkz;
    p->sz = 1.0f / dkz;
}

inline bool tr_intersect(float ox, float oy, float oz, float tb, float dx, float dy, float dz,
                         const tr_pre *p, __global const float *restrict tris, uint tri,
                         float tmin, float tbest, bool tie, float *t, float *u, float *v) {
    __global const float *w = tris + TR_TRI * (size_t)tri;
    float bx0 = tb * dx, by0 = tb * dy, bz0 = tb * dz;
    float a0 = (w[0] - ox) - bx0, a1 = (w[1] - oy) - by0, a2 = (w[2] - oz) - bz0;
    float b0 = (w[4] - ox) - bx0, b1 = (w[5] - oy) - by0, b2 = (w[6] - oz) - bz0;
    float c0 = (w[8] - ox) - bx0, c1 = (w[9] - oy) - by0, c2 = (w[10] - oz) - bz0;
    int kx = p->kx, ky = p->ky, kz = p->kz;
    float az = tr_pick(a0, a1, a2, kz), bz = tr_pick(b0, b1, b2, kz), cz = tr_pick(c0, c1, c2, kz);
    float ax = tr_pick(a0, a1, a2, kx) - p->sx * az, ay = tr_pick(a0, a1, a2, ky) - p->sy * az;
    float bx = tr_pick(b0, b1, b2, kx) - p->sx * bz, by = tr_pick(b0, b1, b2, ky) - p->sy * bz;
    float cx = tr_pick(c0, c1, c2, kx) - p->sx * cz, cy = tr_pick(c0, c1, c2, ky) - p->sy * cz;
    float U = cx * by - cy * bx, V = ax * cy - ay * cx, W = bx * ay - by * ax;
#if defined(TR_FP64)
    if (U == 0.0f || V == 0.0f || W == 0.0f) {
        /* Products of two floats are exact in double, so the sign of each difference is exact. */
        U = (float)((double)cx * (double)by - (double)cy * (double)bx);
        V = (float)((double)ax * (double)cy - (double)ay * (double)cx);
        W = (float)((double)bx * (double)ay - (double)by * (double)ax);
    }
#endif
    if ((U < 0.0f || V < 0.0f || W < 0.0f) && (U > 0.0f || V > 0.0f || W > 0.0f))
        return false;
    float det = U + V + W;
    if (!(det > 0.0f || det < 0.0f))
        return false;
    float T = U * (p->sz * az) + V * (p->sz * bz) + W * (p->sz * cz);
    float inv = 1.0f / det;
    float tt = T * inv;
    if (!(tt >= tmin && (tt < tbest || (tie && tt == tbest))))
        return false;
    *t = tt;
    *u = V * inv;
    *v = W * inv;
    return true;
}
#else
#error "define an intersection variant (INTERSECT_MT, INTERSECT_MT64, INTERSECT_WATERTIGHT)"
#endif

#endif

/* The ray-triangle tests of the scalar walks, one per INTERSECT_* define. Each provides TR_REAL (the
 * type of t inside the test), tr_pre and tr_setup (per-ray set-up, done once outside the cell loop)
 * and tr_intersect. Their lane forms, operation for operation, are in intersect_lanes.h. */
#ifndef GRIDBENCH_INTERSECT_H
#define GRIDBENCH_INTERSECT_H
#include "trace_grid.h"

/* Each variant provides TR_REAL (the type of the per-cell origin and of t inside the test), a
 * per-ray precomputation tr_pre / tr_setup (done once per ray, outside the cell loop) and
 * tr_intersect, which accepts t in [tmin, tbest) (and t == tbest when `tie`: the caller's rule
 * that equal t goes to the smaller triangle id) measured from the point o + tb * d, the ray's
 * point at the current cell's entry (walk.h). That point is never rounded to a float:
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
    float4 a, b, c;
    tr_corners(tris, tri, &a, &b, &c);
    if (TR_ABLATE >= 1) /* the cost model's ladder (trace_grid.h): the corners read, not tested */
        return as_uint(a.x) == TR_SINK_BITS;
    TR_REAL dx = fdx, dy = fdy, dz = fdz;
    TR_REAL ax = a.x, ay = a.y, az = a.z;
    TR_REAL e1x = (TR_REAL)b.x - ax, e1y = (TR_REAL)b.y - ay, e1z = (TR_REAL)b.z - az;
    TR_REAL e2x = (TR_REAL)c.x - ax, e2y = (TR_REAL)c.y - ay, e2z = (TR_REAL)c.z - az;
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

/* The shear and the 2D edge functions U, V, W of one triangle, corners relative to the ray's point
 * o + tb * d, defined once for both forms: TR_DEFINE_WOOP(name, float, int, tr_pick) for one ray
 * and (intersect_lanes.h) TR_DEFINE_WOOP(name, TRF, TRI, tr_pickl) for lanes; the caller then
 * applies the float64 recomputation, the sign test and t with its own control flow. */
#define TR_DEFINE_WOOP(NAME, F, K, PICK)                                                         \
    typedef struct {                                                                             \
        F ax, ay, bx, by, cx, cy, az, bz, cz, U, V, W;                                           \
    } NAME##_t;                                                                                  \
    inline __attribute__((always_inline)) NAME##_t NAME(F Ax, F Ay, F Az, F Bx, F By, F Bz, F Cx, F Cy, F Cz, \
                                                        F ox, F oy, F oz, F tb, F dx, F dy, F dz, K kx, K ky, \
                                                        K kz, F sx, F sy) {                     \
        NAME##_t e;                                                                              \
        F bx0 = tb * dx, by0 = tb * dy, bz0 = tb * dz;                                           \
        F a0 = (Ax - ox) - bx0, a1 = (Ay - oy) - by0, a2 = (Az - oz) - bz0;                      \
        F b0 = (Bx - ox) - bx0, b1 = (By - oy) - by0, b2 = (Bz - oz) - bz0;                      \
        F c0 = (Cx - ox) - bx0, c1 = (Cy - oy) - by0, c2 = (Cz - oz) - bz0;                      \
        e.az = PICK(a0, a1, a2, kz), e.bz = PICK(b0, b1, b2, kz), e.cz = PICK(c0, c1, c2, kz);   \
        e.ax = PICK(a0, a1, a2, kx) - sx * e.az, e.ay = PICK(a0, a1, a2, ky) - sy * e.az;        \
        e.bx = PICK(b0, b1, b2, kx) - sx * e.bz, e.by = PICK(b0, b1, b2, ky) - sy * e.bz;        \
        e.cx = PICK(c0, c1, c2, kx) - sx * e.cz, e.cy = PICK(c0, c1, c2, ky) - sy * e.cz;        \
        e.U = e.cx * e.by - e.cy * e.bx, e.V = e.ax * e.cy - e.ay * e.cx, e.W = e.bx * e.ay - e.by * e.ax; \
        return e;                                                                                \
    }
TR_DEFINE_WOOP(tr_woop, float, int, tr_pick)

inline bool tr_intersect(float ox, float oy, float oz, float tb, float dx, float dy, float dz,
                         const tr_pre *p, __global const float *restrict tris, uint tri,
                         float tmin, float tbest, bool tie, float *t, float *u, float *v) {
    float4 A, B, C;
    tr_corners(tris, tri, &A, &B, &C);
    if (TR_ABLATE >= 1) /* the cost model's ladder (trace_grid.h): the corners read, not tested */
        return as_uint(A.x) == TR_SINK_BITS;
    tr_woop_t e = tr_woop(A.x, A.y, A.z, B.x, B.y, B.z, C.x, C.y, C.z, ox, oy, oz, tb, dx, dy, dz, p->kx, p->ky, p->kz,
                          p->sx, p->sy);
    float ax = e.ax, ay = e.ay, bx = e.bx, by = e.by, cx = e.cx, cy = e.cy, az = e.az, bz = e.bz, cz = e.cz;
    float U = e.U, V = e.V, W = e.W;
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

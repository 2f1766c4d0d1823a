/* Ray tracing helpers: the ray-box slab test, the cell-coordinate formula, the cell lookup of
 * each layout and the ray-triangle intersection variants. Self-contained (the build kernels'
 * common.h is not needed) and prefixed tr_ so that both headers can share a program.
 *
 * Everything is written with plain scalar float arithmetic and ternaries on purpose: on the
 * PoCL 3.0 CPU device builtins such as fma, dot, cross, fabs, fmin and floor become out-of-line
 * calls (DESIGN.md, "Platform notes"), which costs far more than the arithmetic itself.
 *
 * Compile-time selection (harness/trace/tracer.py sets exactly one of each group):
 *   layout:       LAYOUT_COMPRESSED | LAYOUT_UNCOMPRESSED | LAYOUT_COMPACT
 *   intersection: INTERSECT_MT (Moller-Trumbore, as in the paper)
 *   traversal:    TRAVERSAL_DDA (3D DDA from the entry into the grid box)
 * A later variant adds its own #elif branch next to the one it replaces. */
#ifndef GRIDBENCH_TRACE_H
#define GRIDBENCH_TRACE_H

#define TR_INF INFINITY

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

/* The triangle range [*b, *e) of cell (x, y, z); the three layouts differ only here.
 * g0, g1, g2: compressed D, O, H; uncompressed cells (M x 2); compact cells (M + 1). */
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
#elif defined(LAYOUT_UNCOMPRESSED)
    *b = g0[2 * c];
    *e = g0[2 * c + 1];
#elif defined(LAYOUT_COMPACT)
    *b = g0[c];
    *e = g0[c + 1];
#else
#error "define one of LAYOUT_COMPRESSED, LAYOUT_UNCOMPRESSED, LAYOUT_COMPACT"
#endif
}

#if defined(INTERSECT_MT)
#ifndef MT_EPS
#define MT_EPS 0.0f
#endif
/* Moller-Trumbore, no culling. Accepts t in [tmin, tbest); the barycentric tests are written
 * so that NaN fails them. MT_EPS widens the barycentric bounds (see tracer.py). */
inline bool tr_intersect(float ox, float oy, float oz, float dx, float dy, float dz,
                         __global const float *restrict verts, __global const uint *restrict faces,
                         uint tri, float tmin, float tbest, float *t, float *u, float *v) {
    uint i0 = faces[3 * tri], i1 = faces[3 * tri + 1], i2 = faces[3 * tri + 2];
    float ax = verts[3 * i0], ay = verts[3 * i0 + 1], az = verts[3 * i0 + 2];
    float e1x = verts[3 * i1] - ax, e1y = verts[3 * i1 + 1] - ay, e1z = verts[3 * i1 + 2] - az;
    float e2x = verts[3 * i2] - ax, e2y = verts[3 * i2 + 1] - ay, e2z = verts[3 * i2 + 2] - az;
    float px = dy * e2z - dz * e2y, py = dz * e2x - dx * e2z, pz = dx * e2y - dy * e2x;
    float det = e1x * px + e1y * py + e1z * pz;
    if (det == 0.0f)
        return false;
    float inv = 1.0f / det;
    float sx = ox - ax, sy = oy - ay, sz = oz - az;
    float uu = (sx * px + sy * py + sz * pz) * inv;
    if (!(uu >= -MT_EPS && uu <= 1.0f + MT_EPS))
        return false;
    float qx = sy * e1z - sz * e1y, qy = sz * e1x - sx * e1z, qz = sx * e1y - sy * e1x;
    float vv = (dx * qx + dy * qy + dz * qz) * inv;
    if (!(vv >= -MT_EPS && uu + vv <= 1.0f + MT_EPS))
        return false;
    float tt = (e2x * qx + e2y * qy + e2z * qz) * inv;
    if (!(tt >= tmin && tt < tbest))
        return false;
    *t = tt;
    *u = uu;
    *v = vv;
    return true;
}
#else
#error "define an intersection variant (INTERSECT_MT)"
#endif

#endif

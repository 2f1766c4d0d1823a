/* Shared by the build kernels: the grid parameters, cell coordinates and the triangle–cell
 * overlap tests. The arithmetic here is mirrored operation for operation by
 * harness/grids/overlap.py; FP_CONTRACT OFF keeps the compiler from fusing a*b+c into an fma,
 * which would round differently from numpy and break the exact D comparison. */
#ifndef GRIDBENCH_COMMON_H
#define GRIDBENCH_COMMON_H
#pragma OPENCL FP_CONTRACT OFF

/* Grid parameters, host layout harness.grids.build.GRID_PARAMS (checked by a test):
 * lo[3], inv_cell[3], cell[3], eps[3] as 12 floats. */
#define GP_LO 0
#define GP_INV 3
#define GP_CELL 6
#define GP_EPS 9
#define GP_FLOATS 12

/* PoCL 3.0 turns fmin, fmax, fabs and floor into out-of-line calls that stop vectorisation
 * (DESIGN.md, platform notes); these inline forms are exact for the finite inputs used here. */
inline float minf(float a, float b) { return a < b ? a : b; }
inline float maxf(float a, float b) { return a > b ? a : b; }
inline float absf(float a) { return as_float(as_uint(a) & 0x7fffffffu); }
inline float3 min3f(float3 a, float3 b) { return (float3)(minf(a.x, b.x), minf(a.y, b.y), minf(a.z, b.z)); }
inline float3 max3f(float3 a, float3 b) { return (float3)(maxf(a.x, b.x), maxf(a.y, b.y), maxf(a.z, b.z)); }

inline float3 gp_vec(__constant const float *gp, int at) {
    return (float3)(gp[at], gp[at + 1], gp[at + 2]);
}

inline void load_triangle(__global const float *verts, __global const uint *faces, uint t,
                          float3 *a, float3 *b, float3 *c) {
    *a = vload3(faces[3 * t + 0], verts);
    *b = vload3(faces[3 * t + 1], verts);
    *c = vload3(faces[3 * t + 2], verts);
}

/* clamp(floor((p - lo) * inv), 0, m - 1), the one cell-coordinate formula of the project.
 * Clamping to [0, m - 1] before truncating gives exactly floor-then-clamp for finite input. */
inline int cell_coord(float p, float lo, float inv, uint m) {
    float f = (p - lo) * inv;
    f = minf(maxf(f, 0.0f), (float)(m - 1));
    return (int)f;
}

inline int3 cell_coords(float3 p, float3 lo, float3 inv, uint3 m) {
    return (int3)(cell_coord(p.x, lo.x, inv.x, m.x), cell_coord(p.y, lo.y, inv.y, m.y),
                  cell_coord(p.z, lo.z, inv.z, m.z));
}

/* Inclusive cell range of the triangle's bounding box grown by eps. */
inline void tri_cell_range(float3 a, float3 b, float3 c, __constant const float *gp, uint3 m,
                           int3 *cmin, int3 *cmax) {
    float3 lo = gp_vec(gp, GP_LO), inv = gp_vec(gp, GP_INV), eps = gp_vec(gp, GP_EPS);
    float3 tmin = min3f(min3f(a, b), c);
    float3 tmax = max3f(max3f(a, b), c);
    *cmin = cell_coords(tmin - eps, lo, inv, m);
    *cmax = cell_coords(tmax + eps, lo, inv, m);
}

inline bool axis_separates(float p0, float p1, float p2, float r) {
    float pmin = minf(minf(p0, p1), p2);
    float pmax = maxf(maxf(p0, p1), p2);
    return (pmin > r) || (pmax < -r);
}

/* Akenine-Möller's separating-axis test against the cell box grown by eps (conservative). */
inline bool tri_box_overlap(float3 a, float3 b, float3 c, int3 cell, __constant const float *gp) {
    float3 cs = gp_vec(gp, GP_CELL), eps = gp_vec(gp, GP_EPS), lo = gp_vec(gp, GP_LO);
    float3 center = lo + (convert_float3(cell) + 0.5f) * cs;
    float3 h = 0.5f * cs + eps;
    float3 v0 = a - center, v1 = b - center, v2 = c - center;
    if (axis_separates(v0.x, v1.x, v2.x, h.x) || axis_separates(v0.y, v1.y, v2.y, h.y) ||
        axis_separates(v0.z, v1.z, v2.z, h.z))
        return false;
    float3 e0 = v1 - v0, e1 = v2 - v1, e2 = v0 - v2;
    float nx = e0.y * e1.z - e0.z * e1.y;
    float ny = e0.z * e1.x - e0.x * e1.z;
    float nz = e0.x * e1.y - e0.y * e1.x;
    float d = nx * v0.x + ny * v0.y + nz * v0.z;
    float r = h.x * absf(nx) + h.y * absf(ny) + h.z * absf(nz);
    if (absf(d) > r)
        return false;
    float3 es[3] = {e0, e1, e2};
    for (int k = 0; k < 3; ++k) {
        float3 e = es[k];
        if (axis_separates((-e.z) * v0.y + e.y * v0.z, (-e.z) * v1.y + e.y * v1.z,
                           (-e.z) * v2.y + e.y * v2.z, h.y * absf(e.z) + h.z * absf(e.y)))
            return false;
        if (axis_separates(e.z * v0.x - e.x * v0.z, e.z * v1.x - e.x * v1.z,
                           e.z * v2.x - e.x * v2.z, h.x * absf(e.z) + h.z * absf(e.x)))
            return false;
        if (axis_separates((-e.y) * v0.x + e.x * v0.y, (-e.y) * v1.x + e.x * v1.y,
                           (-e.y) * v2.x + e.x * v2.y, h.x * absf(e.y) + h.y * absf(e.x)))
            return false;
    }
    return true;
}

#ifdef OVERLAP_EXACT
#define CELL_OVERLAPS(a, b, c, cell, gp) tri_box_overlap(a, b, c, cell, gp)
#define MASKED_OVERLAP 1
#else
#define CELL_OVERLAPS(a, b, c, cell, gp) true
#define MASKED_OVERLAP 0
#endif

/* Visit every cell the triangle overlaps: BODY sees `cell` (int3) and `cid` (uint cell id).
 * masks[t] caches the exact test: one bit per cell of the triangle's candidate range, in loop
 * order, for ranges of at most 32 cells (0 = not known). The first stage to visit a triangle
 * runs the test and stores the mask; later stages read it instead of repeating the SAT, which
 * dominates these stages. Same cells either way; the bbox test needs no mask. */
#define FOR_EACH_OVERLAPPED_CELL(verts, faces, t, gp, m, masks, BODY)                           \
    do {                                                                                       \
        float3 a_, b_, c_;                                                                     \
        int3 lo_, hi_;                                                                         \
        load_triangle(verts, faces, t, &a_, &b_, &c_);                                         \
        tri_cell_range(a_, b_, c_, gp, m, &lo_, &hi_);                                         \
        int3 n_ = hi_ - lo_ + 1;                                                               \
        bool small_ = n_.x * n_.y * n_.z <= 32;                                                \
        uint known_ = MASKED_OVERLAP ? masks[t] : 0u;                                          \
        uint found_ = 0u, k_ = 0u;                                                             \
        for (int z_ = lo_.z; z_ <= hi_.z; ++z_)                                                \
            for (int y_ = lo_.y; y_ <= hi_.y; ++y_)                                            \
                for (int x_ = lo_.x; x_ <= hi_.x; ++x_, ++k_) {                                \
                    int3 cell = (int3)(x_, y_, z_);                                            \
                    bool in_ = known_ ? ((known_ >> k_) & 1u) != 0u                            \
                                      : CELL_OVERLAPS(a_, b_, c_, cell, gp);                   \
                    if (!in_)                                                                  \
                        continue;                                                              \
                    if (small_)                                                                \
                        found_ |= 1u << k_;                                                    \
                    uint cid = (uint)x_ + m.x * ((uint)y_ + m.y * (uint)z_);                   \
                    BODY                                                                       \
                }                                                                              \
        if (MASKED_OVERLAP && !known_ && small_)                                               \
            masks[t] = found_;                                                                 \
    } while (0)

#endif

/* The grid as the walks see it: the kernel arguments every trace kernel takes (GRID_ARGS), the
 * flat triangle array, the cell-coordinate formula, the per-cell bins of the boxed references and
 * the cell lookup of each layout, the one place the layouts differ on the ray side:
 *   LAYOUT_COMPRESSED | LAYOUT_UNCOMPRESSED | LAYOUT_COMPACT | LAYOUT_RANK (rank.h, RANK_W)
 * gp is the tracer's parameter block (grid_params.h, GP_TRACE_*); mb the block bits of empty-space
 * skipping (skip.h) and rb the boxed references (ref_boxes.h), each a dummy word when not compiled. */
#ifndef GRIDBENCH_TRACE_GRID_H
#define GRIDBENCH_TRACE_GRID_H
#include "grid_params.h"
#if defined(LAYOUT_RANK)
#include "rank.h"
#endif

/* The triangles `tris`, in one of two forms (harness.trace.meshes), the same corner values in both:
 *   flat (default): TR_TRI floats per triangle, v0, v1, v2 as float4 (w = 0);
 *   TR_INDEXED: the mesh's own arrays in one buffer: word 0 the float offset of the vertex array,
 *   the three vertex ids of triangle t at words 1 + 3t, 2 + 3t, 3 + 3t, then x y z per vertex.
 * Every walk, test, cull and shading kernel reads corners through tr_corners only. */
#define TR_TRI 12

/* TR_ABLATE (harness/trace/costs.py, the cost model's ladder; 0: the tracer itself): each level
 * drops one more step of the walk and keeps the others as they are, so that the time between two
 * levels is what that step costs. 1: no triangle tests (the corners are still read); 2: no
 * triangle loads either (tr_corners makes a far, degenerate triangle without reading memory);
 * 3: no entry reads either (an id is its entry's position); 4: no cell lookups either (every range
 * is empty). Above 0 nothing is hit: only the time of a level means something. */
#if !defined(TR_ABLATE)
#define TR_ABLATE 0
#endif
#define TR_SINK_BITS 0x7fc0dea1u /* a NaN no scene holds: a test of a loaded value against it keeps the load */

/* The corners of triangle tri as float4 (w = 0). */
inline __attribute__((always_inline)) void tr_corners(__global const float *restrict tris, uint tri, float4 *a,
                                                      float4 *b, float4 *c) {
#if TR_ABLATE >= 2
    (void)tris, (void)tri;
    *a = *b = *c = (float4)(3.0e38f, 3.0e38f, 3.0e38f, 0.0f);
#elif defined(TR_INDEXED)
    __global const uint *restrict ix = (__global const uint *)tris + 1 + 3 * (size_t)tri;
    __global const float *restrict v = tris + ((__global const uint *)tris)[0];
    uint i0 = ix[0], i1 = ix[1], i2 = ix[2];
    *a = (float4)(vload3(i0, v), 0.0f);
    *b = (float4)(vload3(i1, v), 0.0f);
    *c = (float4)(vload3(i2, v), 0.0f);
#else
    __global const float4 *restrict w = (__global const float4 *)tris + 3 * (size_t)tri;
    *a = w[0];
    *b = w[1];
    *c = w[2];
#endif
}

/* A prefetch of the cache line at p, a hint only. TR_NO_PREFETCH (harness.cl.PLATFORM_OPTIONS,
 * Oclgrind) drops it: __builtin_prefetch becomes llvm.prefetch, which that simulator cannot run. */
#if defined(TR_NO_PREFETCH)
#define TR_PREFETCH(p) ((void)0)
#else
#define TR_PREFETCH(p) __builtin_prefetch(p)
#endif

/* Prefetch what tr_corners reads first for triangle tri (flat: its 48 B; indexed: its ids). */
inline void tr_prefetch_triangle(__global const float *restrict tris, uint tri) {
#if TR_ABLATE >= 2
    (void)tris, (void)tri;
#elif defined(TR_INDEXED)
    TR_PREFETCH((__global const char *)((__global const uint *)tris + 1 + 3 * (size_t)tri));
#else
    __global const char *pf = (__global const char *)(tris + TR_TRI * (size_t)tri);
    TR_PREFETCH(pf);
    TR_PREFETCH(pf + 47);
#endif
}

/* Prefetch the corners of an indexed triangle tri: its ids read (already requested by
 * tr_prefetch_triangle), then its vertices' lines; nothing for flat triangles. */
inline void tr_prefetch_corners(__global const float *restrict tris, uint tri) {
#if TR_ABLATE >= 2
    (void)tris, (void)tri;
#elif defined(TR_INDEXED)
    __global const uint *restrict ix = (__global const uint *)tris + 1 + 3 * (size_t)tri;
    __global const float *restrict v = tris + ((__global const uint *)tris)[0];
    TR_PREFETCH(v + 3 * (size_t)ix[0]);
    TR_PREFETCH(v + 3 * (size_t)ix[1]);
    TR_PREFETCH(v + 3 * (size_t)ix[2]);
#else
    (void)tris, (void)tri;
#endif
}

#define GRID_ARGS                                                                               \
    __global const float *restrict gp, int mx, int my, int mz, __global const uint *restrict g0, \
        __global const uint *restrict g1, __global const uint *restrict g2,                      \
        __global const uint *restrict L, __global const float *restrict tris,                    \
        __global const uint *restrict mb, __global const uint *restrict rb

/* clamp(floor((p - lo) * inv), 0, m - 1), the project's one cell-coordinate formula. Clamping
 * in float before the conversion keeps huge values defined; truncation equals floor for the
 * non-negative values that survive the clamp. */
inline int tr_cell(float p, float lo, float inv, int m) {
    float f = (p - lo) * inv;
    f = f > 0.0f ? f : 0.0f;
    f = f < (float)(m - 1) ? f : (float)(m - 1);
    return (int)f;
}

/* The bounds [*lo, *hi] of triangle tri (w: 0). */
inline void tr_tri_bounds(__global const float *restrict tris, uint tri, float4 *lo, float4 *hi) {
    float4 p0, p1, p2;
    tr_corners(tris, tri, &p0, &p1, &p2);
    float4 l = p0 < p1 ? p0 : p1, h = p0 < p1 ? p1 : p0;
    *lo = l < p2 ? l : p2;
    *hi = h < p2 ? p2 : h;
}

/* The bin, of TR_BINS (16) per cell and axis, of point p inside cell c (both per axis, x y z in
 * .xyz): from the same (p - lo) * inv as tr_cell, clamped to the cell's first and last bin.
 * Monotonic in p, so a point inside a box has its bin between the bins of the box's corners. */
#define TR_BINS 16
inline int4 tr_bins4(float4 p, float4 lo, float4 inv, float4 c, float bins) {
    float4 f = ((p - lo) * inv - c) * bins;
    f = f > 0.0f ? f : 0.0f;
    f = f < bins - 1.0f ? f : bins - 1.0f;
    return convert_int4(f);
}
inline int4 tr_bin4(float4 p, float4 lo, float4 inv, float4 c) { return tr_bins4(p, lo, inv, c, (float)TR_BINS); }

/* The list head of cell (x, y, z) on the layouts whose lists are one array of starts g2 (compressed
 * H, rank C): the cell's index into g2, or TR_NO_HEAD where its domain bit is clear. */
#define TR_NO_HEAD 0xFFFFFFFFu
#if defined(LAYOUT_COMPRESSED) || defined(LAYOUT_RANK)
inline uint tr_cell_head(__global const uint *restrict g0, __global const uint *restrict g1, int x, int y, int z,
                         int mx, int my) {
    uint row = (uint)y + (uint)my * (uint)z;
    uint c = (uint)x + (uint)mx * row;
    if (!(g0[c >> 5] & (1u << (c & 31u))))
        return TR_NO_HEAD;
#if defined(LAYOUT_COMPRESSED)
    return g1[row] + (uint)x;
#else
    return rank_index(g0, g1, c);
#endif
}
#endif

/* The triangle range [*b, *e) of cell (x, y, z); the layouts differ only here.
 * g0, g1, g2: compressed D, O, H; uncompressed cells (M x 2); compact cells (M + 1); rank D, R, C. */
inline void tr_cell_range(__global const uint *restrict g0, __global const uint *restrict g1,
                          __global const uint *restrict g2, int x, int y, int z, int mx, int my,
                          uint *b, uint *e) {
    uint c = (uint)x + (uint)mx * ((uint)y + (uint)my * (uint)z);
#if TR_ABLATE >= 4
    (void)c;
    *b = 0;
    *e = 0;
#elif defined(LAYOUT_COMPRESSED) || defined(LAYOUT_RANK)
    (void)c; /* the head lookup finds the cell itself */
    uint h = tr_cell_head(g0, g1, x, y, z, mx, my);
    if (h != TR_NO_HEAD) {
        *b = g2[h];
        *e = g2[h + 1];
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
#elif defined(LAYOUT_TWO_LEVEL)
    *b = 0; /* no lists at the top level: walk_two_level.h descends into the sub-grids */
    *e = 0;
#else
#error "define one of LAYOUT_COMPRESSED, LAYOUT_UNCOMPRESSED, LAYOUT_COMPACT, LAYOUT_RANK, LAYOUT_TWO_LEVEL"
#endif
}


/* A cell's references L[lb, le) as every walk reads them, the one place the list forms differ:
 * plain lists hold triangle ids; TR_RUNS lists (harness/grids/runs.py) hold run words
 * start | (len - 1) << TR_ID_BITS, each the ids start .. start + len - 1, and tr_cell_range's range
 * counts words. A read position is word k and j ids into its run (j stays 0 on plain lists);
 * tr_ref_next returns the id at (k, j) and moves to the next one, so a walk that loops while
 * k < le reads every id of the cell once. The walks' tie rule (equal t: the smaller id) makes hits
 * independent of the order, so both forms give the same hits. */
#if defined(TR_RUNS)
#if !defined(TR_ID_BITS) || TR_ID_BITS < 1 || TR_ID_BITS > 31
#error "TR_RUNS needs TR_ID_BITS in 1 .. 31"
#endif
#define TR_ID_MASK ((1u << TR_ID_BITS) - 1u)
#endif
inline __attribute__((always_inline)) uint tr_ref_next(__global const uint *restrict L, uint *k, uint *j) {
#if TR_ABLATE >= 3
    (void)L, (void)j;
    return (*k)++;
#elif defined(TR_RUNS)
    uint w = L[*k], tri = (w & TR_ID_MASK) + *j;
    bool last = *j == (w >> TR_ID_BITS);
    *k += last ? 1u : 0u;
    *j = last ? 0u : *j + 1u;
    return tri;
#else
    return L[(*k)++];
#endif
}

/* for (each id tri of L[lb, le)) in one loop, so that break leaves the cell. */
#define TR_FOR_REFS(L, lb, le, tri) \
    for (uint tr_k_ = (lb), tr_j_ = 0, tri; tr_k_ < (le) && ((tri = tr_ref_next((L), &tr_k_, &tr_j_)), 1);)

#endif

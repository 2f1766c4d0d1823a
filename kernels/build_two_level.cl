/* The two-level grid's leaf level (harness/grids/two_level.py has the layout and its numpy build).
 * The top level is the rank build (build_rank.cl) on the top geometry: TD, TR, the top cell starts
 * C and the top references topL. Then, one stage each:
 *   sub_resolutions        per top cell: its sub-grid's resolution (TS[2k + 1]), cell count and
 *                          build parameters (lo, inv, cell, eps: the 12 floats of grid_params.h)
 *   write_sub_bases        after the scan of the cell counts: the first leaf index TS[2k]
 *   gather_top_references  per top reference: its top cell's dense index and its triangle's faces
 *   leaf_domain_bits       per top reference: LD bits of the sub-grid cells its triangle overlaps
 *   leaf_compute_offsets   per top reference: counts per non-empty leaf (rank in LD)
 *   leaf_insert_indices    per top reference: the triangle into L
 * The rank counts LR and the scans are the rank build's and scan.h's kernels. A top reference is
 * its own "triangle" of the overlap iterator (common.h): its faces are gathered to index j, so the
 * exact test's cache (masks, pool) is kept per reference, as one triangle has a different cell
 * range in every sub-grid it enters. */
#define GP_SPACE __global /* one parameter block per sub-grid: more than a GPU's constant memory */
#include "common.h"
#include "rank.h"
#include "scan.h"

#define RES_BITS 10
#define RES_MASK ((1u << RES_BITS) - 1u)
#define MAX_SUB_RES RES_MASK

#ifdef cl_khr_fp64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
/* float32 division correctly rounded, as numpy's: OpenCL allows 2.5 ulp for a float quotient, but
 * the double quotient is correctly rounded and rounding it to float is exact (53 >= 2 * 24 + 2). */
inline float div_rn(float a, float b) { return (float)((double)a / (double)b); }
#else
inline float div_rn(float a, float b) { return a / b; }
#endif

/* The largest m in [1, MAX_SUB_RES] with float(m^k) <= p (1 on a flat axis, a == 0), the rule of
 * two_level.sub_resolutions: the float root is a guess that the two loops settle exactly. */
inline uint sub_res(float a, float p, uint k) {
    if (a <= 0.0f)
        return 1u;
    float guess = k == 1u ? p : pow(p, 1.0f / (float)k);
    ulong m = (ulong)minf(maxf(guess, 1.0f), (float)MAX_SUB_RES);
    ulong m1 = m + 1ul;
    while (m < MAX_SUB_RES && (float)(k == 1u ? m1 : k == 2u ? m1 * m1 : m1 * m1 * m1) <= p) {
        m = m1;
        m1 = m + 1ul;
    }
    while (m > 1ul && (float)(k == 1u ? m : k == 2u ? m * m : m * m * m) > p)
        m--;
    return (uint)m;
}

/* Per top cell c: with its domain bit set and dense index k, n = C[k + 1] - C[k] triangles give
 * the resolution m (per axis, a_i * n in float32), TS[2k + 1] = m packed, sizes[k + 1] = its cell
 * count (sizes[0] = 0, so the inclusive scan gives each sub-grid's first leaf), and sp[12k ..]
 * its box's build parameters in float32, as two_level.sub_geometry and overlap_eps form them. */
__kernel void sub_resolutions(__global const float *gp, uint mx, uint my, uint mz, __global const uint *TD,
                              __global const uint *TR, __global const uint *C, float ax, float ay, float az,
                              uint kdim, __global uint *TS, __global uint *sizes, __global float *sp) {
    uint c = get_global_id(0);
    if (c == 0)
        sizes[0] = 0;
    if (c >= mx * my * mz || !((TD[c >> 5] >> (c & 31u)) & 1u))
        return;
    uint k = rank_index(TD, TR, c);
    float n = (float)(C[k + 1] - C[k]);
    uint3 m = (uint3)(sub_res(ax, ax * n, kdim), sub_res(ay, ay * n, kdim), sub_res(az, az * n, kdim));
    TS[2 * k + 1] = m.x | (m.y << RES_BITS) | (m.z << (2 * RES_BITS));
    sizes[k + 1] = m.x * m.y * m.z;
    float3 xyz = (float3)((float)(c % mx), (float)((c / mx) % my), (float)(c / (mx * my)));
    float3 lo = gp_vec(gp, GP_BUILD_LO), cs = gp_vec(gp, GP_BUILD_CELL);
    float3 slo = lo + xyz * cs, shi = lo + (xyz + 1.0f) * cs;
    float3 ext = shi - slo, fm = convert_float3(m);
    float3 scell = (float3)(div_rn(ext.x, fm.x), div_rn(ext.y, fm.y), div_rn(ext.z, fm.z));
    float3 sinv = (float3)(div_rn(fm.x, ext.x), div_rn(fm.y, ext.y), div_rn(fm.z, ext.z));
    float3 mag = max3f((float3)(absf(slo.x), absf(slo.y), absf(slo.z)), (float3)(absf(shi.x), absf(shi.y), absf(shi.z)));
    float3 eps = scell * 1e-4f + mag * (4.0f / 8388608.0f); /* overlap.py EPS_CELL_FRACTION, EPS_ULPS */
    __global float *p = sp + 12 * (size_t)k;
    vstore3(slo, 0, p + GP_BUILD_LO);
    vstore3(sinv, 0, p + GP_BUILD_INV);
    vstore3(scell, 0, p + GP_BUILD_CELL);
    vstore3(eps, 0, p + GP_BUILD_EPS);
}

/* TS[2k] = the first leaf of sub-grid k: the exclusive prefix of the cell counts. */
__kernel void write_sub_bases(__global const uint *scanned, uint ntop, __global uint *TS) {
    uint k = get_global_id(0);
    if (k < ntop)
        TS[2 * k] = scanned[k];
}

/* Per top reference j: its top cell's dense index (the k with C[k] <= j < C[k + 1], by bisection;
 * every non-empty cell has a reference, so C is strictly increasing) and its triangle's faces. */
__kernel void gather_top_references(__global const uint *C, uint ntop, __global const uint *topL, uint nref,
                                    __global const uint *faces, __global uint *ref_cell, __global uint *ref_faces) {
    uint j = get_global_id(0);
    if (j >= nref)
        return;
    uint lo = 0, hi = ntop; /* C[lo] <= j < C[hi] */
    while (hi - lo > 1u) {
        uint mid = (lo + hi) >> 1;
        if (C[mid] <= j)
            lo = mid;
        else
            hi = mid;
    }
    ref_cell[j] = lo;
    uint t = topL[j];
    ref_faces[3 * j] = faces[3 * t];
    ref_faces[3 * j + 1] = faces[3 * t + 1];
    ref_faces[3 * j + 2] = faces[3 * t + 2];
}

/* The sub-grid cells top reference j overlaps, as leaf indices, through the overlap iterator on
 * its sub-grid's parameters. LEAF_VISIT(leaf) is the stage's work per leaf. */
#define FOR_EACH_LEAF(LEAF_VISIT)                                                                                  \
    uint j = get_global_id(0);                                                                                     \
    if (j >= nref)                                                                                                 \
        return;                                                                                                    \
    uint k = ref_cell[j], packed = TS[2 * k + 1], base = TS[2 * k];                                                \
    uint3 m = (uint3)(packed & RES_MASK, (packed >> RES_BITS) & RES_MASK, packed >> (2 * RES_BITS));              \
    __global const float *gp = sp + 12 * (size_t)k;                                                                \
    OverlapCells it = overlap_begin(verts, ref_faces, j, gp, m, masks, pool, pool_used, pool_cap);                \
    int3 cell;                                                                                                     \
    uint cid;                                                                                                      \
    while (overlap_next(&it, gp, m, &cell, &cid)) {                                                                \
        uint leaf = base + cid;                                                                                    \
        LEAF_VISIT(leaf);                                                                                          \
    }                                                                                                              \
    overlap_end(&it, j, masks);

#define LEAF_ARGS                                                                                                  \
    __global const float *verts, __global const uint *ref_faces, __global const uint *ref_cell, uint nref,         \
        __global const uint *TS, __global const float *sp

#define SET_BIT(leaf) atomic_or(&LD[(leaf) >> 5], 1u << ((leaf) & 31u))
__kernel void leaf_domain_bits(LEAF_ARGS, __global uint *LD, MASK_ARGS) { FOR_EACH_LEAF(SET_BIT) }

#define COUNT(leaf) atomic_inc(&counts[rank_index(LD, LR, (leaf))])
__kernel void leaf_compute_offsets(LEAF_ARGS, __global const uint *LD, __global const uint *LR, __global uint *counts,
                                   MASK_ARGS) {
    FOR_EACH_LEAF(COUNT)
}

/* After the inclusive scan, starts[r] is the end of leaf r's list; each reference decrements it. */
#define INSERT(leaf) L[atomic_dec(&starts[rank_index(LD, LR, (leaf))]) - 1u] = topL[j]
__kernel void leaf_insert_indices(LEAF_ARGS, __global const uint *LD, __global const uint *LR,
                                  __global const uint *topL, __global uint *starts, __global uint *L, MASK_ARGS) {
    FOR_EACH_LEAF(INSERT)
}

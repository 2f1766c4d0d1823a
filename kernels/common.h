/* Shared by the build kernels: the grid parameters, cell coordinates and the triangle–cell
 * overlap tests. The arithmetic here is mirrored operation for operation by
 * harness/grids/overlap.py; FP_CONTRACT OFF keeps the compiler from fusing a*b+c into an fma,
 * which would round differently from numpy and break the exact D comparison. */
#ifndef GRIDBENCH_COMMON_H
#define GRIDBENCH_COMMON_H
#pragma OPENCL FP_CONTRACT OFF

#include "grid_params.h" /* gp: the build's block, GP_BUILD_* */

/* The address space of gp. A one-level build passes one block in __constant memory; the two-level
 * build's leaf stages pass one block per sub-grid, more than a GPU's constant memory holds, so
 * kernels/build_two_level.cl defines it as __global. */
#ifndef GP_SPACE
#define GP_SPACE __constant
#endif

/* PoCL 3.0 turns fmin, fmax, fabs and floor into out-of-line calls that stop vectorisation
 * (docs/ARCHITECTURE.md, platform notes); these inline forms are exact for the finite inputs used here. */
inline float minf(float a, float b) { return a < b ? a : b; }
inline float maxf(float a, float b) { return a > b ? a : b; }
inline float absf(float a) { return as_float(as_uint(a) & 0x7fffffffu); }
inline float3 min3f(float3 a, float3 b) { return (float3)(minf(a.x, b.x), minf(a.y, b.y), minf(a.z, b.z)); }
inline float3 max3f(float3 a, float3 b) { return (float3)(maxf(a.x, b.x), maxf(a.y, b.y), maxf(a.z, b.z)); }

/* Count of trailing zeros (ctz is OpenCL 2.0; x != 0). */
inline uint ctz32(uint x) { return popcount((x & (0u - x)) - 1u); }
inline uint ctz64(ulong x) { return (uint)popcount((x & (0ul - x)) - 1ul); }

inline float3 gp_vec(GP_SPACE const float *gp, int at) {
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
inline void tri_cell_range(float3 a, float3 b, float3 c, GP_SPACE const float *gp, uint3 m,
                           int3 *cmin, int3 *cmax) {
    float3 lo = gp_vec(gp, GP_BUILD_LO), inv = gp_vec(gp, GP_BUILD_INV), eps = gp_vec(gp, GP_BUILD_EPS);
    float3 tmin = min3f(min3f(a, b), c);
    float3 tmax = max3f(max3f(a, b), c);
    *cmin = cell_coords(tmin - eps, lo, inv, m);
    *cmax = cell_coords(tmax + eps, lo, inv, m);
}

/* The exact triangle–box test, set up once per triangle (Schwarz and Seidel 2010): the same
 * separating axes as Akenine-Möller's SAT (the box's three, the triangle's normal, and the nine
 * edge-cross-axis ones, here as edge functions of the three 2D projections), with everything
 * that depends only on the triangle precomputed, so a cell costs a few multiply-adds. Positions
 * are relative to the grid's lo (small numbers: little rounding even at 1e6 offsets), and every
 * cell box is grown by eps on each side, which makes the test conservative under rounding. */
typedef struct {
    float3 tmin, tmax, n;
    float d1, d2;
    float2 nxy[3], nyz[3], nzx[3];
    float dxy[3], dyz[3], dzx[3];
} TriSetup;

inline float sign_of(float x) { return x >= 0.0f ? 1.0f : -1.0f; }

inline TriSetup tri_setup(float3 a, float3 b, float3 c, GP_SPACE const float *gp) {
    TriSetup s;
    float3 lo = gp_vec(gp, GP_BUILD_LO), cs = gp_vec(gp, GP_BUILD_CELL), eps = gp_vec(gp, GP_BUILD_EPS);
    float3 dp = (cs + eps) + eps;
    float3 v[3] = {a - lo, b - lo, c - lo};
    s.tmin = min3f(min3f(v[0], v[1]), v[2]);
    s.tmax = max3f(max3f(v[0], v[1]), v[2]);
    float3 e[3] = {v[1] - v[0], v[2] - v[1], v[0] - v[2]};
    float3 n;
    n.x = e[0].y * e[1].z - e[0].z * e[1].y;
    n.y = e[0].z * e[1].x - e[0].x * e[1].z;
    n.z = e[0].x * e[1].y - e[0].y * e[1].x;
    s.n = n;
    float3 cc = (float3)(n.x > 0.0f ? dp.x : 0.0f, n.y > 0.0f ? dp.y : 0.0f, n.z > 0.0f ? dp.z : 0.0f);
    s.d1 = n.x * (cc.x - v[0].x) + n.y * (cc.y - v[0].y) + n.z * (cc.z - v[0].z);
    s.d2 = n.x * ((dp.x - cc.x) - v[0].x) + n.y * ((dp.y - cc.y) - v[0].y) + n.z * ((dp.z - cc.z) - v[0].z);
    float sx = sign_of(n.x), sy = sign_of(n.y), sz = sign_of(n.z);
    for (int i = 0; i < 3; ++i) {
        float2 q = (float2)((-e[i].y) * sz, e[i].x * sz); /* xy */
        s.nxy[i] = q;
        s.dxy[i] = -(q.x * v[i].x + q.y * v[i].y) + maxf(0.0f, dp.x * q.x) + maxf(0.0f, dp.y * q.y);
        q = (float2)((-e[i].z) * sx, e[i].y * sx); /* yz */
        s.nyz[i] = q;
        s.dyz[i] = -(q.x * v[i].y + q.y * v[i].z) + maxf(0.0f, dp.y * q.x) + maxf(0.0f, dp.z * q.y);
        q = (float2)((-e[i].x) * sy, e[i].z * sy); /* zx */
        s.nzx[i] = q;
        s.dzx[i] = -(q.x * v[i].z + q.y * v[i].x) + maxf(0.0f, dp.z * q.x) + maxf(0.0f, dp.x * q.y);
    }
    return s;
}

inline bool tri_cell_overlap(const TriSetup *s, int3 cell, GP_SPACE const float *gp) {
    float3 cs = gp_vec(gp, GP_BUILD_CELL), eps = gp_vec(gp, GP_BUILD_EPS);
    float3 dp = (cs + eps) + eps;
    float3 p = convert_float3(cell) * cs - eps; /* the grown box is [p, p + dp] */
    float3 q = p + dp;
    if (p.x > s->tmax.x || p.y > s->tmax.y || p.z > s->tmax.z || q.x < s->tmin.x ||
        q.y < s->tmin.y || q.z < s->tmin.z)
        return false;
    float np = s->n.x * p.x + s->n.y * p.y + s->n.z * p.z;
    if ((np + s->d1) * (np + s->d2) > 0.0f)
        return false;
    for (int i = 0; i < 3; ++i) {
        if (s->nxy[i].x * p.x + s->nxy[i].y * p.y + s->dxy[i] < 0.0f)
            return false;
        if (s->nyz[i].x * p.y + s->nyz[i].y * p.z + s->dyz[i] < 0.0f)
            return false;
        if (s->nzx[i].x * p.z + s->nzx[i].y * p.x + s->dzx[i] < 0.0f)
            return false;
    }
    return true;
}

#ifdef OVERLAP_EXACT
#define CELL_OVERLAPS(setup, cell, gp) tri_cell_overlap(&(setup), cell, gp)
#define MASKED_OVERLAP 1
#else
#define CELL_OVERLAPS(setup, cell, gp) true
#define MASKED_OVERLAP 0
#endif

/* The cells a triangle overlaps, as an iterator: overlap_begin, then overlap_next until it returns
 * false (each call gives the next overlapped cell in loop order, x fastest), then overlap_end.
 * The exact test is cached per triangle, one bit per cell of its candidate range in loop order:
 * the first stage to visit a triangle runs the test and stores the bits; later stages read them
 * (a pooled range's set bits only, overlap_next_known) instead of repeating the SAT, which
 * dominates these stages. masks[t] = 0: not known; bit 31 clear: the bits themselves (ranges of
 * at most 31 cells); bit 31 set: the low bits are the offset of the range's words in `pool`,
 * which the first stage takes with an atomic bump of pool_used and uses only while it fits in
 * pool_cap words (else the triangle stays "not known" and is tested again: same cells either
 * way). Game-like scenes need the pool: most of the Fairy Forest stand-in's candidate cells lie
 * in ranges over 32 cells. The bbox test needs no cache. Kernels that visit overlapped cells take
 * MASK_ARGS.
 *
 * A range of 32 cells or more that a stage tests is walked only where the triangle's plane can
 * reach: per slab (fixed z) over the rows y the plane can reach in it, per row (fixed y, z) over
 * the x interval it can reach there (plane_cells), so a large triangle costs about the cells near
 * its plane, not its bounding box. A bit keeps the index k of its cell in the whole range,
 * whatever the intervals: the pool writer stores zero words for the words it jumps over
 * (pool_skip_to), so a skipped cell reads as 0, as the SAT would answer. Smaller ranges are
 * walked whole, their known bits read in loop order: their rows are short, and an interval, or a
 * cell coordinate from a bit's index, costs about as much as the tests it would save. */
#define MASK_ARGS __global uint *masks, __global uint *pool, __global uint *pool_used, uint pool_cap
#define MASK_POOLED 0x80000000u
#define PLANE_MAX_CELL (1 << 20) /* intervals only where cell x, y convert to float with room to spare */

typedef struct {
    int3 lo, hi;     /* the candidate range */
    int3 next;       /* the next candidate cell to visit */
    int xend, yend;  /* the last candidate of its row's interval, the last row of its slab's */
    uint k;          /* its index in loop order over the whole range */
    uint w;          /* known bits: the word being read (its remaining bits in `found`) */
    uint nx, ny;     /* the range's extent in x and y */
    uint need;       /* the range's pool words */
    bool small;      /* at most 31 candidates: the bits fit in masks[t] */
    bool single;     /* one candidate: inside its one grown cell, kept untested */
    bool plane;      /* slabs and rows are walked over their plane intervals only */
    float slack;     /* plane intervals: the margin on n.p, beyond any rounding of theirs or the SAT's */
    float dlo, dhi;  /* plane intervals: min and max of the SAT's plane offsets d1, d2 */
    float2 hx, hy;   /* plane intervals: the range of n.x p.x, n.y p.y over the candidates */
    float gz;        /* plane intervals: n.z p.z in the current slab */
    uint known;      /* masks[t] as the stage found it */
    bool pooled;     /* known is an offset into the pool */
    bool write;      /* this stage runs the test and fills pool words */
    __global uint *words;
    uint found, off; /* bits being gathered (or, known, still to visit), the pool offset taken */
    TriSetup setup;
} OverlapCells;

/* The plane intervals. The SAT's plane test keeps a cell whose grown box has low corner p
 * (relative to lo, as the SAT's) iff n.p lies between -d1 and -d2. Along one axis, with the other
 * terms of n.p bounded, that asks coef * p to lie in [vlo, vhi] (bounds that hold the slack):
 * plane_cells gives the candidates lo .. hi that can, c0 .. c1, one cell more each side, or false
 * when none can, from h, the range of coef * p over lo .. hi. Where coef is too small to divide by,
 * or coef * p varies by less than the slack, the axis is kept whole. */
inline bool plane_cells(float coef, float vlo, float vhi, float2 h, float slack, float eps, float inv, int lo,
                        int hi, int *c0, int *c1) {
    *c0 = lo;
    *c1 = hi;
    if (vlo > h.y || vhi < h.x)
        return false;
    if (absf(coef) < 0x1p-100f || h.y - h.x <= slack)
        return true;
    float t0 = vlo / coef, t1 = vhi / coef; /* bounds on p; finite or infinite, never NaN */
    float a = (minf(t0, t1) + eps) * inv, b = (maxf(t0, t1) + eps) * inv;
    float flo = (float)(lo - 1), fhi = (float)(hi + 1);
    a = minf(maxf(a, flo), fhi);
    b = minf(maxf(b, flo), fhi);
    /* floor(a) - 1 and floor(b) + 1 (a, b >= -1 here, so truncating them + 2 is floor) */
    *c0 = max(lo, (int)(a + 2.0f) - 3);
    *c1 = min(hi, (int)(b + 2.0f) - 1);
    return *c0 <= *c1;
}

/* The rows y0 .. y1 of slab z that the plane can reach: n.y p.y + n.x p.x must lie between
 * -(gz + d1) and -(gz + d2), with n.x p.x anywhere in hx. */
inline bool plane_slab(OverlapCells *it, int z, GP_SPACE const float *gp, int *y0, int *y1) {
    float3 cs = gp_vec(gp, GP_BUILD_CELL), eps = gp_vec(gp, GP_BUILD_EPS), inv = gp_vec(gp, GP_BUILD_INV);
    it->gz = it->setup.n.z * ((float)z * cs.z - eps.z);
    float vlo = (-(it->gz + it->dhi) - it->hx.y) - it->slack, vhi = (-(it->gz + it->dlo) - it->hx.x) + it->slack;
    return plane_cells(it->setup.n.y, vlo, vhi, it->hy, it->slack, eps.y, inv.y, it->lo.y, it->hi.y, y0, y1);
}

/* The candidates x0 .. x1 of row (y, z) that the plane can reach: n.x p.x must lie between
 * -(g + d1) and -(g + d2), g = n.y p.y + n.z p.z. */
inline bool plane_row(const OverlapCells *it, int y, GP_SPACE const float *gp, int *x0, int *x1) {
    float3 cs = gp_vec(gp, GP_BUILD_CELL), eps = gp_vec(gp, GP_BUILD_EPS), inv = gp_vec(gp, GP_BUILD_INV);
    float g = it->setup.n.y * ((float)y * cs.y - eps.y) + it->gz;
    float vlo = -(g + it->dhi) - it->slack, vhi = -(g + it->dlo) + it->slack;
    return plane_cells(it->setup.n.x, vlo, vhi, it->hx, it->slack, eps.x, inv.x, it->lo.x, it->hi.x, x0, x1);
}

/* The pool writer moves on to word `wto`: the word it was gathering is stored, and the words it
 * jumps over are stored as zero (their cells were skipped, so none overlaps). */
inline void pool_skip_to(OverlapCells *it, uint wto) {
    uint w = it->k >> 5;
    if (!it->write || wto == w)
        return;
    it->words[w] = it->found;
    it->found = 0u;
    for (++w; w < wto; ++w)
        it->words[w] = 0u;
}

/* Moves the plane walk to the first candidate of the first row from (next.y, next.z) on that the
 * plane reaches (next.z > hi.z when none is left): the next row of the slab, else of a later slab. */
inline void overlap_row(OverlapCells *it, GP_SPACE const float *gp) {
    int x0 = it->lo.x, x1 = it->hi.x;
    while (it->next.z <= it->hi.z) {
        if (it->next.y > it->yend) { /* the slab is done */
            if (++it->next.z > it->hi.z)
                break;
            int y0 = it->lo.y, y1 = it->hi.y;
            bool reached = plane_slab(it, it->next.z, gp, &y0, &y1);
            it->next.y = reached ? y0 : y1 + 1;
            it->yend = y1;
            if (!reached)
                continue;
        }
        if (plane_row(it, it->next.y, gp, &x0, &x1))
            break;
        it->next.y++;
    }
    it->next.x = x0;
    it->xend = x1;
    uint to = it->nx * ((uint)(it->next.y - it->lo.y) + it->ny * (uint)(it->next.z - it->lo.z));
    if (it->next.z > it->hi.z)
        to = it->nx * it->ny * (uint)(it->hi.z - it->lo.z + 1); /* the range's end */
    else
        to += (uint)(x0 - it->lo.x);
    pool_skip_to(it, to >> 5);
    it->k = to;
}

/* The plane intervals' bounds, or false where they cannot be trusted (huge or tiny magnitudes, cell
 * coordinates near float precision): then the range is walked whole. slack bounds, with a wide
 * factor, the rounding of n.p + d in the SAT and in the intervals (a few float32 ulps of `size`,
 * the sum of the magnitudes of its terms over the range), plus an absolute term for the SAT's
 * product of the two corners' values, which may underflow to 0 (a kept cell) below it. */
inline bool plane_setup(OverlapCells *it, GP_SPACE const float *gp) {
    float3 cs = gp_vec(gp, GP_BUILD_CELL), eps = gp_vec(gp, GP_BUILD_EPS);
    float3 p0 = convert_float3(it->lo) * cs - eps, p1 = convert_float3(it->hi) * cs - eps;
    float3 n = it->setup.n;
    it->dlo = minf(it->setup.d1, it->setup.d2);
    it->dhi = maxf(it->setup.d1, it->setup.d2);
    it->hx = (float2)(minf(n.x * p0.x, n.x * p1.x), maxf(n.x * p0.x, n.x * p1.x));
    it->hy = (float2)(minf(n.y * p0.y, n.y * p1.y), maxf(n.y * p0.y, n.y * p1.y));
    float3 far = convert_float3(it->hi + 1) * cs + eps; /* bounds |p| over the range */
    float size = ((absf(n.x) * far.x + absf(n.y) * far.y) + absf(n.z) * far.z) + (absf(it->dlo) + absf(it->dhi));
    it->slack = size * 0x1p-16f + 0x1p-60f;
    return size < 0x1p100f && it->hi.x < PLANE_MAX_CELL && it->hi.y < PLANE_MAX_CELL; /* false for NaN too */
}

inline OverlapCells overlap_begin(__global const float *verts, __global const uint *faces, uint t,
                                  GP_SPACE const float *gp, uint3 m, __global uint *masks, __global uint *pool,
                                  __global uint *pool_used, uint pool_cap) {
    OverlapCells it;
    float3 a, b, c;
    load_triangle(verts, faces, t, &a, &b, &c);
    tri_cell_range(a, b, c, gp, m, &it.lo, &it.hi);
    int3 n = it.hi - it.lo + 1;
    uint cells = (uint)(n.x * n.y * n.z);
    it.next = it.lo;
    it.xend = it.hi.x;
    it.yend = it.hi.y;
    it.k = 0u;
    it.nx = (uint)n.x;
    it.ny = (uint)n.y;
    it.need = (cells + 31u) >> 5;
    it.small = cells < 32u;
    it.single = cells == 1u;
    it.known = MASKED_OVERLAP ? masks[t] : 0u;
    it.pooled = (it.known & MASK_POOLED) != 0u;
    it.words = pool + (it.pooled ? it.known & ~MASK_POOLED : 0u);
    it.write = false;
    it.found = 0u;
    it.off = 0u;
    it.w = 0u;
    it.plane = false;
    if (it.pooled) { /* read from the set bits: no test, no intervals */
        it.found = it.words[0];
        return it;
    }
    if (MASKED_OVERLAP && !it.known && !it.single)
        it.setup = tri_setup(a, b, c, gp);
    if (MASKED_OVERLAP && !it.known && !it.small) {
        it.off = atomic_add(pool_used, it.need);
        it.write = it.off <= pool_cap && it.need <= pool_cap - it.off;
        it.words = pool + it.off;
        if (plane_setup(&it, gp)) {
            it.plane = true;
            it.next = (int3)(it.lo.x, 1, it.lo.z - 1); /* before the first slab: overlap_row starts it */
            it.yend = 0;
            overlap_row(&it, gp);
        }
    }
    return it;
}

/* Whether candidate k (cell `cell`) is overlapped: from a small range's known bits, or tested and
 * recorded for the stages after. */
inline bool overlap_visit(OverlapCells *it, int3 cell, uint k, GP_SPACE const float *gp) {
    bool in = it->known ? ((it->known >> k) & 1u) != 0u : (it->single || CELL_OVERLAPS(it->setup, cell, gp));
    if (it->write) { /* a large triangle whose bits go to the pool */
        it->found |= (in ? 1u : 0u) << (k & 31u);
        if ((k & 31u) == 31u) {
            it->words[k >> 5] = it->found;
            it->found = 0u;
        }
    } else if (in && it->small) {
        it->found |= 1u << k;
    }
    return in;
}

/* The next overlapped cell from a large range's pooled bits: the next set bit, words of zeros
 * skipped whole. */
inline bool overlap_next_known(OverlapCells *it, uint3 m, int3 *cell, uint *cid) {
    while (!it->found) {
        if (++it->w >= it->need)
            return false;
        it->found = it->words[it->w];
    }
    uint k = (it->w << 5) + ctz32(it->found);
    it->found &= it->found - 1u;
    uint row = k / it->nx;
    int3 c = it->lo + (int3)((int)(k - row * it->nx), (int)(row % it->ny), (int)(row / it->ny));
    *cell = c;
    *cid = (uint)c.x + m.x * ((uint)c.y + m.y * (uint)c.z);
    return true;
}

/* The next overlapped cell (*cell, and its id *cid); false when the range is done. */
inline bool overlap_next(OverlapCells *it, GP_SPACE const float *gp, uint3 m, int3 *cell, uint *cid) {
    if (it->pooled)
        return overlap_next_known(it, m, cell, cid);
    while (it->next.z <= it->hi.z) {
        int3 c = it->next;
        bool in = overlap_visit(it, c, it->k, gp);
        it->k++;
        it->next.x++;
        if (it->next.x > it->xend) {
            if (it->plane) {
                it->next.y++;
                overlap_row(it, gp);
            } else { /* the whole range, row after row */
                it->next.x = it->lo.x;
                if (++it->next.y > it->hi.y) {
                    it->next.y = it->lo.y;
                    it->next.z++;
                }
            }
        }
        if (in) {
            *cell = c;
            *cid = (uint)c.x + m.x * ((uint)c.y + m.y * (uint)c.z);
            return true;
        }
    }
    return false;
}

/* Stores what this stage learnt about triangle t for the stages after it. */
inline void overlap_end(OverlapCells *it, uint t, __global uint *masks) {
    pool_skip_to(it, it->need); /* the last word, and zeros for any words after it */
    if (MASKED_OVERLAP && !it->known && it->small)
        masks[t] = it->found;
    if (it->write)
        masks[t] = MASK_POOLED | it->off;
}

#endif

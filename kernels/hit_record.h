/* What a closest-hit trace writes per ray, tr_store_record for every walk: the hit (t, inf on a miss;
 * the triangle, -1 on a miss; u, v, 0 on a miss) and TR_COUNTER_WORDS counter words (the host reads
 * them as harness.trace.rays.Hits' cells, tests, leaf_cells and entries):
 *   0 cells looked up, at every level (one-level grids: the grid's cells; the two-level grid: its
 *     top cells and the sub-grid cells, the leaves, together),
 *   1 triangles tested (past the slice walk's cull),
 *   2 leaves among the cells of word 0 (0 on a one-level grid; top cells = word 0 - word 2),
 *   3 reference entries read from L (the DDA walks test every entry they read, so there it equals
 *     word 1; the slice walk reads a cell's entries once for all live rays of its packet and culls
 *     them before testing, and each live ray counts them; run lists, TR_RUNS, count the ids their
 *     words hold, so every counter equals the plain lists').
 * A packet's lookups and tests serve all its live rays at once, and each of them counts them. */
#ifndef GRIDBENCH_HIT_RECORD_H
#define GRIDBENCH_HIT_RECORD_H
#include "trace_math.h"

#define TR_COUNTER_WORDS 4

inline void tr_store_record(uint i, int prim, float t, float u, float v, uint cells, uint tests, uint leaves,
                            uint entries, __global float *restrict hit_t, __global int *restrict hit_prim,
                            __global float *restrict hit_u, __global float *restrict hit_v,
                            __global uint *restrict counters) {
    bool h = prim >= 0;
    hit_t[i] = h ? t : TR_INF;
    hit_prim[i] = prim;
    hit_u[i] = h ? u : 0.0f;
    hit_v[i] = h ? v : 0.0f;
    __global uint *c = counters + TR_COUNTER_WORDS * (size_t)i;
    c[0] = cells;
    c[1] = tests;
    c[2] = leaves;
    c[3] = entries;
}

#endif

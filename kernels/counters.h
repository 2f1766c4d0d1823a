/* The per-ray counters of a closest-hit trace, TR_COUNTER_WORDS words per ray (the host reads them
 * as harness.trace.rays.Hits' cells, tests, leaf_cells and entries):
 *   0 cells looked up, at every level (one-level grids: the grid's cells; the two-level grid: its
 *     top cells and the sub-grid cells, the leaves, together),
 *   1 triangles tested (past the slice walk's cull),
 *   2 leaves among the cells of word 0 (0 on a one-level grid; top cells = word 0 - word 2),
 *   3 reference entries read from L (the DDA walks test every entry they read, so there it equals
 *     word 1; the slice walk reads a cell's entries once for all live rays of its packet and culls
 *     them before testing, and each live ray counts them).
 * A packet's lookups and tests serve all its live rays at once, and each of them counts them. */
#ifndef GRIDBENCH_COUNTERS_H
#define GRIDBENCH_COUNTERS_H

#define TR_COUNTER_WORDS 4

inline void tr_store_counters(__global uint *restrict counters, uint i, uint cells, uint tests, uint leaves,
                              uint entries) {
    __global uint *c = counters + TR_COUNTER_WORDS * (size_t)i;
    c[0] = cells;
    c[1] = tests;
    c[2] = leaves;
    c[3] = entries;
}

#endif

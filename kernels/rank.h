/* The rank layout: a compressed grid with no FILLOFFSETS. Non-empty cells are
 * numbered densely in cell order, and the dense index of cell c is its rank among the set bits
 * of D: R[b] counts the set bits of D words [0, b * RANK_W) (a prefix count per block of RANK_W
 * words, R[nblocks] = nonEmpty), to which the popcounts of the words of c's block before c's word
 * and of c's own word below bit c & 31 are added. The dense cell k owns L[C[k] .. C[k + 1]).
 * Self-contained: both the build kernels and trace_grid.h include it. */
#ifndef GRIDBENCH_RANK_H
#define GRIDBENCH_RANK_H

#ifndef RANK_W
#define RANK_W 8 /* D words per prefix count: 256 cells, one R word per 32 bytes of D */
#endif

/* Population count written out: the bit trick compiles to straight-line integer code (or the
 * CPU's popcnt) on every device, where PoCL may turn a builtin into an out-of-line call. */
inline uint rank_popc(uint x) {
    x = x - ((x >> 1) & 0x55555555u);
    x = (x & 0x33333333u) + ((x >> 2) & 0x33333333u);
    x = (x + (x >> 4)) & 0x0f0f0f0fu;
    return (x * 0x01010101u) >> 24;
}

/* Dense index of cell c (meaningful only where c's domain bit is set). */
inline uint rank_index(__global const uint *restrict D, __global const uint *restrict R, uint c) {
    uint w = c >> 5;
    uint k = w - w % RANK_W;
    uint r = R[w / RANK_W];
    for (; k < w; ++k)
        r += rank_popc(D[k]);
    return r + rank_popc(D[w] & ((1u << (c & 31u)) - 1u));
}
#endif

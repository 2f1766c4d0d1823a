/* Run lists (harness/grids/runs.py) from a grid's plain lists, one work-item per list head: L[h[i],
 * h[i + 1]) is copied to S and sorted there by triangle id (sort_lists), its runs of consecutive ids are
 * counted in words of at most RUN_MAX ids each (count_runs, into w[i + 1], w[0] = 0, which the
 * project's inclusive scan, scan.h, turns into the word starts), and written as
 * start | (len - 1) << ID_BITS from w[i] (write_runs). Splitting a run after RUN_MAX ids keeps the
 * length field in its 32 - ID_BITS bits. */
#include "scan.h"

#define RUN_MAX (1u << (32 - ID_BITS)) /* 2^(32 - ID_BITS) ids at most per word */

/* Shell sort of S[b, e) ascending with the gaps 3g + 1 (1, 4, 13, 40, ...): an insertion sort on
 * short lists (gap 1 only), and no quadratic time on a cell that holds most of a scene. */
__kernel void sort_lists(__global const uint *restrict h, uint heads, __global const uint *restrict L,
                         __global uint *restrict S) {
    uint i = get_global_id(0);
    if (i >= heads)
        return;
    uint b = h[i], n = h[i + 1] - b;
    __global uint *s = S + b;
    for (uint k = 0; k < n; k++)
        s[k] = L[b + k];
    uint gap = 1;
    while (gap < n / 3)
        gap = 3 * gap + 1;
    for (; gap > 0; gap /= 3)
        for (uint k = gap; k < n; k++) {
            uint v = s[k], m = k;
            for (; m >= gap && s[m - gap] > v; m -= gap)
                s[m] = s[m - gap];
            s[m] = v;
        }
}

/* Whether the word that began at index first of the sorted list s[0, n) ends before index k
 * (0 < k <= n): at the list's end, where the ids stop being consecutive, or after RUN_MAX ids. */
inline bool run_word_ends(__global const uint *s, uint first, uint k, uint n) {
    return k == n || s[k] != s[k - 1] + 1u || k - first == RUN_MAX;
}

__kernel void count_runs(__global const uint *restrict h, uint heads, __global const uint *restrict S,
                         __global uint *restrict w) {
    uint i = get_global_id(0);
    if (i == 0)
        w[0] = 0;
    if (i >= heads)
        return;
    __global const uint *s = S + h[i];
    uint n = h[i + 1] - h[i], words = 0, first = 0;
    for (uint k = 1; k <= n; k++)
        if (run_word_ends(s, first, k, n))
            words++, first = k;
    w[i + 1] = words;
}

__kernel void write_runs(__global const uint *restrict h, uint heads, __global const uint *restrict S,
                         __global const uint *restrict w, __global uint *restrict R) {
    uint i = get_global_id(0);
    if (i >= heads)
        return;
    __global const uint *s = S + h[i];
    uint n = h[i + 1] - h[i], o = w[i], first = 0;
    for (uint k = 1; k <= n; k++)
        if (run_word_ends(s, first, k, n)) {
            R[o++] = s[first] | ((k - first - 1u) << ID_BITS);
            first = k;
        }
}

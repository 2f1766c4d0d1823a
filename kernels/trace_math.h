/* The ray side's scalar arithmetic: min, max, a finiteness test and the ray-slab clip. Written with
 * plain comparisons and ternaries on purpose: PoCL 3.0 turns builtins such as fmin, fmax, fabs and
 * floor into out-of-line calls that stop vectorisation (docs/ARCHITECTURE.md, platform notes).
 * Prefixed tr_ so that a program may also hold the build's common.h. */
#ifndef GRIDBENCH_TRACE_MATH_H
#define GRIDBENCH_TRACE_MATH_H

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

#endif

/* The lanes of the packet kernels (TR_PACKET rays per work-item: the DDA packet, 8; the slice walk,
 * 8 or 16): lane types, horizontal reductions and the hit record's store. PoCL cannot vectorise a
 * walk across work-items (its trip count varies per ray), so the packets hold their rays in the
 * lanes of explicit float8/float16 vectors; any() and min are written out because the builtins
 * are out-of-line calls there.
 *
 * Types: TRF, TRI, TRU (float, int mask, uint lanes; masks are -1 / 0); TRR the type of t inside a
 * test (TR_REAL of intersect.h: double lanes for INTERSECT_MT64, else TRF), with TR_R (to TRR),
 * TR_RF (back to float), TR_RM (a TRR comparison to a TRI mask) and TR_RS (a TRI mask to select
 * TRR lanes). TR_LANES(X) and TR_SLANES(X) expand X(component, index) once per lane: the one place
 * that needs macros, because a lane's suffix (.s0 .. .sf) cannot be a function argument. */
#ifndef GRIDBENCH_LANES_H
#define GRIDBENCH_LANES_H
#include "hit_record.h"
#include "intersect.h"
#include "trace_math.h"

#if !defined(TR_PACKET) || (TR_PACKET != 8 && TR_PACKET != 16)
#error "lanes.h needs TR_PACKET=8 or 16"
#endif

#define TR_LANES(X) X(0, 0) X(1, 1) X(2, 2) X(3, 3) X(4, 4) X(5, 5) X(6, 6) X(7, 7) /* (component, index) */

inline bool tr_any8(int8 m) {
    int4 a = m.lo | m.hi;
    int2 b = a.lo | a.hi;
    return (b.x | b.y) != 0;
}
inline float8 tr_min8(float8 a, float8 b) { return a < b ? a : b; }
inline float tr_hmin8(float8 a) {
    float4 b = a.lo < a.hi ? a.lo : a.hi;
    float2 c = b.lo < b.hi ? b.lo : b.hi;
    return c.x < c.y ? c.x : c.y;
}
inline float tr_hmax8(float8 a) {
    float4 b = a.lo > a.hi ? a.lo : a.hi;
    float2 c = b.lo > b.hi ? b.lo : b.hi;
    return c.x > c.y ? c.x : c.y;
}
inline float tr_hsum8(float8 a) {
    float4 b = a.lo + a.hi;
    float2 c = b.lo + b.hi;
    return c.x + c.y;
}

#if TR_PACKET == 8
typedef float8 TRF;
typedef int8 TRI;
typedef uint8 TRU;
#define TR_AS_U as_uint8
#define TR_ANY tr_any8
#define TR_MIN tr_min8
#define tr_hmin tr_hmin8
#define tr_hmax tr_hmax8
#define tr_hsum tr_hsum8
#define TR_SLANES TR_LANES
#define TR_CVD convert_double8
#define TR_CVF convert_float8
#define TR_CVL convert_long8
#define TR_CVI convert_int8
#define TRD double8
#define TRL long8
#else
typedef float16 TRF;
typedef int16 TRI;
typedef uint16 TRU;
#define TR_AS_U as_uint16
/* The high 8 lanes of a 16-lane vector. TR_HI_BY_LANE (harness.cl.PLATFORM_OPTIONS, Oclgrind)
 * gathers them one by one: Oclgrind 21.10's uninitialised-value check compares each shufflevector
 * mask element with llvm::Value::UndefValueVal (11 there) instead of the undef mask element, so
 * the 8..15 mask of .hi marks lane 11 uninitialised. Both forms give the same lanes. */
#if defined(TR_HI_BY_LANE)
#define TR_HI(T, a) ((T)((a).s8, (a).s9, (a).sa, (a).sb, (a).sc, (a).sd, (a).se, (a).sf))
#else
#define TR_HI(T, a) ((a).hi)
#endif
inline bool TR_ANY(int16 m) { return tr_any8(m.lo | TR_HI(int8, m)); }
inline float16 TR_MIN(float16 a, float16 b) { return a < b ? a : b; }
inline float tr_hmin(float16 a) { return tr_hmin8(a.lo < TR_HI(float8, a) ? a.lo : TR_HI(float8, a)); }
inline float tr_hmax(float16 a) { return tr_hmax8(a.lo > TR_HI(float8, a) ? a.lo : TR_HI(float8, a)); }
inline float tr_hsum(float16 a) { return tr_hsum8(a.lo + TR_HI(float8, a)); }
#define TR_SLANES(X) TR_LANES(X) X(8, 8) X(9, 9) X(a, 10) X(b, 11) X(c, 12) X(d, 13) X(e, 14) X(f, 15)
#define TR_CVD convert_double16
#define TR_CVF convert_float16
#define TR_CVL convert_long16
#define TR_CVI convert_int16
#define TRD double16
#define TRL long16
#endif
inline TRF tr_pickv(TRF x, TRF y, TRF z, int k) { return k == 0 ? x : (k == 1 ? y : z); }

#if defined(INTERSECT_MT64)
typedef TRD TRR;
#define TR_R(x) TR_CVD(x)
#define TR_RF(x) TR_CVF(x)
#define TR_RM(c) TR_CVI(c)
#define TR_RS(m) TR_CVL(m)
#else
typedef TRF TRR;
#define TR_R(x) (x)
#define TR_RF(x) (x)
#define TR_RM(c) (c)
#define TR_RS(m) (m)
#endif

/* A packet's hit records and counters, one lane per ray i0 + lane; lanes past n write nothing. */
inline __attribute__((always_inline)) void tr_store_lanes(uint i0, uint n, TRI prim, TRF t, TRF u, TRF v, TRU cells,
                                                          TRU tests, TRU leaves, TRU entries,
                                                          __global float *restrict hit_t,
                                                          __global int *restrict hit_prim,
                                                          __global float *restrict hit_u,
                                                          __global float *restrict hit_v,
                                                          __global uint *restrict counters) {
#define TR_STORE_LANE(l, j)                                                                      \
    if (i0 + j < n)                                                                              \
        tr_store_record(i0 + j, prim.s##l, t.s##l, u.s##l, v.s##l, cells.s##l, tests.s##l, leaves.s##l, \
                        entries.s##l, hit_t, hit_prim, hit_u, hit_v, counters);
    TR_SLANES(TR_STORE_LANE)
#undef TR_STORE_LANE
}

#endif

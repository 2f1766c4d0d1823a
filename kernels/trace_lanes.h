/* The packet kernels' lanes (TR_PACKET rays per work-item: the DDA packet, 8, and the slice walk,
 * 8 or 16; included by trace.cl): lane types and helpers, and the intersection variants of
 * trace.h on lanes, operation for operation, so that a lane's hits are those of tr_intersect.
 *
 * Types: TRF, TRI, TRU (float, int mask, uint lanes); TRR the type of t inside a test (TR_REAL of
 * trace.h: double lanes for INTERSECT_MT64, else TRF), with TR_R (to TRR), TR_RF (back to float),
 * TR_RM (a TRR comparison to a TRI mask) and TR_RS (a TRI mask to select TRR lanes).
 * tr_test_lanes(m, corners, ray, Tb, pre, &tt, &uu, &vv) returns the lanes of m that pass all but
 * the t range test; corners are lane vectors (each lane its triangle, the DDA packet) or one
 * triangle broadcast (the slice walk). INTERSECT_MT's lanes stay the TR_MT_LANES macro of trace.cl,
 * which the slice walk feeds scalar corners (edges formed once). tr_pre_lanes holds the per-lane
 * tr_setup (watertight's shear), filled lane by lane by TR_PRE_LANE from the scalar tr_setup. */
#ifndef GRIDBENCH_TRACE_LANES_H
#define GRIDBENCH_TRACE_LANES_H

/* Statement per lane X(component, index), horizontal min, max, sum of 8 lanes. */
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
#elif TR_PACKET == 16
typedef float16 TRF;
typedef int16 TRI;
typedef uint16 TRU;
#define TR_AS_U as_uint16
inline bool TR_ANY(int16 m) { return tr_any8(m.lo | m.hi); }
inline float16 TR_MIN(float16 a, float16 b) { return a < b ? a : b; }
inline float tr_hmin(float16 a) { return tr_hmin8(a.lo < a.hi ? a.lo : a.hi); }
inline float tr_hmax(float16 a) { return tr_hmax8(a.lo > a.hi ? a.lo : a.hi); }
inline float tr_hsum(float16 a) { return tr_hsum8(a.lo + a.hi); }
#define TR_SLANES(X) TR_LANES(X) X(8, 8) X(9, 9) X(a, 10) X(b, 11) X(c, 12) X(d, 13) X(e, 14) X(f, 15)
#define TR_CVD convert_double16
#define TR_CVF convert_float16
#define TR_CVL convert_long16
#define TR_CVI convert_int16
#define TRD double16
#define TRL long16
#else
#error "TR_PACKET is 8 or 16"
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

#if defined(INTERSECT_WATERTIGHT)
typedef struct {
    TRI kx, ky, kz;
    TRF sx, sy, sz;
} tr_pre_lanes;
#define TR_PRE_LANE(P, l, dx, dy, dz)                                                            \
    {                                                                                            \
        tr_pre p_;                                                                               \
        tr_setup(dx, dy, dz, &p_);                                                               \
        P.kx.s##l = p_.kx, P.ky.s##l = p_.ky, P.kz.s##l = p_.kz;                                 \
        P.sx.s##l = p_.sx, P.sy.s##l = p_.sy, P.sz.s##l = p_.sz;                                 \
    }
inline TRF tr_pickl(TRF x, TRF y, TRF z, TRI k) { return k == 0 ? x : (k == 1 ? y : z); }

/* tr_intersect (INTERSECT_WATERTIGHT) on lanes, operation for operation; the float64 recomputation
 * of edge functions that round to 0 runs on the lanes that need it, when any does. */
inline __attribute__((always_inline)) TRI tr_test_lanes(TRI m, TRF Ax, TRF Ay, TRF Az, TRF Bx, TRF By, TRF Bz,
                                                        TRF Cx, TRF Cy, TRF Cz, TRF Ox, TRF Oy, TRF Oz,
                                                        TRF Dx, TRF Dy, TRF Dz, TRF Tb, const tr_pre_lanes *p,
                                                        TRR *tt, TRF *uu, TRF *vv) {
    TRF bx0 = Tb * Dx, by0 = Tb * Dy, bz0 = Tb * Dz;
    TRF a0 = (Ax - Ox) - bx0, a1 = (Ay - Oy) - by0, a2 = (Az - Oz) - bz0;
    TRF b0 = (Bx - Ox) - bx0, b1 = (By - Oy) - by0, b2 = (Bz - Oz) - bz0;
    TRF c0 = (Cx - Ox) - bx0, c1 = (Cy - Oy) - by0, c2 = (Cz - Oz) - bz0;
    TRI kx = p->kx, ky = p->ky, kz = p->kz;
    TRF az = tr_pickl(a0, a1, a2, kz), bz = tr_pickl(b0, b1, b2, kz), cz = tr_pickl(c0, c1, c2, kz);
    TRF ax = tr_pickl(a0, a1, a2, kx) - p->sx * az, ay = tr_pickl(a0, a1, a2, ky) - p->sy * az;
    TRF bx = tr_pickl(b0, b1, b2, kx) - p->sx * bz, by = tr_pickl(b0, b1, b2, ky) - p->sy * bz;
    TRF cx = tr_pickl(c0, c1, c2, kx) - p->sx * cz, cy = tr_pickl(c0, c1, c2, ky) - p->sy * cz;
    TRF U = cx * by - cy * bx, V = ax * cy - ay * cx, W = bx * ay - by * ax;
#if defined(TR_FP64)
    TRI z = m & ((U == 0.0f) | (V == 0.0f) | (W == 0.0f));
    if (TR_ANY(z)) {
        TRD dax = TR_CVD(ax), day = TR_CVD(ay), dbx = TR_CVD(bx), dby = TR_CVD(by), dcx = TR_CVD(cx), dcy = TR_CVD(cy);
        U = z ? TR_CVF(dcx * dby - dcy * dbx) : U;
        V = z ? TR_CVF(dax * dcy - day * dcx) : V;
        W = z ? TR_CVF(dbx * day - dby * dax) : W;
    }
#endif
    TRI ok = m & ~(((U < 0.0f) | (V < 0.0f) | (W < 0.0f)) & ((U > 0.0f) | (V > 0.0f) | (W > 0.0f)));
    TRF det = U + V + W;
    ok &= (det > 0.0f) | (det < 0.0f);
    TRF T = U * (p->sz * az) + V * (p->sz * bz) + W * (p->sz * cz);
    TRF inv = 1.0f / det;
    *tt = T * inv;
    *uu = V * inv;
    *vv = W * inv;
    return ok;
}
#else
typedef struct { int unused; } tr_pre_lanes;
#define TR_PRE_LANE(P, l, dx, dy, dz)
#endif

#if defined(INTERSECT_MT64)
/* tr_intersect (INTERSECT_MT64) on lanes, operation for operation, in double lanes. */
inline __attribute__((always_inline)) TRI tr_test_lanes(TRI m, TRF Ax, TRF Ay, TRF Az, TRF Bx, TRF By, TRF Bz,
                                                        TRF Cx, TRF Cy, TRF Cz, TRF Ox, TRF Oy, TRF Oz,
                                                        TRF Dx, TRF Dy, TRF Dz, TRF Tb, const tr_pre_lanes *p,
                                                        TRR *tt, TRF *uu, TRF *vv) {
    TRD dx = TR_CVD(Dx), dy = TR_CVD(Dy), dz = TR_CVD(Dz), tb = TR_CVD(Tb);
    TRD ax = TR_CVD(Ax), ay = TR_CVD(Ay), az = TR_CVD(Az);
    TRD e1x = TR_CVD(Bx) - ax, e1y = TR_CVD(By) - ay, e1z = TR_CVD(Bz) - az;
    TRD e2x = TR_CVD(Cx) - ax, e2y = TR_CVD(Cy) - ay, e2z = TR_CVD(Cz) - az;
    TRD px = dy * e2z - dz * e2y, py = dz * e2x - dx * e2z, pz = dx * e2y - dy * e2x;
    TRD det = e1x * px + e1y * py + e1z * pz;
    TRL ok = TR_CVL(m) & ((det > (double)MT_DET_EPS) | (det < -(double)MT_DET_EPS));
    TRD inv = 1.0 / det;
    TRD sx = (TR_CVD(Ox) - ax) + tb * dx, sy = (TR_CVD(Oy) - ay) + tb * dy, sz = (TR_CVD(Oz) - az) + tb * dz;
    TRD u = (sx * px + sy * py + sz * pz) * inv;
    ok &= (u >= -(double)MT_EPS) & (u <= 1.0 + (double)MT_EPS);
    TRD qx = sy * e1z - sz * e1y, qy = sz * e1x - sx * e1z, qz = sx * e1y - sy * e1x;
    TRD v = (dx * qx + dy * qy + dz * qz) * inv;
    ok &= (v >= -(double)MT_EPS) & (u + v <= 1.0 + (double)MT_EPS);
    *tt = (e2x * qx + e2y * qy + e2z * qz) * inv;
    *uu = TR_CVF(u);
    *vv = TR_CVF(v);
    return TR_CVI(ok);
}
#endif

#endif

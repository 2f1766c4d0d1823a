/* The ray-triangle tests of intersect.h on the lanes of a packet, operation for operation, so that
 * a lane's hit is the one tr_intersect gives its ray. tr_test_lanes(m, corners, ray, Tb, pre, &tt,
 * &uu, &vv) returns the lanes of m that pass all but the t range test (the caller applies the range
 * and the tie to the smaller id). Corners are lane vectors: each lane its own triangle in the DDA
 * packet, one triangle broadcast in the slice walk. tr_pre_lanes holds every lane's tr_setup. */
#ifndef GRIDBENCH_INTERSECT_LANES_H
#define GRIDBENCH_INTERSECT_LANES_H
#include "intersect.h"
#include "lanes.h"

#if defined(INTERSECT_WATERTIGHT)
typedef struct {
    TRI kx, ky, kz;
    TRF sx, sy, sz;
} tr_pre_lanes;

/* tr_setup of every lane: the scalar set-up itself, so a lane's shear is its ray's. */
inline tr_pre_lanes tr_setup_lanes(TRF dx, TRF dy, TRF dz) {
    tr_pre_lanes P;
#define TR_PRE_LANE(l, j)                                                                        \
    {                                                                                            \
        tr_pre p_;                                                                               \
        tr_setup(dx.s##l, dy.s##l, dz.s##l, &p_);                                                \
        P.kx.s##l = p_.kx, P.ky.s##l = p_.ky, P.kz.s##l = p_.kz;                                 \
        P.sx.s##l = p_.sx, P.sy.s##l = p_.sy, P.sz.s##l = p_.sz;                                 \
    }
    TR_SLANES(TR_PRE_LANE)
#undef TR_PRE_LANE
    return P;
}
inline TRF tr_pickl(TRF x, TRF y, TRF z, TRI k) { return k == 0 ? x : (k == 1 ? y : z); }
TR_DEFINE_WOOP(tr_woop_lanes, TRF, TRI, tr_pickl)

/* tr_intersect (INTERSECT_WATERTIGHT) on lanes, through the same tr_woop edges; the float64 recomputation
 * of edge functions that round to 0 runs on the lanes that need it, when any does. */
inline __attribute__((always_inline)) TRI tr_test_lanes(TRI m, TRF Ax, TRF Ay, TRF Az, TRF Bx, TRF By, TRF Bz,
                                                        TRF Cx, TRF Cy, TRF Cz, TRF Ox, TRF Oy, TRF Oz,
                                                        TRF Dx, TRF Dy, TRF Dz, TRF Tb, const tr_pre_lanes *p,
                                                        TRR *tt, TRF *uu, TRF *vv) {
    if (TR_ABLATE >= 1) /* the cost model's ladder (trace_grid.h): the corners read, not tested */
        return m & (TR_AS_U(Ax) == TR_SINK_BITS);
    tr_woop_lanes_t e = tr_woop_lanes(Ax, Ay, Az, Bx, By, Bz, Cx, Cy, Cz, Ox, Oy, Oz, Tb, Dx, Dy, Dz, p->kx, p->ky,
                                      p->kz, p->sx, p->sy);
    TRF ax = e.ax, ay = e.ay, bx = e.bx, by = e.by, cx = e.cx, cy = e.cy, az = e.az, bz = e.bz, cz = e.cz;
    TRF U = e.U, V = e.V, W = e.W;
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
inline tr_pre_lanes tr_setup_lanes(TRF dx, TRF dy, TRF dz) {
    tr_pre_lanes P;
    P.unused = 0;
    return P;
}
#endif

#if defined(INTERSECT_MT64)
/* tr_intersect (INTERSECT_MT64) on lanes, operation for operation, in double lanes. */
inline __attribute__((always_inline)) TRI tr_test_lanes(TRI m, TRF Ax, TRF Ay, TRF Az, TRF Bx, TRF By, TRF Bz,
                                                        TRF Cx, TRF Cy, TRF Cz, TRF Ox, TRF Oy, TRF Oz,
                                                        TRF Dx, TRF Dy, TRF Dz, TRF Tb, const tr_pre_lanes *p,
                                                        TRR *tt, TRF *uu, TRF *vv) {
    if (TR_ABLATE >= 1) /* the cost model's ladder (trace_grid.h): the corners read, not tested */
        return m & (TR_AS_U(Ax) == TR_SINK_BITS);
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

#if defined(INTERSECT_MT)
/* tr_intersect (INTERSECT_MT) on lanes, operation for operation. */
inline __attribute__((always_inline)) TRI tr_test_lanes(TRI m, TRF Ax, TRF Ay, TRF Az, TRF Bx, TRF By, TRF Bz,
                                                        TRF Cx, TRF Cy, TRF Cz, TRF Ox, TRF Oy, TRF Oz,
                                                        TRF Dx, TRF Dy, TRF Dz, TRF Tb, const tr_pre_lanes *p,
                                                        TRR *tt, TRF *uu, TRF *vv) {
    if (TR_ABLATE >= 1) /* the cost model's ladder (trace_grid.h): the corners read, not tested */
        return m & (TR_AS_U(Ax) == TR_SINK_BITS);
    TRF e1x = Bx - Ax, e1y = By - Ay, e1z = Bz - Az;
    TRF e2x = Cx - Ax, e2y = Cy - Ay, e2z = Cz - Az;
    TRF px = Dy * e2z - Dz * e2y, py = Dz * e2x - Dx * e2z, pz = Dx * e2y - Dy * e2x;
    TRF det = e1x * px + e1y * py + e1z * pz;
    TRI ok = m & ((det > (float)MT_DET_EPS) | (det < -(float)MT_DET_EPS));
    TRF inv = 1.0f / det;
    TRF sx = (Ox - Ax) + Tb * Dx, sy = (Oy - Ay) + Tb * Dy, sz = (Oz - Az) + Tb * Dz;
    TRF u = (sx * px + sy * py + sz * pz) * inv;
    ok &= (u >= -(float)MT_EPS) & (u <= 1.0f + (float)MT_EPS);
    TRF qx = sy * e1z - sz * e1y, qy = sz * e1x - sx * e1z, qz = sx * e1y - sy * e1x;
    TRF v = (Dx * qx + Dy * qy + Dz * qz) * inv;
    ok &= (v >= -(float)MT_EPS) & (u + v <= 1.0f + (float)MT_EPS);
    *tt = (e2x * qx + e2y * qy + e2z * qz) * inv;
    *uu = u;
    *vv = v;
    return ok;
}
#endif

#endif

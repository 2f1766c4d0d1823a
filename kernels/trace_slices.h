/* Slice traversal (TRAVERSAL_SLICES, a variant beyond the paper): trace_closest for TR_PACKET = 8
 * or 16 coherent rays per work-item that walk the grid together, slice by slice, in the manner of
 * Wald et al.'s coherent grid traversal (SIGGRAPH 2006), included by trace.cl in place of the
 * per-lane DDA packet.
 *
 * Why: the DDA packet kernel gives every lane its own cell, so each triangle test gathers 8
 * triangles (and 8 cell ranges); on this CPU the gathers, not the arithmetic, are the cost. Here
 * the rays (a 4 x 2 or 4 x 4 pixel block, harness/trace/rays.py tile order) share one cell at a
 * time, and each triangle is loaded once and tested against all of them at once. 16 lanes halve
 * the walk's cost per ray where a 4 x 4 block covers about one cell (game-like scenes, buddha:
 * 1.1-1.3 x over 8 lanes) and lose where cells are smaller than two pixels (lucy: 0.8 x), because
 * the cells, and so the triangles, that a packet touches grow with its footprint.
 *
 * The walk: K is the dominant axis of the packet's summed direction; when every live ray moves
 * the same way along K, the packet steps through the grid's K-slices (cell layers) from the
 * first one any ray enters. In slice k each live ray's segment is [a, b] = its t range inside
 * the slab, clipped to its grid interval and to its best hit so far (a closer hit can only lie
 * before it); the union of the segments' (u, v) extents, widened by 1/64 of a cell against
 * rounding, is a rectangle of cells, and every triangle of every non-empty cell in it is tested
 * against all live rays, from each ray's point at its segment start (as the DDA walk tests a
 * cell from the ray's point at its entry). A triangle whose bounds miss the slice's box around
 * the segments is skipped (about 60 % of the candidates on the thai stand-in): a ray that hits it
 * does so in another slice, whose rectangle holds a cell of the hit point and so the triangle.
 * The cull runs without branches over up to TR_BATCH candidates at a time and keeps the survivors
 * in a list that is then tested: a branch per candidate mispredicts as often as it culls.
 * A ray is done after slice k when its best hit lies before the slice's exit plane or its grid
 * interval ends in the slice. The tested set holds every triangle that overlaps a cell the ray
 * passes before its hit (the overlap test is conservative), so the closest hit over it is the ray's closest hit; equal t resolves to the
 * smaller triangle id, so the answer does not depend on the order of L. Against the DDA walk t
 * can differ in the last bits (another base point), and so can the triangle id where two
 * triangles share an edge.
 *
 * With TR_REFBOX (cull "boxes") the cull reads, instead of each candidate's triangle, its boxed
 * reference rb (kernel ref_boxes, trace.cl): the triangle id and the bins (tr_bin4, 16 per cell and
 * axis) of the triangle's bounds clipped to the cell, in one 8-byte entry per reference of L.
 * The candidate is kept when its bins overlap those of the slice's box in that cell; bins are
 * monotonic in position, so a hit point inside both boxes has its bin inside both bin ranges,
 * and the box's 1/64-cell widening covers the rounding between the two kernels. The cull then
 * streams through contiguous entries and loads only the triangles it keeps, prefetched as they
 * are kept (each cell's entries are prefetched when its range is looked up): on the big scans
 * the triangle loads of the cull were the walk's cost (a quarter to half of its samples), and
 * the frame is 1.1-1.2 x faster (thai, lucy; A/B in one process), 0.92-1.01 x on the smaller scenes.
 * With TR_SKIP each block layer (2^TR_SKIP slices) is first checked as a whole: when the block
 * bits of its rectangle are all clear, the packet moves past the layer without a lookup.
 * A packet whose rays do not all move the same way along K (scattered rays, a ray parallel to
 * the slices) is traced one ray at a time by tr_walk, the one-ray DDA walk.
 * Counters per ray: the cells looked up and the triangles tested (past the bounds cull) while the
 * ray was live; each lookup and test serves all live rays of the packet at once. */
#if TR_PACKET != 8 && TR_PACKET != 16
#error "TRAVERSAL_SLICES needs TR_PACKET=8 or 16"
#endif

#define TR_BATCH 32 /* candidates per cull pass (thai stand-in: 32 vs one at a time, 6.9 vs 6.2 Mrays/s) */
#define TR_RECT 16  /* cells per lookup pass of the boxed cull (their references prefetched together) */
#define TR_KEEP 64  /* survivors of the boxed cull per test pass (their triangles prefetched as kept) */


/* tr_intersect (the compiled variant) for one triangle (corners a, b, c) against the lanes of m,
 * operation for operation; returns the lanes that pass all but the t range test. Möller–Trumbore
 * forms the edges once (scalar corners); the other tests take the corners broadcast to lanes. */
inline __attribute__((always_inline)) TRI tr_test_shared(TRI m, float4 a, float4 b, float4 c, TRF Ox, TRF Oy,
                                                          TRF Oz, TRF Dx, TRF Dy, TRF Dz, TRF Tb,
                                                          const tr_pre_lanes *pre, TRR *tt, TRF *uu, TRF *vv) {
#if defined(INTERSECT_MT)
    TR_MT_LANES(TRF, TRI, a.x, a.y, a.z, b.x, b.y, b.z, c.x, c.y, c.z, m, *tt, *uu, *vv)
    return ok;
#else
    return tr_test_lanes(m, (TRF)a.x, (TRF)a.y, (TRF)a.z, (TRF)b.x, (TRF)b.y, (TRF)b.z, (TRF)c.x, (TRF)c.y,
                         (TRF)c.z, Ox, Oy, Oz, Dx, Dy, Dz, Tb, pre, tt, uu, vv);
#endif
}

/* The (u, v) cell rectangle [*u0, *u1] x [*v0, *v1] covering the segments [a, b] of the lanes in
 * seg; the axis parameters are lo, 1 / cell, cell and cells per axis. */
inline void tr_rect(TRI seg, TRF a, TRF b, TRF oU, TRF dU, TRF oV, TRF dV, float loU,
                    float ivU, float csU, int mU, float loV, float ivV, float csV, int mV, int *u0, int *u1,
                    int *v0, int *v1, float4 *ext) {
    TRF ua = oU + a * dU, ub = oU + b * dU, va = oV + a * dV, vb = oV + b * dV;
    TRF ulo = ua < ub ? ua : ub, uhi = ua < ub ? ub : ua, vlo = va < vb ? va : vb, vhi = va < vb ? vb : va;
    float umin = tr_hmin(seg ? ulo : (TRF)TR_INF), umax = tr_hmax(seg ? uhi : (TRF)(-TR_INF));
    float vmin = tr_hmin(seg ? vlo : (TRF)TR_INF), vmax = tr_hmax(seg ? vhi : (TRF)(-TR_INF));
    float eu = csU * (1.0f / 64.0f), ev = csV * (1.0f / 64.0f);
    *ext = (float4)(umin - eu, umax + eu, vmin - ev, vmax + ev);

    *u0 = tr_cell(umin - eu, loU, ivU, mU);
    *u1 = tr_cell(umax + eu, loU, ivU, mU);
    *v0 = tr_cell(vmin - ev, loV, ivV, mV);
    *v1 = tr_cell(vmax + ev, loV, ivV, mV);
}

/* Tests the kept candidates keep[0, nk) against the live rays (the walk's state in scope). */
#define TR_TEST_KEPT(keep, nk)                                                                   \
    for (uint j = 0; j < (nk); j++) {                                                            \
        uint tri = keep[j];                                                                      \
        __global const float4 *w = tris4 + 3 * (size_t)tri;                                      \
        TRR tt;                                                                                  \
        TRF uu, vv;                                                                              \
        Tests += live;                                                                           \
        TRI ok = tr_test_shared(Act, w[0], w[1], w[2], Ox, Oy, Oz, Dx, Dy, Dz, Tb, &Pre, &tt, &uu, &vv); \
        ok &= TR_RM(tt >= Rmin) & (TR_RM(tt < Rbest) | (TR_RM(tt == Rbest) & ((int)tri < Prim))); \
        Rbest = TR_RS(ok) ? tt : Rbest;                                                          \
        Prim = ok ? (TRI)(int)tri : Prim;                                                        \
        Hu = ok ? uu : Hu;                                                                       \
        Hv = ok ? vv : Hv;                                                                       \
        Found |= ok;                                                                             \
    }

/* Cell (k, u, v) of the permuted axes (K, U = K + 1, V = K + 2, mod 3) as x, y, z. */
#define TR_XYZ(K, k, u, v, x, y, z)                                                              \
    {                                                                                            \
        x = (K) == 0 ? (k) : ((K) == 1 ? (v) : (u));                                             \
        y = (K) == 0 ? (u) : ((K) == 1 ? (k) : (v));                                             \
        z = (K) == 0 ? (v) : ((K) == 1 ? (u) : (k));                                             \
    }

__kernel void trace_closest(__global const float *restrict org, __global const float *restrict dir,
                            __global const float *restrict tmin, __global const float *restrict tmax,
                            uint n, GRID_ARGS, __global float *restrict hit_t,
                            __global int *restrict hit_prim, __global float *restrict hit_u,
                            __global float *restrict hit_v, __global uint *restrict counters) {
    uint i0 = get_global_id(0) * (uint)TR_PACKET;
    if (i0 >= n)
        return;
    TRF Ox, Oy, Oz, Dx, Dy, Dz, Tmin, Tbest, T0, T1;
    TRI Act;
#define TR_SETUP(l, j)                                                                           \
    {                                                                                            \
        float o[3], d[3], tn, tx;                                                                \
        tr_ray r;                                                                                \
        bool ok = tr_lane_ray(i0 + j, n, org, dir, tmin, tmax, gp, mx, my, mz, o, d, &tn, &tx, &r); \
        Ox.s##l = o[0], Oy.s##l = o[1], Oz.s##l = o[2], Dx.s##l = ok ? d[0] : 0.0f;             \
        Dy.s##l = ok ? d[1] : 0.0f, Dz.s##l = ok ? d[2] : 0.0f;                                  \
        Tmin.s##l = tn, Tbest.s##l = tx, T0.s##l = ok ? r.tbase : 0.0f, T1.s##l = ok ? r.t1 : 0.0f; \
        Act.s##l = ok ? -1 : 0;                                                                  \
        TR_PRE_LANE(Pre, l, d[0], d[1], d[2])                                                    \
    }
    tr_pre_lanes Pre;
    TR_SLANES(TR_SETUP)
#undef TR_SETUP
    float ax = tr_hsum(Dx), ay = tr_hsum(Dy), az = tr_hsum(Dz);
    ax = ax < 0.0f ? -ax : ax, ay = ay < 0.0f ? -ay : ay, az = az < 0.0f ? -az : az;
    const int K = (ax >= ay && ax >= az) ? 0 : (ay >= az ? 1 : 2), U = K == 2 ? 0 : K + 1, V = U == 2 ? 0 : U + 1;
    TRF dK = tr_pickv(Dx, Dy, Dz, K);
    bool up = !TR_ANY(Act & (dK <= 0.0f)), down = !TR_ANY(Act & (dK >= 0.0f));
    if (!up && !down) {
        for (uint i = i0; i < n && i < i0 + (uint)TR_PACKET; i++)
            tr_trace_one(i, org, dir, tmin, tmax, gp, mx, my, mz, g0, g1, g2, L, tris, mb, rb, hit_t, hit_prim,
                         hit_u, hit_v, counters);
        return;
    }
    const int sK = up ? 1 : -1;
    const int mK = K == 0 ? mx : (K == 1 ? my : mz), mU = U == 0 ? mx : (U == 1 ? my : mz);
    const int mV = V == 0 ? mx : (V == 1 ? my : mz);
    const float loK = gp[GP_LO + K], csK = gp[GP_CELL + K], ivK = gp[GP_INV + K];
    const float loU = gp[GP_LO + U], csU = gp[GP_CELL + U], ivU = gp[GP_INV + U];
    const float loV = gp[GP_LO + V], csV = gp[GP_CELL + V], ivV = gp[GP_INV + V];
#if defined(TR_REFBOX)
    const float4 glo4 = (float4)(gp[GP_LO], gp[GP_LO + 1], gp[GP_LO + 2], 0.0f);
    const float4 giv4 = (float4)(gp[GP_INV], gp[GP_INV + 1], gp[GP_INV + 2], 0.0f);
#endif
    TRF oK = tr_pickv(Ox, Oy, Oz, K), oU = tr_pickv(Ox, Oy, Oz, U), oV = tr_pickv(Ox, Oy, Oz, V);
    TRF dU = tr_pickv(Dx, Dy, Dz, U), dV = tr_pickv(Dx, Dy, Dz, V);
    TRF idK = Act ? 1.0f / dK : (TRF)0.0f;

    /* The first slice: the earliest entry slice of a live ray. */
    int kFirst = up ? mK - 1 : 0;
#define TR_FIRST(l, j)                                                                            \
    if (Act.s##l) {                                                                              \
        int c_ = tr_cell(oK.s##l + T0.s##l * dK.s##l, loK, ivK, mK);                             \
        kFirst = up ? (c_ < kFirst ? c_ : kFirst) : (c_ > kFirst ? c_ : kFirst);                 \
    }
    TR_SLANES(TR_FIRST)
#undef TR_FIRST
    TRU Cells = 0, Tests = 0;
    TRI Prim = -1;
    TRF Hu = 0.0f, Hv = 0.0f;
    __global const float4 *restrict tris4 = (__global const float4 *)tris;
    for (int k = kFirst; TR_ANY(Act) && (uint)k < (uint)mK; k += sK) {
        /* The slab's planes in t (the entry plane is the lower one when moving up). */
        float pIn = loK + (float)(up ? k : k + 1) * csK;
#if defined(TR_SKIP)
        int kb = (k >> TR_SKIP) << TR_SKIP, kt = (kb + TR_B < mK ? kb + TR_B : mK) - 1; /* the layer's slices */
        int kE = up ? kt : kb;                                                       /* its last in walk order */
        if (k == kFirst || k == (up ? kb : kt)) {
            TRF tIn = (pIn - oK) * idK, tOut = (loK + (float)(up ? kE + 1 : kE) * csK - oK) * idK;
            TRF a = tIn > T0 ? tIn : T0, b = TR_MIN(TR_MIN(tOut, T1), Tbest);
            TRI seg = Act & (a <= b);
            bool any = false;
            if (TR_ANY(seg)) {
                int u0, u1, v0, v1;
                float4 ext;
                tr_rect(seg, a, b, oU, dU, oV, dV, loU, ivU, csU, mU, loV, ivV, csV, mV, &u0, &u1, &v0, &v1, &ext);
                for (int bv = v0 >> TR_SKIP; bv <= (v1 >> TR_SKIP) && !any; bv++)
                    for (int bu = u0 >> TR_SKIP; bu <= (u1 >> TR_SKIP) && !any; bu++) {
                        int x, y, z;
                        TR_XYZ(K, kb, bu << TR_SKIP, bv << TR_SKIP, x, y, z)
                        any = tr_block_set(mb, x, y, z, mx, my);
                    }
            }
            if (!any) { /* an empty layer: no ray can find a hit in it */
                Act &= ~(tOut >= T1);
                k = kE;
                continue;
            }
        }
#endif
        TRF tIn = (pIn - oK) * idK, tOut = (loK + (float)(up ? k + 1 : k) * csK - oK) * idK;
        TRF Tb = tIn > T0 ? tIn : T0, b = TR_MIN(TR_MIN(tOut, T1), Tbest);
        TRI seg = Act & (Tb <= b);
        if (TR_ANY(seg)) {
            int u0, u1, v0, v1;
            float4 ext;
            tr_rect(seg, Tb, b, oU, dU, oV, dV, loU, ivU, csU, mU, loV, ivV, csV, mV, &u0, &u1, &v0, &v1, &ext);
            /* The slice's box around the segments, in x, y, z (widened like the rectangle). */
            float kLo = up ? pIn : pIn - csK, kHi = kLo + csK;
            float4 bLo, bHi;
            bLo.x = K == 0 ? kLo : (U == 0 ? ext.s0 : ext.s2);
            bHi.x = K == 0 ? kHi : (U == 0 ? ext.s1 : ext.s3);
            bLo.y = K == 1 ? kLo : (U == 1 ? ext.s0 : ext.s2);
            bHi.y = K == 1 ? kHi : (U == 1 ? ext.s1 : ext.s3);
            bLo.z = K == 2 ? kLo : (U == 2 ? ext.s0 : ext.s2);
            bHi.z = K == 2 ? kHi : (U == 2 ? ext.s1 : ext.s3);
            float ek = csK * (1.0f / 64.0f);
            bLo.x -= K == 0 ? ek : 0.0f, bLo.y -= K == 1 ? ek : 0.0f, bLo.z -= K == 2 ? ek : 0.0f;
            bHi.x += K == 0 ? ek : 0.0f, bHi.y += K == 1 ? ek : 0.0f, bHi.z += K == 2 ? ek : 0.0f;
            bLo.w = -1.0f, bHi.w = 1.0f;
            TRR Rmin = TR_R(Tmin) - TR_R(Tb), Rbest = TR_R(Tbest) - TR_R(Tb);
            TRI Found = 0;
            TRU live = TR_AS_U(Act) & 1u;
#if defined(TR_REFBOX)
            uint keep[TR_KEEP], nk = 0, last = 0;
            __global const uint2 *restrict rb2 = (__global const uint2 *)rb;
            const int nu = u1 - u0 + 1, nc = nu * (v1 - v0 + 1);
            for (int c0 = 0; c0 < nc; c0 += TR_RECT) {
                /* The cells' ranges first, with their boxed references prefetched. */
                float4 cxyz[TR_RECT];
                uint clb[TR_RECT], cle[TR_RECT];
                const int ni = nc - c0 < TR_RECT ? nc - c0 : TR_RECT;
                for (int i = 0; i < ni; i++) {
                    int u = u0 + (c0 + i) % nu, v = v0 + (c0 + i) / nu, x, y, z;
                    TR_XYZ(K, k, u, v, x, y, z)
                    tr_cell_range(g0, g1, g2, x, y, z, mx, my, &clb[i], &cle[i]);
                    cxyz[i] = (float4)((float)x, (float)y, (float)z, 0.0f);
                    __builtin_prefetch(rb2 + clb[i]);
                }
                for (int i = 0; i < ni; i++) {
                    const uint lb = clb[i], le = cle[i];
                    Cells += live;
                    const uchar4 qlo = convert_uchar4(tr_bin4(bLo, glo4, giv4, cxyz[i])) & (uchar4)(15, 15, 15, 0);
                    const uchar4 qhi = convert_uchar4(tr_bin4(bHi, glo4, giv4, cxyz[i])) | (uchar4)(0, 0, 0, 15);
                    for (uint kk = lb; kk < le; kk++) {
                        uint2 r = rb2[kk];
                        uint tri = r.x;
                        char4 in = (as_uchar4(r.y & 0x0F0F0F0Fu) <= qhi) & (as_uchar4((r.y >> 4) & 0x0F0F0F0Fu) >= qlo);
                        bool kp = as_int(in) == -1;
                        last = kp ? tri : last;
                        __global const char *pf = (__global const char *)(tris4 + 3 * (size_t)last);
                        __builtin_prefetch(pf);
                        __builtin_prefetch(pf + 47);
                        keep[nk] = tri;
                        nk += kp ? 1u : 0u;
                        if (nk == TR_KEEP) {
                            TR_TEST_KEPT(keep, nk)
                            nk = 0;
                        }
                    }
                }
            }
            TR_TEST_KEPT(keep, nk)
#else
            for (int v = v0; v <= v1; v++)
                for (int u = u0; u <= u1; u++) {
                    int x, y, z;
                    uint lb, le;
                    TR_XYZ(K, k, u, v, x, y, z)
                    tr_cell_range(g0, g1, g2, x, y, z, mx, my, &lb, &le);
                    Cells += live;
                    /* Candidates in chunks: a branch-free pass keeps those whose bounds meet the
                     * slice's box, then the survivors are tested (predictable branches only). */
                    for (uint k0 = lb; k0 < le; k0 += TR_BATCH) {
                        uint keep[TR_BATCH], nk = 0, k1 = le - k0 < TR_BATCH ? le : k0 + TR_BATCH;
                        for (uint kk = k0; kk < k1; kk++) {
                            uint tri = L[kk];
                            float4 lo4, hi4;
                            tr_tri_bounds(tris4 + 3 * (size_t)tri, &lo4, &hi4);
                            int4 out = (hi4 < bLo) | (lo4 > bHi);
                            int2 o2 = out.lo | out.hi;
                            keep[nk] = tri;
                            nk += (o2.x | o2.y) == 0 ? 1u : 0u;
                        }
                        TR_TEST_KEPT(keep, nk)
                    }
                }
#endif
            Tbest = Found ? TR_RF(TR_R(Tb) + Rbest) : Tbest;
        }
        Act &= ~(((Prim >= 0) & (Tbest <= tOut)) | (tOut >= T1));
    }
    TR_SLANES(TR_STORE)
}
#undef TR_XYZ

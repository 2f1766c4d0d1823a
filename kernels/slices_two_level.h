/* The slice walk over the two-level grid (LAYOUT_TWO_LEVEL with TRAVERSAL_SLICES, TR_PACKET = 8 or
 * 16; a variant beyond the paper): trace_closest for coherent packets, the walk of slices.h on the
 * top grid with a second slice walk inside every non-empty top cell it meets.
 *
 * The walk: K is the dominant axis of the packet's summed direction (as slices.h); when every live
 * ray moves the same way along K, the packet steps through the top grid's K-slices. In top slice k
 * each live lane's segment [a, b] (its t range in the slab, clipped to its grid interval and best
 * hit) spans a rectangle of top cells (tr_rect, widened by 1/64 of a cell); a top cell is looked up
 * (TD) only when some lane's segment extent meets its widened box (those lanes are the cell's
 * lanes, C). In a non-empty top cell the packet walks the cell's sub-grid (box and cells in float32
 * as walk_two_level.h and the build form them) sub-slice by sub-slice along K, over the sub-slices
 * C's segments reach. In sub-slice j a lane's segment [a_j, b_j] is [a, b] clipped to its planes,
 * except that the first and last sub-slices keep the top slice's planes, so the sub-slices split
 * [a, b] with no gap however the sub-grid's planes round. The rectangle of leaves covering the
 * segments is looked up (LD); every triangle of a non-empty leaf whose bounds meet the sub-slice's
 * box (the bounds cull of slices.h; TL_NO_CULL tests them all) is tested against all live lanes at
 * once, each from its point at a_j (at a when its segment is not in the sub-slice: any base point
 * on the ray gives a true intersection), least (t, id) wins, and b shrinks to the best hit.
 * Empty top blocks: mb holds a bit per block of 2^TL_TOP_SKIP top cells per axis
 * (harness.grids.two_level.top_block_bits); a layer of blocks whose touched bits are all clear is
 * passed without a lookup, as slices.h does with TR_SKIP.
 *
 * Why the answer is the closest hit t* on T: a lane is done after top slice k only when its best
 * hit lies before the slab's exit plane or its interval ends in the slab, and consecutive slabs and
 * sub-slabs share their computed planes, so every t < t* lies in a (sub-)slice walked while the
 * lane is live (a skipped layer holds no triangle). The ray's point there lies in a top cell of the
 * rectangle and a leaf of the sub-rectangle (up to rounding, which the build's conservative overlap
 * and the 1/64-cell widenings cover), and the leaf where the ray meets T lists T (every point of a
 * triangle lies in a leaf listing it), inside the sub-slice's box, so the cull keeps it. Equal t
 * goes to the smaller id, so the answer does not depend on the order of L; against the one-ray walk
 * (tl_walk) t can differ in the last bits (another base point) and the id at shared-edge ties. The
 * bounds cull and the top-block skip are measured in docs/RESULTS.md.
 *
 * A packet whose live rays do not all move the same way along K is traced one ray at a time by
 * tl_trace_one, bit for bit the two-level one-ray kernel (compiled with the DDA step). No boxed
 * cull. Counters per lane as slices.h counts them (hit_record.h): top cells and leaves looked up
 * while the lane was live (TopCells and LeafCells: word 0 their sum, word 2 the leaves), entries
 * read and triangles tested (past the cull); each lookup and test serves all live lanes at once. */
#ifndef GRIDBENCH_SLICES_TWO_LEVEL_H
#define GRIDBENCH_SLICES_TWO_LEVEL_H
#include "dda.h"
#include "intersect_lanes.h"
#include "lanes.h"
#include "rank.h"
#include "slice_packet.h"
#include "trace_grid.h"
#include "trace_math.h"
#include "walk_two_level.h"

#if !defined(LAYOUT_TWO_LEVEL) || !defined(TL_TOP_SKIP)
#error "slices_two_level.h is the two-level layout's slice walk: define LAYOUT_TWO_LEVEL and TL_TOP_SKIP"
#endif
#define TL_B (1 << TL_TOP_SKIP) /* top cells per block edge of mb (harness.grids.two_level.top_block_bits) */

/* The packet (tr_slices, whose Cells stays 0) and each lane's top-cell and leaf lookups. */
typedef struct {
    tr_slices p;
    TRU TopCells, LeafCells;
} tl_slices;

inline float tl_pick(float x, float y, float z, int k) { return k == 0 ? x : (k == 1 ? y : z); }
inline int tl_picki(int x, int y, int z, int k) { return k == 0 ? x : (k == 1 ? y : z); }
inline TRF tl_max(TRF a, TRF b) { return a > b ? a : b; }

/* One sub-slice j (along K) of the top cell whose sub-grid starts at leaf base with resolution
 * m0, m1, m2: the leaf rectangle over the segments [sa, sb] of the lanes in seg, its non-empty
 * leaves' triangles tested against the live lanes from Tb. The axes' sub-grid parameters are lo,
 * 1 / cell, cell and cells (K, U, V); kLo, kHi the sub-slab's planes. */
inline __attribute__((always_inline)) void tl_sub_slice(
    tl_slices *q, int K, int U, int j, TRI seg, TRF sa, TRF sb, TRF Tb, TRF oU, TRF dU, TRF oV, TRF dV, float kLo,
    float kHi, float csK, float loU, float ivU, float csU, int mU, float loV, float ivV, float csV, int mV, uint base,
    int m0, int m1, __global const uint *restrict LD, __global const uint *restrict LR,
    __global const uint *restrict LC, __global const uint *restrict L, __global const float *restrict tris) {
    tr_slices *p = &q->p;
    int u0, u1, v0, v1;
    float4 ext, bLo, bHi;
    tr_rect(seg, sa, sb, oU, dU, oV, dV, loU, ivU, csU, mU, loV, ivV, csV, mV, &u0, &u1, &v0, &v1, &ext);
#if defined(TL_NO_CULL)
    bLo = (float4)(-TR_INF), bHi = (float4)(TR_INF);
#else
    tr_slice_box(K, U, kLo, kHi, csK * (1.0f / 64.0f), ext, &bLo, &bHi);
#endif
    p->Tb = Tb;
    p->Rmin = TR_R(p->Tmin) - TR_R(p->Tb);
    p->Rbest = TR_R(p->Tbest) - TR_R(p->Tb);
    p->Found = 0;
    for (int v = v0; v <= v1; v++)
        for (int u = u0; u <= u1; u++) {
            int3 c = tr_xyz(K, j, u, v);
            uint leaf = base + (uint)c.x + (uint)m0 * ((uint)c.y + (uint)m1 * (uint)c.z);
            q->LeafCells += p->live;
            if (tl_bit(LD, leaf)) {
                uint r = rank_index(LD, LR, leaf);
                tr_slices_test_range(p, LC[r], LC[r + 1], bLo, bHi, L, tris);
            }
        }
    p->Tbest = p->Found ? TR_RF(TR_R(p->Tb) + p->Rbest) : p->Tbest;
}

__kernel void trace_closest(__global const float *restrict org, __global const float *restrict dir,
                            __global const float *restrict tmin, __global const float *restrict tmax, uint n,
                            GRID_ARGS, __global float *restrict hit_t, __global int *restrict hit_prim,
                            __global float *restrict hit_u, __global float *restrict hit_v,
                            __global uint *restrict counters) {
    uint i0 = get_global_id(0) * (uint)TR_PACKET;
    if (i0 >= n)
        return;
    tl_slices q;
    tr_slices *p = &q.p;
    tr_slices_begin(p, i0, n, org, dir, tmin, tmax, gp, mx, my, mz);
    q.TopCells = 0, q.LeafCells = 0;
    tr_slice_frame f;
    if (!tr_slice_frame_of(p, gp, mx, my, mz, &f)) {
        for (uint i = i0; i < n && i < i0 + (uint)TR_PACKET; i++)
            tl_trace_one(i, org, dir, tmin, tmax, gp, mx, my, mz, g0, g1, g2, L, tris, mb, rb, hit_t, hit_prim,
                         hit_u, hit_v, counters);
        return;
    }
    const int K = f.K, U = f.U, V = f.V, sK = f.sK, mK = f.mK, mU = f.mU, mV = f.mV;
    const bool up = f.up;
    const float loK = f.loK, csK = f.csK, ivK = f.ivK, loU = f.loU, csU = f.csU, ivU = f.ivU;
    const float loV = f.loV, csV = f.csV, ivV = f.ivV;
    const TRF oK = f.oK, oU = f.oU, oV = f.oV, dK = f.dK, dU = f.dU, dV = f.dV, idK = f.idK;
    const float lox = gp[GP_TRACE_LO], loy = gp[GP_TRACE_LO + 1], loz = gp[GP_TRACE_LO + 2];
    const float csx = gp[GP_TRACE_CELL], csy = gp[GP_TRACE_CELL + 1], csz = gp[GP_TRACE_CELL + 2];
    const float eU = csU * (1.0f / 64.0f), eV = csV * (1.0f / 64.0f);
    __global const uint *restrict TD = g0 + 1, *restrict LD = g0 + g0[0];
    __global const uint *restrict TR = g1 + 1, *restrict LR = g1 + g1[0];
    __global const uint *restrict TS = g2 + 1, *restrict LC = g2 + g2[0];

    const uint nbx = ((uint)mx + TL_B - 1u) >> TL_TOP_SKIP, nby = ((uint)my + TL_B - 1u) >> TL_TOP_SKIP;
    const int kFirst = tr_slices_first(p, oK, dK, loK, ivK, mK, up);
    for (int k = kFirst; TR_ANY(p->Act) && (uint)k < (uint)mK; k += sK) {
        float pIn = loK + (float)(up ? k : k + 1) * csK;
        /* A layer of top slices (the 2^TL_TOP_SKIP of a block layer) whose rectangle holds only
         * empty blocks is passed without a lookup: no ray meets a triangle in it. */
        const int kb = (k >> TL_TOP_SKIP) << TL_TOP_SKIP, kt = (kb + TL_B < mK ? kb + TL_B : mK) - 1;
        const int kE = up ? kt : kb; /* the layer's last slice in walk order */
        if (k == kFirst || k == (up ? kb : kt)) {
            TRF tIn = (pIn - oK) * idK, tOut = (loK + (float)(up ? kE + 1 : kE) * csK - oK) * idK;
            TRF a = tIn > p->T0 ? tIn : p->T0, b = TR_MIN(TR_MIN(tOut, p->T1), p->Tbest);
            TRI seg = p->Act & (a <= b);
            bool any = false;
            if (TR_ANY(seg)) {
                int u0, u1, v0, v1;
                float4 ext;
                tr_rect(seg, a, b, oU, dU, oV, dV, loU, ivU, csU, mU, loV, ivV, csV, mV, &u0, &u1, &v0, &v1, &ext);
                for (int bv = v0 >> TL_TOP_SKIP; bv <= (v1 >> TL_TOP_SKIP) && !any; bv++)
                    for (int bu = u0 >> TL_TOP_SKIP; bu <= (u1 >> TL_TOP_SKIP) && !any; bu++) {
                        int3 c = tr_xyz(K, kb >> TL_TOP_SKIP, bu, bv);
                        any = tl_bit(mb, (uint)c.x + nbx * ((uint)c.y + nby * (uint)c.z));
                    }
            }
            if (!any) {
                p->Act &= ~(tOut >= p->T1);
                k = kE;
                continue;
            }
        }
        TRF tIn = (pIn - oK) * idK, tOut = (loK + (float)(up ? k + 1 : k) * csK - oK) * idK;
        TRF a = tIn > p->T0 ? tIn : p->T0;
        TRF b = TR_MIN(TR_MIN(tOut, p->T1), p->Tbest);
        TRI seg = p->Act & (a <= b);
        if (TR_ANY(seg)) {
            int u0, u1, v0, v1;
            float4 ext;
            tr_rect(seg, a, b, oU, dU, oV, dV, loU, ivU, csU, mU, loV, ivV, csV, mV, &u0, &u1, &v0, &v1, &ext);
            /* each lane's segment extent, against which the top cells' boxes are checked */
            TRF ua = oU + a * dU, ub = oU + b * dU, va = oV + a * dV, vb = oV + b * dV, ka = oK + a * dK;
            TRF kb = oK + b * dK;
            TRF ulo = ua < ub ? ua : ub, uhi = ua < ub ? ub : ua, vlo = va < vb ? va : vb, vhi = va < vb ? vb : va;
            TRF klo = ka < kb ? ka : kb, khi = ka < kb ? kb : ka;
            p->live = TR_AS_U(p->Act) & 1u;
            for (int v = v0; v <= v1; v++) {
                float cvLo = loV + (float)v * csV - eV, cvHi = loV + (float)(v + 1) * csV + eV;
                TRI inV = seg & (vhi >= cvLo) & (vlo <= cvHi);
                for (int u = u0; u <= u1; u++) {
                    float cuLo = loU + (float)u * csU - eU, cuHi = loU + (float)(u + 1) * csU + eU;
                    TRI inC = inV & (uhi >= cuLo) & (ulo <= cuHi);
                    if (!TR_ANY(inC))
                        continue;
                    int3 c = tr_xyz(K, k, u, v);
                    uint ci = (uint)c.x + (uint)mx * ((uint)c.y + (uint)my * (uint)c.z);
                    q.TopCells += p->live;
                    if (!tl_bit(TD, ci))
                        continue;
                    uint kk = rank_index(TD, TR, ci), base = TS[2 * kk], packed = TS[2 * kk + 1];
                    int m0 = (int)(packed & TL_RES_MASK), m1 = (int)((packed >> TL_RES_BITS) & TL_RES_MASK);
                    int m2 = (int)(packed >> (2 * TL_RES_BITS));
                    /* the sub-grid's box and cells in float32, as tl_walk and the build form them */
                    float sl0 = lox + (float)c.x * csx, sl1 = loy + (float)c.y * csy, sl2 = loz + (float)c.z * csz;
                    float e0 = (lox + (float)(c.x + 1) * csx) - sl0, e1 = (loy + (float)(c.y + 1) * csy) - sl1;
                    float e2 = (loz + (float)(c.z + 1) * csz) - sl2;
                    float c0 = e0 / (float)m0, c1 = e1 / (float)m1, c2 = e2 / (float)m2;
                    float i0_ = (float)m0 / e0, i1 = (float)m1 / e1, i2 = (float)m2 / e2;
                    const float slK = tl_pick(sl0, sl1, sl2, K), ckK = tl_pick(c0, c1, c2, K);
                    const float ikK = tl_pick(i0_, i1, i2, K);
                    const int mkK = tl_picki(m0, m1, m2, K);
                    const float slU = tl_pick(sl0, sl1, sl2, U), ckU = tl_pick(c0, c1, c2, U);
                    const float ikU = tl_pick(i0_, i1, i2, U);
                    const int mkU = tl_picki(m0, m1, m2, U);
                    const float slV = tl_pick(sl0, sl1, sl2, V), ckV = tl_pick(c0, c1, c2, V);
                    const float ikV = tl_pick(i0_, i1, i2, V);
                    const int mkV = tl_picki(m0, m1, m2, V);
                    /* the sub-slices C's segments reach, in walk order */
                    const float ekK = ckK * (1.0f / 64.0f);
                    float kmin = tr_hmin(inC ? klo : (TRF)TR_INF), kmax = tr_hmax(inC ? khi : (TRF)(-TR_INF));
                    int jA = tr_cell(kmin - ekK, slK, ikK, mkK), jB = tr_cell(kmax + ekK, slK, ikK, mkK);
                    int jS = up ? jA : jB, jE = up ? jB : jA;
                    for (int j = jS;; j += sK) {
                        float sIn = slK + (float)(up ? j : j + 1) * ckK, sOut = slK + (float)(up ? j + 1 : j) * ckK;
                        bool first = up ? j == 0 : j == mkK - 1, last = up ? j == mkK - 1 : j == 0;
                        TRF sa = first ? a : tl_max(a, (sIn - oK) * idK);
                        TRF sb = last ? b : TR_MIN(b, (sOut - oK) * idK);
                        TRI sseg = inC & (sa <= sb);
                        if (TR_ANY(sseg)) {
                            tl_sub_slice(&q, K, U, j, sseg, sa, sb, sseg ? sa : a, oU, dU, oV, dV, up ? sIn : sOut,
                                         up ? sOut : sIn, ckK, slU, ikU, ckU, mkU, slV, ikV, ckV, mkV, base, m0, m1,
                                         LD, LR, LC, L, tris);
                            b = TR_MIN(b, p->Tbest);
                        }
                        if (j == jE)
                            break;
                    }
                }
            }
        }
        p->Act &= ~(((p->Prim >= 0) & (p->Tbest <= tOut)) | (tOut >= p->T1));
    }
    tr_store_lanes(i0, n, p->Prim, p->Tbest, p->Hu, p->Hv, q.TopCells + q.LeafCells, p->Tests, q.LeafCells, p->Entries,
                   hit_t, hit_prim, hit_u, hit_v, counters);
}

#endif

/* Slice traversal (TRAVERSAL_SLICES, a variant beyond the paper): trace_closest for TR_PACKET = 8
 * or 16 coherent rays per work-item that walk the grid together, slice by slice, in the manner of
 * Wald et al.'s coherent grid traversal (SIGGRAPH 2006), compiled in place of the DDA packet
 * (packet_dda.h).
 *
 * Why: the DDA packet kernel gives every lane its own cell, so each triangle test gathers 8
 * triangles (and 8 cell ranges); on a CPU the gathers, not the arithmetic, are the cost. Here the
 * rays (a 4 x 2 or 4 x 4 pixel block, harness/trace/rays.py tile order) share one cell at a time,
 * and each triangle is loaded once and tested against all of them at once. 16 lanes pay where a
 * 4 x 4 block covers about one cell and lose where cells are smaller than two pixels, because the
 * cells, and so the triangles, that a packet touches grow with its footprint (docs/RESULTS.md).
 *
 * The walk: K is the dominant axis of the packet's summed direction; when every live ray moves
 * the same way along K, the packet steps through the grid's K-slices (cell layers) from the
 * first one any ray enters. In slice k each live ray's segment is [a, b] = its t range inside
 * the slab, clipped to its grid interval and to its best hit so far (a closer hit can only lie
 * before it); the union of the segments' (u, v) extents, widened by 1/64 of a cell against
 * rounding, is a rectangle of cells, and every triangle of every non-empty cell in it is tested
 * against all live rays, from each ray's point at its segment start (as the DDA walk tests a
 * cell from the ray's point at its entry). A triangle whose bounds miss the slice's box around
 * the segments is skipped: a ray that hits it does so in another slice, whose rectangle holds a
 * cell of the hit point and so the triangle.
 * The cull runs without branches over up to TR_BATCH candidates at a time and keeps the survivors
 * in a list that is then tested: a branch per candidate mispredicts as often as it culls.
 * A ray is done after slice k when its best hit lies before the slice's exit plane or its grid
 * interval ends in the slice. The tested set holds every triangle that overlaps a cell the ray
 * passes before its hit (the overlap test is conservative), so the closest hit over it is the ray's
 * closest hit; equal t resolves to the smaller triangle id, so the answer does not depend on the
 * order of L. Against the DDA walk t can differ in the last bits (another base point), and so can
 * the triangle id where two triangles share an edge.
 *
 * With TR_REFBOX (cull "boxes") or TR_REFBINS (cull "bins") the cull reads, instead of each
 * candidate's triangle, its boxed reference (ref_boxes.h): the bins of the triangle's bounds
 * clipped to the cell, 16 per axis in an 8-byte entry that replaces L's (boxes), or 5 per axis in
 * 2 bytes beside L, plain or run lists (bins). The candidate is kept when its bins overlap those
 * of the slice's box in that cell; bins are monotonic in position, so a hit point inside both boxes has its bin inside both bin ranges,
 * and the box's 1/64-cell widening covers the rounding between the two kernels. The cull then
 * streams through contiguous entries and loads only the triangles it keeps, prefetched as they
 * are kept (each cell's entries are prefetched when its range is looked up): on the big scans
 * the triangle loads of the cull are the walk's cost.
 * With TR_SKIP each block layer (2^TR_SKIP slices) is first checked as a whole: when the block
 * bits of its rectangle are all clear, the packet moves past the layer without a lookup.
 * A packet whose rays do not all move the same way along K (scattered rays, a ray parallel to
 * the slices) is traced one ray at a time by tr_walk, the one-ray DDA walk.
 * Counters per ray (hit_record.h): the cells looked up, the entries read and the triangles tested
 * (past the cull) while the ray was live; each lookup and test serves all live rays of the packet at once. The packet's state
 * is one tr_slices struct that the steps of slice_packet.h update (shared with the two-level grid's
 * slice walk, slices_two_level.h). */
#ifndef GRIDBENCH_SLICES_H
#define GRIDBENCH_SLICES_H
#include "dda.h"
#include "intersect_lanes.h"
#include "lanes.h"
#include "ref_boxes.h"
#include "skip.h"
#include "slice_packet.h"
#include "trace_grid.h"
#include "trace_math.h"
#include "walk.h"

#if !defined(TRAVERSAL_SLICES) || (TR_PACKET != 8 && TR_PACKET != 16)
#error "the slice walk needs TRAVERSAL_SLICES and TR_PACKET=8 or 16"
#endif

__kernel void trace_closest(__global const float *restrict org, __global const float *restrict dir,
                            __global const float *restrict tmin, __global const float *restrict tmax,
                            uint n, GRID_ARGS, __global float *restrict hit_t,
                            __global int *restrict hit_prim, __global float *restrict hit_u,
                            __global float *restrict hit_v, __global uint *restrict counters) {
    uint i0 = get_global_id(0) * (uint)TR_PACKET;
    if (i0 >= n)
        return;
    tr_slices p;
    tr_slices_begin(&p, i0, n, org, dir, tmin, tmax, gp, mx, my, mz);
    tr_slice_frame f;
    if (!tr_slice_frame_of(&p, gp, mx, my, mz, &f)) {
        for (uint i = i0; i < n && i < i0 + (uint)TR_PACKET; i++)
            tr_trace_one(i, org, dir, tmin, tmax, gp, mx, my, mz, g0, g1, g2, L, tris, mb, rb, hit_t, hit_prim,
                         hit_u, hit_v, counters);
        return;
    }
    const int K = f.K, U = f.U, V = f.V, sK = f.sK, mK = f.mK, mU = f.mU, mV = f.mV;
    const bool up = f.up;
    const float loK = f.loK, csK = f.csK, ivK = f.ivK, loU = f.loU, csU = f.csU, ivU = f.ivU;
    const float loV = f.loV, csV = f.csV, ivV = f.ivV;
    const TRF oK = f.oK, oU = f.oU, oV = f.oV, dK = f.dK, dU = f.dU, dV = f.dV, idK = f.idK;
#if defined(TR_REFBOX) || defined(TR_REFBINS)
    __global const uint *restrict boxed = tr_boxed_base(rb);
    const float4 glo4 = (float4)(gp[GP_TRACE_LO], gp[GP_TRACE_LO + 1], gp[GP_TRACE_LO + 2], 0.0f);
    const float4 giv4 = (float4)(gp[GP_TRACE_INV], gp[GP_TRACE_INV + 1], gp[GP_TRACE_INV + 2], 0.0f);
#endif

    const int kFirst = tr_slices_first(&p, oK, dK, loK, ivK, mK, up);
    for (int k = kFirst; TR_ANY(p.Act) && (uint)k < (uint)mK; k += sK) {
        /* The slab's planes in t (the entry plane is the lower one when moving up). */
        float pIn = loK + (float)(up ? k : k + 1) * csK;
#if defined(TR_SKIP)
        int kb = (k >> TR_SKIP) << TR_SKIP, kt = (kb + TR_B < mK ? kb + TR_B : mK) - 1; /* the layer's slices */
        int kE = up ? kt : kb;                                                       /* its last in walk order */
        if (k == kFirst || k == (up ? kb : kt)) {
            TRF tIn = (pIn - oK) * idK, tOut = (loK + (float)(up ? kE + 1 : kE) * csK - oK) * idK;
            TRF a = tIn > p.T0 ? tIn : p.T0, b = TR_MIN(TR_MIN(tOut, p.T1), p.Tbest);
            TRI seg = p.Act & (a <= b);
            bool any = false;
            if (TR_ANY(seg)) {
                int u0, u1, v0, v1;
                float4 ext;
                tr_rect(seg, a, b, oU, dU, oV, dV, loU, ivU, csU, mU, loV, ivV, csV, mV, &u0, &u1, &v0, &v1, &ext);
                for (int bv = v0 >> TR_SKIP; bv <= (v1 >> TR_SKIP) && !any; bv++)
                    for (int bu = u0 >> TR_SKIP; bu <= (u1 >> TR_SKIP) && !any; bu++) {
                        int3 c = tr_xyz(K, kb, bu << TR_SKIP, bv << TR_SKIP);
                        any = tr_block_set(mb, c.x, c.y, c.z, mx, my);
                    }
            }
            if (!any) { /* an empty layer: no ray can find a hit in it */
                p.Act &= ~(tOut >= p.T1);
                k = kE;
                continue;
            }
        }
#endif
        TRF tIn = (pIn - oK) * idK, tOut = (loK + (float)(up ? k + 1 : k) * csK - oK) * idK;
        p.Tb = tIn > p.T0 ? tIn : p.T0;
        TRF b = TR_MIN(TR_MIN(tOut, p.T1), p.Tbest);
        TRI seg = p.Act & (p.Tb <= b);
        if (TR_ANY(seg)) {
            int u0, u1, v0, v1;
            float4 ext;
            tr_rect(seg, p.Tb, b, oU, dU, oV, dV, loU, ivU, csU, mU, loV, ivV, csV, mV, &u0, &u1, &v0, &v1, &ext);
            /* The slice's box around the segments, in x, y, z (widened like the rectangle). */
            float kLo = up ? pIn : pIn - csK, kHi = kLo + csK;
            float4 bLo, bHi;
            tr_slice_box(K, U, kLo, kHi, csK * (1.0f / 64.0f), ext, &bLo, &bHi);
            p.Rmin = TR_R(p.Tmin) - TR_R(p.Tb);
            p.Rbest = TR_R(p.Tbest) - TR_R(p.Tb);
            p.Found = 0;
            p.live = TR_AS_U(p.Act) & 1u;
#if defined(TR_REFBOX) || defined(TR_REFBINS)
            uint keep[TR_KEEP], nk = 0, last = 0;
            const int nu = u1 - u0 + 1, nc = nu * (v1 - v0 + 1);
            for (int c0 = 0; c0 < nc; c0 += TR_RECT) {
                /* The cells' ranges first, with their boxed references prefetched. */
                float4 cxyz[TR_RECT];
                uint ck[TR_RECT], clb[TR_RECT], cle[TR_RECT];
                const int ni = nc - c0 < TR_RECT ? nc - c0 : TR_RECT;
                for (int i = 0; i < ni; i++) {
                    int u = u0 + (c0 + i) % nu, v = v0 + (c0 + i) / nu;
                    int3 c = tr_xyz(K, k, u, v);
                    tr_boxed_range(g0, g1, g2, rb, c.x, c.y, c.z, mx, my, &ck[i], &clb[i], &cle[i]);
                    cxyz[i] = (float4)((float)c.x, (float)c.y, (float)c.z, 0.0f);
                    tr_boxed_prefetch(L, boxed, ck[i], clb[i]);
                }
                for (int i = 0; i < ni; i++) {
                    const uint lb = clb[i], le = cle[i];
                    p.Cells += p.live;
                    p.Entries += p.live * (le - lb);
                    const uint2 query = tr_boxed_query(bLo, bHi, glo4, giv4, cxyz[i]);
                    uint lk = ck[i], lj = 0;
                    for (uint kk = lb; kk < le; kk++) {
                        bool kp;
                        uint tri = tr_boxed_next(L, boxed, kk, &lk, &lj, query, &kp);
                        last = kp ? tri : last;
                        tr_prefetch_triangle(tris, last);
                        keep[nk] = tri;
                        nk += kp ? 1u : 0u;
                        if (nk == TR_KEEP) {
                            tr_slices_fetch_and_test_kept(&p, keep, nk, tris);
                            nk = 0;
                        }
                    }
                }
            }
            tr_slices_fetch_and_test_kept(&p, keep, nk, tris);
#else
            for (int v = v0; v <= v1; v++)
                for (int u = u0; u <= u1; u++) {
                    uint lb, le;
                    int3 c = tr_xyz(K, k, u, v);
                    tr_cell_range(g0, g1, g2, c.x, c.y, c.z, mx, my, &lb, &le);
                    p.Cells += p.live;
                    tr_slices_test_range(&p, lb, le, bLo, bHi, L, tris);
                }
#endif
            p.Tbest = p.Found ? TR_RF(TR_R(p.Tb) + p.Rbest) : p.Tbest;
        }
        p.Act &= ~(((p.Prim >= 0) & (p.Tbest <= tOut)) | (tOut >= p.T1));
    }
    tr_store_lanes(i0, n, p.Prim, p.Tbest, p.Hu, p.Hv, p.Cells, p.Tests, (TRU)0, p.Entries, hit_t, hit_prim, hit_u,
                   hit_v, counters);
}

#endif

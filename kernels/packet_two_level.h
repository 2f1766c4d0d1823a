/* The two-level grid's DDA packet (LAYOUT_TWO_LEVEL with TR_PACKET=8 and TRAVERSAL_DDA or
 * TRAVERSAL_ROBUST): trace_closest for 8 consecutive rays per work-item in the lanes of float8/int8
 * vectors, the 8-lane form of the two-level one-ray walk (tl_walk, walk_two_level.h) as packet_dda.h
 * is of tr_walk. Each lane does exactly tl_walk's float operations in the same order: the top
 * grid's DDA (tr_begin per lane, tr_dda8_advance), in each non-empty top cell the sub-grid's box
 * and cells in float32, its entry leaf and crossings from the top cell's entry (tl_crossing on
 * lanes), the leaves' triangles tested from each leaf's entry, the least (t, id) wins, the walk ends
 * only when the best hit lies inside the current leaf; so hits and all four counters are those of
 * tl_trace_one bit for bit.
 *
 * A lane walks either the top grid (Sub 0: between top cells, or in an empty one) or the sub-grid
 * of its current top cell (Sub -1). Every pass of the loop gives each active lane one step of what
 * it needs: a lane with triangles left in its leaf tests the next ones (phase T of dda_lanes.h, up
 * to TR_TESTS); a lane done with its leaf closes it and stops, steps to its next leaf and looks it
 * up, or leaves the sub-grid, and a lane on the top grid (one that just left its sub-grid included)
 * closes its top cell, stops or steps to the next top cell and looks it up, entering its sub-grid
 * (and looking the entry leaf up) when it is non-empty (phase C, up to TR_CSTEPS such steps). A
 * phase or part of a step no lane needs is skipped. The state is one tl_dda8 struct: tr_dda8 (the
 * rays, the top grid's DDA, Tb the current leaf's entry, the hit and the cell and test counters)
 * and each lane's sub-grid walk; after inlining it lives in registers. Lookups: the bit words
 * (TD, LD) are 8-lane gathers; the rank of a set bit (rank.h) and the words it indexes (TS, LC) are
 * read lane by lane (the rank on lanes, up to RANK_W - 1 masked 8-lane gathers of the block's
 * words, measured no faster, docs/RESULTS.md). Counters (hit_record.h): cells looked
 * up (top cells and leaves), triangles tested, leaves, entries read (= tests). */
#ifndef GRIDBENCH_PACKET_TWO_LEVEL_H
#define GRIDBENCH_PACKET_TWO_LEVEL_H
/* One test per lane and pass (the one-level packet's 2 is dda_lanes.h's default): a leaf holds few
 * triangles, so a second test is mostly masked work (measured faster than 2: docs/RESULTS.md). */
#ifndef TR_TESTS
#define TR_TESTS 1
#endif
#include "dda_lanes.h"
#include "rank.h"
#include "trace_grid.h"
#include "walk_two_level.h"

#if !defined(LAYOUT_TWO_LEVEL)
#error "packet_two_level.h is the two-level layout's DDA packet: define LAYOUT_TWO_LEVEL"
#endif

/* The packet: tr_dda8 and per lane its sub-grid (resolution M, first leaf Base, box corner Sl and
 * cell size C, in float32 as tl_walk forms them), its leaf A in it and its next crossings Sn, and the
 * leaves it looked up. */
typedef struct {
    tr_dda8 p;
    int8 Sub, Ax, Ay, Az, M0, M1, M2;
    uint8 Base, Leaves;
    float8 Sl0, Sl1, Sl2, C0, C1, C2, Snx, Sny, Snz;
} tl_dda8;

/* tl_crossing on lanes. */
inline float8 tl_crossing8(float8 lo, float8 cs, int8 c, int8 o1, float8 o, float8 id, float8 d, float8 t0) {
    float8 x = (lo + convert_float8(c + o1) * cs - o) * id;
    return d == 0.0f ? (float8)TR_INF : (x > t0 ? x : t0);
}

/* tr_cell on lanes, m cells per lane. */
inline int8 tl_cell8(float8 x, float8 lo, float8 inv, int8 m) {
    float8 f = (x - lo) * inv;
    f = f > 0.0f ? f : (float8)0.0f;
    float8 top = convert_float8(m - 1);
    f = f < top ? f : top;
    return convert_int8(f);
}

/* The lanes of nl (some lane) look their current leaf up as tl_walk does: a cell and a leaf counted,
 * the leaf's LD bit, for a set bit its rank in LR and its range [K, Le) in LC (else empty); the leaf's
 * tests start from its entry Tb (Rmin, Rbest from Tb, no hit in it yet). */
inline __attribute__((always_inline)) void tl_dda8_leaf(tl_dda8 *q, int8 nl, __global const uint *restrict LD,
                                                        __global const uint *restrict LR,
                                                        __global const uint *restrict LC) {
    tr_dda8 *p = &q->p;
    uint8 leaf =
        q->Base + as_uint8(q->Ax) + as_uint8(q->M0) * (as_uint8(q->Ay) + as_uint8(q->M1) * as_uint8(q->Az));
    leaf = nl ? leaf : (uint8)0; /* a lane of nl is in a sub-grid, so LD has a word */
    uint8 wd = tr_gather8(LD, leaf >> 5u);
    int8 bit = nl & (((wd >> (leaf & 31u)) & 1u) != 0u);
    uint8 b = 0, e = 0;
    if (tr_any8(bit)) {
#define TL_LEAF_LANE(l, j)                                                                       \
    if (bit.s##l) {                                                                              \
        uint k_ = rank_index(LD, LR, leaf.s##l);                                                 \
        b.s##l = LC[k_], e.s##l = LC[k_ + 1];                                                    \
    }
        TR_LANES(TL_LEAF_LANE)
#undef TL_LEAF_LANE
    }
    p->K = nl ? b : p->K;
    p->Le = nl ? e : p->Le;
    p->Cells -= as_uint8(nl);
    q->Leaves -= as_uint8(nl);
    p->Found = nl ? (int8)0 : p->Found;
    p->Rmin = TR_RS(nl) ? TR_R(p->Tmin) - TR_R(p->Tb) : p->Rmin;
    p->Rbest = TR_RS(nl) ? TR_R(p->Tbest) - TR_R(p->Tb) : p->Rbest;
}

/* The lanes of nw look their current top cell up (a cell counted, its TD bit); a lane whose cell is
 * non-empty enters its sub-grid as tl_walk does: the cell's TS words (first leaf, resolution), the
 * sub-grid's box and cells, the entry leaf and the first crossings from the cell's entry Tb, and
 * the entry leaf's lookup. */
inline __attribute__((always_inline)) void tl_dda8_top(tl_dda8 *q, int8 nw, __global const float *restrict gp,
                                                       int mx, int my, __global const uint *restrict g0,
                                                       __global const uint *restrict g1,
                                                       __global const uint *restrict g2) {
    tr_dda8 *p = &q->p;
    __global const uint *restrict TD = g0 + 1, *restrict LD = g0 + g0[0];
    __global const uint *restrict TR = g1 + 1, *restrict LR = g1 + g1[0];
    __global const uint *restrict TS = g2 + 1, *restrict LC = g2 + g2[0];
    uint8 c = as_uint8(p->Cx) + (uint)mx * (as_uint8(p->Cy) + (uint)my * as_uint8(p->Cz));
    c = nw ? c : (uint8)0;
    p->Cells -= as_uint8(nw);
    uint8 wd = tr_gather8(TD, c >> 5u);
    int8 ent = nw & (((wd >> (c & 31u)) & 1u) != 0u);
    if (!tr_any8(ent))
        return;
    uint8 base = 0, packed = 0;
#define TL_TOP_LANE(l, j)                                                                        \
    if (ent.s##l) {                                                                              \
        uint k_ = rank_index(TD, TR, c.s##l);                                                    \
        base.s##l = TS[2 * k_], packed.s##l = TS[2 * k_ + 1];                                    \
    }
    TR_LANES(TL_TOP_LANE)
#undef TL_TOP_LANE
    int8 m0 = as_int8(packed & TL_RES_MASK), m1 = as_int8((packed >> TL_RES_BITS) & TL_RES_MASK);
    int8 m2 = as_int8(packed >> (2 * TL_RES_BITS));
    m0 = ent ? m0 : (int8)1, m1 = ent ? m1 : (int8)1, m2 = ent ? m2 : (int8)1; /* no 0 / 0 in other lanes */
    float lox = gp[GP_TRACE_LO], loy = gp[GP_TRACE_LO + 1], loz = gp[GP_TRACE_LO + 2];
    float csx = gp[GP_TRACE_CELL], csy = gp[GP_TRACE_CELL + 1], csz = gp[GP_TRACE_CELL + 2];
    /* the sub-grid's box and cells in float32, as the build's (two_level.sub_geometry) */
    float8 sl0 = lox + convert_float8(p->Cx) * csx, sl1 = loy + convert_float8(p->Cy) * csy;
    float8 sl2 = loz + convert_float8(p->Cz) * csz;
    float8 e0 = (lox + convert_float8(p->Cx + 1) * csx) - sl0, e1 = (loy + convert_float8(p->Cy + 1) * csy) - sl1;
    float8 e2 = (loz + convert_float8(p->Cz + 1) * csz) - sl2;
    float8 f0 = convert_float8(m0), f1 = convert_float8(m1), f2 = convert_float8(m2);
    float8 c0 = e0 / f0, c1 = e1 / f1, c2 = e2 / f2;
    float8 i0 = f0 / e0, i1 = f1 / e1, i2 = f2 / e2;
    float8 tb = p->Tb; /* the top cell's entry */
    int8 ax = tl_cell8(p->Dx == 0.0f ? p->Ox : p->Ox + tb * p->Dx, sl0, i0, m0);
    int8 ay = tl_cell8(p->Dy == 0.0f ? p->Oy : p->Oy + tb * p->Dy, sl1, i1, m1);
    int8 az = tl_cell8(p->Dz == 0.0f ? p->Oz : p->Oz + tb * p->Dz, sl2, i2, m2);
    float8 snx = tl_crossing8(sl0, c0, ax, p->Ox1, p->Ox, p->Idx, p->Dx, tb);
    float8 sny = tl_crossing8(sl1, c1, ay, p->Oy1, p->Oy, p->Idy, p->Dy, tb);
    float8 snz = tl_crossing8(sl2, c2, az, p->Oz1, p->Oz, p->Idz, p->Dz, tb);
    q->Base = ent ? base : q->Base;
    q->M0 = ent ? m0 : q->M0, q->M1 = ent ? m1 : q->M1, q->M2 = ent ? m2 : q->M2;
    q->Sl0 = ent ? sl0 : q->Sl0, q->Sl1 = ent ? sl1 : q->Sl1, q->Sl2 = ent ? sl2 : q->Sl2;
    q->C0 = ent ? c0 : q->C0, q->C1 = ent ? c1 : q->C1, q->C2 = ent ? c2 : q->C2;
    q->Ax = ent ? ax : q->Ax, q->Ay = ent ? ay : q->Ay, q->Az = ent ? az : q->Az;
    q->Snx = ent ? snx : q->Snx, q->Sny = ent ? sny : q->Sny, q->Snz = ent ? snz : q->Snz;
    q->Sub |= ent;
    tl_dda8_leaf(q, ent, LD, LR, LC); /* the entry leaf, from Tb: tl_walk's sb = tbase */
}

/* One step of phase C for the lanes of mC (done with their leaf, or on the top grid). A lane in a
 * sub-grid closes its leaf (a hit in it becomes Tbest) and stops when its hit lies inside the leaf
 * (its exit clipped to the top cell's), leaves the sub-grid when the leaf's exit is the top cell's
 * or the step leaves the sub-grid, else steps to the next leaf (its entry Tb) and looks it up. A
 * lane on the top grid then closes its top cell: it stops when its hit lies inside the cell or its
 * range ends there, else steps the top grid (tr_dda8_advance) and looks the next top cell up. */
inline __attribute__((always_inline)) void tl_dda8_step(tl_dda8 *q, int8 mC, __global const float *restrict gp,
                                                        int mx, int my, int mz, __global const uint *restrict g0,
                                                        __global const uint *restrict g1,
                                                        __global const uint *restrict g2) {
    tr_dda8 *p = &q->p;
    float8 Tc = tr_min8(tr_min8(p->Tnx, p->Tny), p->Tnz); /* the top cell's exit */
    int8 mS = mC & q->Sub;
    if (tr_any8(mS)) {
        float8 Sc = tr_min8(tr_min8(tr_min8(q->Snx, q->Sny), q->Snz), Tc); /* the leaf's exit */
        p->Tbest = (mS & p->Found) ? TR_RF(TR_R(p->Tb) + p->Rbest) : p->Tbest;
        int8 stop = mS & (p->Prim >= 0) & (p->Tbest <= Sc);
        int8 adv = mS & ~stop & ~(Sc >= Tc);
        int8 mxs = adv & (q->Snx == Sc);
        int8 mys = adv & ~mxs & (q->Sny == Sc);
        int8 mzs = adv & ~mxs & ~mys;
        p->Tb = adv ? Sc : p->Tb;
        q->Ax += mxs & p->Sx;
        q->Ay += mys & p->Sy;
        q->Az += mzs & p->Sz;
        int8 oob = (mxs & (as_uint8(q->Ax) >= as_uint8(q->M0))) | (mys & (as_uint8(q->Ay) >= as_uint8(q->M1))) |
                   (mzs & (as_uint8(q->Az) >= as_uint8(q->M2)));
        q->Snx = mxs ? tl_crossing8(q->Sl0, q->C0, q->Ax, p->Ox1, p->Ox, p->Idx, p->Dx, Sc) : q->Snx;
        q->Sny = mys ? tl_crossing8(q->Sl1, q->C1, q->Ay, p->Oy1, p->Oy, p->Idy, p->Dy, Sc) : q->Sny;
        q->Snz = mzs ? tl_crossing8(q->Sl2, q->C2, q->Az, p->Oz1, p->Oz, p->Idz, p->Dz, Sc) : q->Snz;
        p->Act &= ~stop;
        int8 nl = adv & ~oob;
        q->Sub &= nl | ~mS;
        if (tr_any8(nl)) {
            __global const uint *restrict LD = g0 + g0[0], *restrict LR = g1 + g1[0], *restrict LC = g2 + g2[0];
            tl_dda8_leaf(q, nl, LD, LR, LC);
        }
    }
    int8 mT = mC & p->Act & ~q->Sub;
    if (tr_any8(mT)) {
        int8 stop = mT & (((p->Prim >= 0) & (p->Tbest <= Tc)) | (Tc >= p->T1));
        int8 adv = mT & ~stop;
        int8 oob = tr_dda8_advance(p, adv, Tc, gp, mx, my, mz);
        p->Act &= ~(stop | oob);
        int8 nw = adv & ~oob;
        if (tr_any8(nw))
            tl_dda8_top(q, nw, gp, mx, my, g0, g1, g2);
    }
}

__kernel void trace_closest(__global const float *restrict org, __global const float *restrict dir,
                            __global const float *restrict tmin, __global const float *restrict tmax, uint n,
                            GRID_ARGS, __global float *restrict hit_t, __global int *restrict hit_prim,
                            __global float *restrict hit_u, __global float *restrict hit_v,
                            __global uint *restrict counters) {
    uint i0 = get_global_id(0) * 8u;
    if (i0 >= n)
        return;
    tl_dda8 q;
    tr_dda8_begin(&q.p, i0, n, org, dir, tmin, tmax, gp, mx, my, mz);
    q.p.Rmin = 0.0f, q.p.Rbest = 0.0f;
    q.Sub = 0, q.Ax = 0, q.Ay = 0, q.Az = 0, q.M0 = 1, q.M1 = 1, q.M2 = 1;
    q.Base = 0, q.Leaves = 0;
    q.Sl0 = 0.0f, q.Sl1 = 0.0f, q.Sl2 = 0.0f, q.C0 = 0.0f, q.C1 = 0.0f, q.C2 = 0.0f;
    q.Snx = 0.0f, q.Sny = 0.0f, q.Snz = 0.0f;
    if (tr_any8(q.p.Act))
        tl_dda8_top(&q, q.p.Act, gp, mx, my, g0, g1, g2);
    while (tr_any8(q.p.Act)) {
        tr_dda8_phase_tests(&q.p, L, tris);
        for (int cs = 0; cs < TR_CSTEPS; cs++) {
            int8 mC = q.p.Act & (q.p.K >= q.p.Le);
            if (!tr_any8(mC))
                break;
            tl_dda8_step(&q, mC, gp, mx, my, mz, g0, g1, g2);
        }
    }
    tr_store_lanes(i0, n, q.p.Prim, q.p.Tbest, q.p.Hu, q.p.Hv, q.p.Cells, q.p.Tests, q.Leaves, q.p.Tests, hit_t,
                   hit_prim, hit_u, hit_v, counters); /* one entry read per test, as tl_walk */
}

#endif

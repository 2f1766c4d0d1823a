/* The paper's Algorithm 1: row-displacement compressed grid (D, O, H, L). */
#define SLOT_OF(cid, cell) (O[(uint)(cell).y + my * (uint)(cell).z] + (uint)(cell).x)
#include "build_stages.h"

#ifndef FILL_WG
#define FILL_WG 64
#endif
#ifndef FILL_WINDOWS
#define FILL_WINDOWS 16 /* 64-offset windows per work-item and search round */
#endif
#ifndef FILL_LIST
#define FILL_LIST 1024 /* rows with more non-empty cells are tested from D directly */
#endif
#ifndef PREFIX_RUN_MAX
#define PREFIX_RUN_MAX 8 /* longest first span a prefix key distinguishes */
#endif
#ifndef CURSOR_SLOTS
#define CURSOR_SLOTS 65536 /* prefix-key hash table entries (a power of two) */
#endif
#define ROUND_SPAN (64ul * FILL_WG * FILL_WINDOWS)

/* DOMAINBITS: set bit c of D for every cell c a triangle overlaps (atomic OR). */
__kernel void compute_domain_bits(__global const float *verts, __global const uint *faces, uint ntri,
                                  __constant const float *gp, uint mx, uint my, uint mz,
                                  __global uint *D, MASK_ARGS) {
    uint t = get_global_id(0);
    if (t >= ntri)
        return;
    uint3 m = (uint3)(mx, my, mz);
    OverlapCells it = overlap_begin(verts, faces, t, gp, m, masks, pool, pool_used, pool_cap);
    int3 cell;
    uint cid;
    while (overlap_next(&it, gp, m, &cell, &cid))
        atomic_or(&D[cid >> 5], 1u << (cid & 31));
    overlap_end(&it, t, masks);
}

/* NONEMPTYCELLS: population count of D, one partial sum per work-item, then one atomic add. */
__kernel void count_nonempty_cells(__global const uint *D, uint nwords, uint chunk,
                                   __global uint *total) {
    uint i = get_global_id(0);
    uint begin = i * chunk, end = min(begin + chunk, nwords);
    uint s = 0;
    for (uint k = begin; k < end; ++k)
        s += popcount(D[k]);
    if (s)
        atomic_add(total, s);
}

/* 32 bits of D starting at bit p (bits past `nwords` words read as 0). */
inline uint bits_at(__global const uint *a, ulong nwords, ulong p) {
    ulong w = p >> 5;
    uint s = (uint)(p & 31);
    uint lo = w < nwords ? a[w] : 0u;
    uint hi = (s && w + 1 < nwords) ? a[w + 1] : 0u;
    return s ? (lo >> s) | (hi << (32 - s)) : lo;
}

/* 64 slots of the occupancy starting at slot p (slots past the array read as occupied, so no
 * candidate ever reaches beyond the capacity). */
inline ulong slots_at(__global const ulong *occ, ulong owords, ulong p) {
    ulong w = p >> 6;
    uint s = (uint)(p & 63);
    ulong lo = w < owords ? occ[w] : ~0ul;
    if (!s)
        return lo;
    ulong hi = w + 1 < owords ? occ[w + 1] : ~0ul;
    return (lo >> s) | (hi << (64 - s));
}

/* Word k of row r's occupancy (bits x = 32k .. 32k+31 of the row), masked to the row. */
inline uint row_word(__global const uint *D, ulong dwords, ulong row_bit0, uint mx, uint k) {
    uint w = bits_at(D, dwords, row_bit0 + 32ul * k);
    uint left = mx - 32 * k;
    return left >= 32 ? w : (w & ((1u << left) - 1u));
}

/* Conflicts of 64 consecutive candidate offsets o .. o+63: bit j is set iff offset o + j puts
 * some non-empty cell of the row on an occupied slot. One 64-slot read per non-empty cell tests
 * 64 offsets at once. Cells come from the row's list in local memory (rows of at most FILL_LIST
 * cells) or from D; *prefix receives the conflicts of the first `k` cells alone (all ones when the
 * test stopped before them). */
inline ulong conflicts64(__local const uint *xs, uint n, uint k, __global const uint *D, ulong dwords,
                         ulong row_bit0, uint mx, uint kfirst, uint klast,
                         __global const ulong *occ, ulong owords, ulong o, ulong *prefix) {
    ulong acc = 0;
    *prefix = ~0ul;
    if (n <= FILL_LIST) {
        for (uint i = 0; i < n && acc != ~0ul; ++i) {
            acc |= slots_at(occ, owords, o + xs[i]);
            if (i + 1 == k)
                *prefix = acc;
        }
        return acc;
    }
    for (uint w = kfirst; w <= klast && acc != ~0ul; ++w)
        for (uint rw = row_word(D, dwords, row_bit0, mx, w); rw; rw &= rw - 1)
            acc |= slots_at(occ, owords, o + 32 * w + ctz32(rw));
    return acc;
}

/* FILLOFFSETS: deterministic first-fit, rows one after another, the candidate offsets of a row
 * tested in parallel by the FILL_WG work-items of one work-group (each takes windows of 64
 * consecutive offsets, tested word-wide), the smallest fitting one taken (atomic_min), as the
 * paper does on the GPU. One launch for all rows: a launch per row would cost seconds on large
 * grids. `occ` is a bit array of `capacity` slots in 64-bit words (zeroed); if a row does not fit
 * below the capacity, status[1] = 1 and the host retries with a larger one.
 * status: [0] NH, [1] overflow flag.
 * The search result rotates through three __local slots so that resetting the next one never
 * races with a slower work-item still reading the previous one (one barrier per round).
 *
 * Where the search starts (exact, not a heuristic): the row's first cell lands on slot
 * h = o + xfirst, so h >= xfirst and h >= lowest_free. Better, every row has a prefix (its first
 * span of up to PREFIX_RUN_MAX cells, plus the next non-empty cell at distance g), and for a
 * prefix key (a, g, xfirst) the smallest h >= xfirst at which the prefix fits can only grow as
 * slots fill. A small hash table keeps, per key, that smallest h as found by the last search
 * with the key (the window test ORs the prefix's cells first, so it comes for free); the next
 * row with the same key starts there. A key that lost its table entry to another simply starts
 * from the other bounds. The offsets are exactly first-fit (tested against the references). */
__kernel __attribute__((reqd_work_group_size(FILL_WG, 1, 1)))
void fill_offsets(__global const uint *D, uint mx, uint rows, __global const uint *order,
                  uint use_order, __global ulong *occ, uint capacity, __global ulong *cursor_keys,
                  __global uint *cursor_vals, __global uint *O, __global uint *status) {
    __local uint best[3];
    __local uint best_prefix;
    __local uint lowest_free;
    __local uint nh;
    __local uint row_xs[FILL_LIST];
    __local uint row_info[7]; /* n, xfirst, xlast, kfirst, klast, prefix cells, h0 */
    uint lid = get_local_id(0);
    ulong dwords = ((ulong)mx * rows + 31) / 32;
    ulong owords = ((ulong)capacity + 63) / 64;
    if (lid == 0) {
        lowest_free = 0;
        nh = 0;
        best[0] = best[1] = best[2] = UINT_MAX;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    uint nkw = (mx + 31) / 32;
    uint round = 0;
    for (uint i = 0; i < rows; ++i) {
        uint r = use_order ? order[i] : i;
        ulong row_bit0 = (ulong)r * mx;
        /* Work-item 0 lists the row's non-empty cells once; every window test reads the list. */
        ulong row_key = 0; /* work-item 0's own: the row's prefix key and its table slot */
        uint row_slot = 0;
        if (lid == 0) {
            uint n = 0, first = 0, last = 0, kf = nkw, kl = 0;
            for (uint k = 0; k < nkw; ++k) {
                uint rw = row_word(D, dwords, row_bit0, mx, k);
                if (!rw)
                    continue;
                if (kf == nkw) {
                    kf = k;
                    first = 32 * k + ctz32(rw);
                }
                kl = k;
                last = 32 * k + 31 - clz(rw);
                for (; rw; rw &= rw - 1, ++n)
                    if (n < FILL_LIST)
                        row_xs[n] = 32 * k + ctz32(rw);
            }
            /* prefix: the first span (capped), then the next cell if any */
            uint a = 1;
            while (a < n && a < PREFIX_RUN_MAX && a < FILL_LIST && row_xs[a] == first + a)
                ++a;
            uint g = (a < n && a < PREFIX_RUN_MAX && a < FILL_LIST) ? row_xs[a] - first : 0;
            row_key = 1 + (ulong)(a - 1) + ((ulong)g << 4) + ((ulong)first << 36);
            row_slot = (uint)((row_key * 0x9E3779B97F4A7C15ul) >> 40) & (CURSOR_SLOTS - 1);
            uint h0 = max(lowest_free, first);
            if (n <= FILL_LIST && cursor_keys[row_slot] == row_key)
                h0 = max(h0, cursor_vals[row_slot]);
            row_info[0] = n;
            row_info[1] = first;
            row_info[2] = last;
            row_info[3] = kf;
            row_info[4] = kl;
            row_info[5] = a + (g ? 1 : 0);
            row_info[6] = h0;
            best_prefix = UINT_MAX;
        }
        barrier(CLK_LOCAL_MEM_FENCE);
        uint ncells = row_info[0], xfirst = row_info[1], xlast = row_info[2];
        uint kfirst = row_info[3], klast = row_info[4], kprefix = row_info[5], h0 = row_info[6];
        if (ncells == 0) {
            if (lid == 0)
                O[r] = 0;
            barrier(CLK_LOCAL_MEM_FENCE); /* row_info is rewritten for the next row */
            continue;
        }
        ulong base = h0 - xfirst;
        bool prefix_seen = false;
        uint found;
        for (;;) {
            uint cur = round % 3;
            if (lid == 0)
                best[(round + 1) % 3] = UINT_MAX;
            /* Work-item lid tests windows lid, lid + FILL_WG, ... and stops at its first fit,
             * which is its smallest; the group's smallest is the atomic_min of those. */
            for (uint k = 0; k < FILL_WINDOWS; ++k) {
                ulong o = base + 64ul * (lid + (ulong)k * FILL_WG);
                if (o + xlast >= capacity)
                    break;
                ulong prefix;
                ulong free = ~conflicts64(row_xs, ncells, kprefix, D, dwords, row_bit0, mx, kfirst,
                                          klast, occ, owords, o, &prefix);
                if (~prefix && !prefix_seen) { /* this item's windows ascend: first is smallest */
                    atomic_min(&best_prefix, (uint)(o + ctz64(~prefix)));
                    prefix_seen = true;
                }
                if (free) {
                    ulong cand = o + ctz64(free);
                    if (cand + xlast < capacity)
                        atomic_min(&best[cur], (uint)cand);
                    break;
                }
            }
            /* Global too: work-item 0 marks the occupancy after the search, which the windows read. */
            barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
            found = best[cur];
            ++round;
            if (found != UINT_MAX || base + ROUND_SPAN + xlast >= capacity)
                break;
            base += ROUND_SPAN;
        }
        if (found == UINT_MAX) { /* uniform: every work-item read the same slot */
            if (lid == 0)
                status[1] = 1;
            return;
        }
        if (lid == 0) {
            /* Mark the row's cells (one writer: 64-bit atomics are an extension). */
            for (uint k = kfirst; k <= klast; ++k) {
                ulong rw = row_word(D, dwords, row_bit0, mx, k);
                if (!rw)
                    continue;
                ulong p = (ulong)found + 32ul * k;
                ulong w = p >> 6;
                uint s = (uint)(p & 63);
                occ[w] |= rw << s;
                if (s > 32 && w + 1 < owords)
                    occ[w + 1] |= rw >> (64 - s);
            }
            O[r] = found;
            nh = max(nh, found + xlast + 1);
            if (ncells <= FILL_LIST) {
                cursor_keys[row_slot] = row_key;
                cursor_vals[row_slot] = best_prefix + xfirst;
            }
            ulong w = lowest_free >> 6;
            ulong word = w < owords ? occ[w] | ((1ul << (lowest_free & 63)) - 1ul) : ~0ul;
            while (word == ~0ul && w + 1 < owords)
                word = occ[++w];
            lowest_free = word == ~0ul ? capacity : min(capacity, (uint)(64 * w + ctz64(~word)));
        }
        /* Global too: the next row's windows read the occupancy work-item 0 just marked (a local
         * fence orders only __local memory). */
        barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
    }
    if (lid == 0) {
        status[0] = nh;
        status[1] = 0;
    }
}

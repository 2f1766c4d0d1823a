// Single-threaded first-fit FILLOFFSETS (see fill_offsets.hpp for the exact semantics).
//
// The answer is always the textbook first fit; everything below only skips offsets that are
// proven to fail:
// - Rows are extracted once as 64-bit words from their (unaligned) bit slice of D. The occupancy
//   is a bit array of 64-bit words, read at any bit offset with two loads and two shifts.
// - Lower bounds from monotone cursors (occupancy only grows, so the lowest position of any fixed
//   pattern of free slots only moves up, and each cursor is advanced lazily, word by word):
//   * `lf`, the lowest free slot: a row cannot sit below lf - x_first;
//   * (Auto) for the distance d = x_last - x_first, the lowest p with p and p + d both free;
//   * (Auto) for the row's longest run of L consecutive non-empty cells (L capped at kMaxRun),
//     the lowest run of L consecutive free slots.
// - Candidates are then searched with x_first first aligned on a free slot (ctz of the inverted
//   occupancy word). Auto first tries that single candidate word-wide (one AND per non-zero row
//   word: the common case of a row that fits right at the frontier), then:
// - Window (Auto, Window): 64 * W consecutive candidates at once. For each non-empty cell x,
//   read occupancy bits [o + x, o + x + 64W); their OR has bit i set iff candidate o + i fails,
//   so the first clear bit is the first fit. Cells are tested heads of runs first (neighbouring
//   cells mostly re-test the same occupied slots) and a window stops as soon as all its
//   candidates have failed; then it jumps past them and re-aligns x_first. Windows are one word
//   wide, then kMid, then kWide words (SSE2 two words at a time where available: SSE2 is part
//   of the x86-64 baseline, so no -march flag is needed).
// - WordSkip (the simpler variant, kept for comparison): one candidate at a time, one AND per
//   non-zero row word; on a conflict at cell x_c, jump to the next offset that puts x_c on a free
//   slot, then re-align x_first the same way.
//
// Reads never leave the allocation: the first fit is <= NH <= capacity, so every read is below
// capacity + Mx + 64 * (kWide + 1) slots, and the allocation is ceil(capacity / 64) words plus a
// guard zone of ceil(Mx / 64) + kWide + 2 words in which no bit is ever set.
#include "fill_offsets.hpp"

#include <algorithm>
#include <chrono>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace gridbench {
namespace {

constexpr int kMid = 4;            // 64-bit words of candidates in the next windows,
constexpr int kMidTries = 2;       //   for this many windows,
constexpr int kWide = 8;           // then this many (the guard zone is sized for it)
constexpr unsigned kMaxRun = 16;   // longest run of cells used for the run-cursor bound
constexpr uint64_t kAll = ~uint64_t{0};

inline unsigned ctz64(uint64_t v) { return static_cast<unsigned>(__builtin_ctzll(v)); }
inline unsigned clz64(uint64_t v) { return static_cast<unsigned>(__builtin_clzll(v)); }
inline unsigned popcount64(uint64_t v) { return static_cast<unsigned>(__builtin_popcountll(v)); }

// 64 bits of D starting at an arbitrary bit position; bits past the array read as 0.
class DomainBits {
  public:
    DomainBits(const uint32_t* d, std::size_t n) : d_(d), n_(n) {}

    uint64_t bits64(uint64_t pos) const {
        const uint64_t q = pos >> 5;
        const unsigned s = static_cast<unsigned>(pos & 31);
        uint64_t lo, hi;
        if (q + 2 < n_) {
            lo = static_cast<uint64_t>(d_[q]) | (static_cast<uint64_t>(d_[q + 1]) << 32);
            hi = d_[q + 2];
        } else {
            lo = static_cast<uint64_t>(get(q)) | (static_cast<uint64_t>(get(q + 1)) << 32);
            hi = get(q + 2);
        }
        // (hi << 1) << (63 - s) == hi << (64 - s) without the undefined shift by 64 when s == 0.
        return (lo >> s) | ((hi << 1) << (63 - s));
    }

  private:
    uint32_t get(uint64_t i) const { return i < n_ ? d_[i] : 0u; }
    const uint32_t* d_;
    uint64_t n_;
};

// The slot occupancy: `capacity` slots as bits, plus a guard zone of zero words.
class Occupancy {
  public:
    Occupancy(uint64_t capacity, uint64_t mx) : cap_(capacity), guard_((mx + 63) / 64 + kWide + 2) {
        w_.assign(words_for(cap_), 0);
    }

    uint64_t capacity() const { return cap_; }

    // Make slots [0, need) writable: the capacity becomes max(2 * capacity, need).
    void ensure(uint64_t need) {
        if (need <= cap_) return;
        if (cap_ > (std::numeric_limits<uint64_t>::max() >> 2))
            throw std::overflow_error("FILLOFFSETS: slot capacity overflow");
        const uint64_t nc = std::max(2 * cap_, need);
        w_.resize(words_for(nc), 0);
        cap_ = nc;
    }

    // Slots p .. p+63 as bits 0..63.
    uint64_t read64(uint64_t p) const {
        const uint64_t* w = w_.data();
        const uint64_t k = p >> 6;
        const unsigned s = static_cast<unsigned>(p & 63);
        return (w[k] >> s) | ((w[k + 1] << 1) << (63 - s));
    }

    // Smallest free slot >= p (the guard zone guarantees one).
    uint64_t next_free(uint64_t p) const {
        const uint64_t* w = w_.data();
        uint64_t k = p >> 6;
        uint64_t v = ~w[k] & (kAll << (p & 63));
        while (v == 0) v = ~w[++k];
        return (k << 6) + ctz64(v);
    }

    // Smallest p >= from with slots p and p + d both free.
    uint64_t next_free_pair(uint64_t from, uint64_t d) const {
        uint64_t p = next_free(from);
        for (;;) {
            const uint64_t m = ~read64(p) & ~read64(p + d);
            if (m) return p + ctz64(m);
            p = next_free(p + 64);
        }
    }

    // Smallest p >= from with slots p .. p + len - 1 all free (1 <= len <= 64).
    uint64_t next_free_run(uint64_t from, unsigned len) const {
        uint64_t p = next_free(from);
        for (;;) {
            uint64_t m = ~read64(p);
            for (unsigned i = 1; i < len && m; ++i) m &= ~read64(p + i);
            if (m) return p + ctz64(m);
            p = next_free(p + 64);
        }
    }

    // First fit among the 64 * W candidates o .. o + 64W - 1 for the cells xs[0..n): bit i of
    // OR_x occ[o + x + i] is set iff candidate o + i fails. Returns i, or kAll if none fits.
    template <int W>
    uint64_t window(uint64_t o, const uint32_t* xs, uint64_t n) const {
        const uint64_t* w = w_.data();
        uint64_t bad[W] = {};
#if defined(__SSE2__)
        if constexpr (W % 2 == 0) {
            // The same loop on two 64-bit lanes at a time (SSE2 is part of the x86-64 baseline).
            __m128i acc[W / 2];
            for (int i = 0; i < W / 2; ++i) acc[i] = _mm_setzero_si128();
            const __m128i ones = _mm_set1_epi32(-1);
            for (uint64_t t = 0; t < n; ++t) {
                const uint64_t p = o + xs[t];
                const uint64_t k = p >> 6;
                const int s = static_cast<int>(p & 63);
                const __m128i sr = _mm_cvtsi32_si128(s), sl = _mm_cvtsi32_si128(63 - s);
                __m128i all = ones;
                for (int i = 0; i < W / 2; ++i) {
                    const __m128i lo = _mm_loadu_si128(reinterpret_cast<const __m128i*>(w + k + 2 * i));
                    const __m128i hi = _mm_loadu_si128(reinterpret_cast<const __m128i*>(w + k + 2 * i + 1));
                    const __m128i v = _mm_or_si128(_mm_srl_epi64(lo, sr),
                                                   _mm_sll_epi64(_mm_slli_epi64(hi, 1), sl));
                    acc[i] = _mm_or_si128(acc[i], v);
                    all = _mm_and_si128(all, acc[i]);
                }
                if (_mm_movemask_epi8(_mm_cmpeq_epi32(all, ones)) == 0xFFFF) return kAll;
            }
            for (int i = 0; i < W / 2; ++i) _mm_storeu_si128(reinterpret_cast<__m128i*>(bad + 2 * i), acc[i]);
        } else
#endif
        {
            for (uint64_t t = 0; t < n; ++t) {
                const uint64_t p = o + xs[t];
                const uint64_t k = p >> 6;
                const unsigned s = static_cast<unsigned>(p & 63);
                uint64_t all = kAll;
                for (int i = 0; i < W; ++i) {
                    bad[i] |= (w[k + i] >> s) | ((w[k + i + 1] << 1) << (63 - s));
                    all &= bad[i];
                }
                if (all == kAll) return kAll;
            }
        }
        for (int i = 0; i < W; ++i)
            if (bad[i] != kAll) return 64 * static_cast<uint64_t>(i) + ctz64(~bad[i]);
        return kAll;
    }

    // The first non-empty cell x (from the row words) whose slot o + x is occupied, or kAll.
    uint64_t first_conflict(uint64_t o, const uint64_t* rw, const uint32_t* nz, uint64_t nnz) const {
        for (uint64_t t = 0; t < nnz; ++t) {
            const uint64_t j = nz[t];
            const uint64_t hit = read64(o + 64 * j) & rw[j];
            if (hit) return 64 * j + ctz64(hit);
        }
        return kAll;
    }

    // Occupy the slots p + i for each set bit i of `bits` (all of them < capacity).
    void set(uint64_t p, uint64_t bits) {
        uint64_t* w = w_.data();
        const uint64_t k = p >> 6;
        const unsigned s = static_cast<unsigned>(p & 63);
        w[k] |= bits << s;
        const uint64_t spill = (bits >> 1) >> (63 - s);
        if (spill) w[k + 1] |= spill;
    }

  private:
    uint64_t words_for(uint64_t cap) const { return (cap + 63) / 64 + guard_; }
    uint64_t cap_;
    uint64_t guard_;
    std::vector<uint64_t> w_;
};

}  // namespace

FillResult fill_offsets(const uint32_t* D, std::size_t d_words, uint64_t mx, uint64_t rows,
                        const uint32_t* order, uint32_t* O, uint64_t capacity, Strategy strategy) {
    if (mx == 0) throw std::invalid_argument("FILLOFFSETS: Mx must be >= 1");
    if (capacity == 0) throw std::invalid_argument("FILLOFFSETS: capacity must be >= 1");
    if (rows != 0 && mx > std::numeric_limits<uint64_t>::max() / 64 / rows)
        throw std::invalid_argument("FILLOFFSETS: Mx * rows overflows 64-bit cell indices");
    const uint64_t cells = mx * rows;
    const uint64_t want_words = (cells + 31) / 32;
    if (static_cast<uint64_t>(d_words) != want_words)
        throw std::invalid_argument("FILLOFFSETS: D has " + std::to_string(d_words) +
                                    " uint32 words, expected ceil(Mx*My*Mz/32) = " +
                                    std::to_string(want_words));
    if (order) {
        for (uint64_t i = 0; i < rows; ++i)
            if (order[i] >= rows)
                throw std::invalid_argument("FILLOFFSETS: order[" + std::to_string(i) + "] = " +
                                            std::to_string(order[i]) + " is not a row index < " +
                                            std::to_string(rows));
    }

    const auto t0 = std::chrono::steady_clock::now();

    const DomainBits dom(D, d_words);
    Occupancy occ(capacity, mx);
    const uint64_t nw = (mx + 63) / 64;
    const uint64_t tail_mask = (mx % 64) ? ((uint64_t{1} << (mx % 64)) - 1) : kAll;
    const bool auto_mode = strategy == Strategy::Auto;
    std::vector<uint64_t> rw(nw + 1, 0);  // the row's occupancy words (+1 zero word)
    std::vector<uint32_t> nz(nw);         // indices of its non-zero words
    std::vector<uint32_t> xs(mx);         // its non-empty cells, heads of runs first
    std::vector<uint64_t> pair_cursor(auto_mode ? mx : 0, 0);
    std::vector<uint64_t> run_cursor(kMaxRun + 1, 0);
    uint64_t nh = 0;
    uint64_t lf = 0;  // lowest free slot: all slots below are occupied

    for (uint64_t i = 0; i < rows; ++i) {
        const uint64_t r = order ? order[i] : i;
        const uint64_t base = r * mx;
        uint64_t nnz = 0, count = 0;
        for (uint64_t j = 0; j < nw; ++j) {
            uint64_t v = dom.bits64(base + 64 * j);
            if (j + 1 == nw) v &= tail_mask;
            rw[j] = v;
            if (v) {
                nz[nnz++] = static_cast<uint32_t>(j);
                count += popcount64(v);
            }
        }
        if (nnz == 0) {
            O[r] = 0;
            continue;
        }
        const uint64_t xf = 64 * uint64_t{nz[0]} + ctz64(rw[nz[0]]);
        const uint64_t jl = nz[nnz - 1];
        const uint64_t xl = 64 * jl + 63 - clz64(rw[jl]);

        uint64_t o = lf > xf ? lf - xf : 0;
        if (count == 1) {
            o = occ.next_free(o + xf) - xf;
        } else if (strategy == Strategy::WordSkip) {
            for (;;) {
                o = occ.next_free(o + xf) - xf;  // x_first on a free slot
                const uint64_t xc = occ.first_conflict(o, rw.data(), nz.data(), nnz);
                if (xc == kAll) break;
                o = occ.next_free(o + xc) - xc;  // x_c on a free slot (o + x_c was occupied)
            }
        } else {
            // Cells in test order: the head of every run of non-empty cells, then the others.
            uint64_t heads_n = 0, rest = count, prev_top = 0;
            for (uint64_t t = 0; t < nnz; ++t) {
                const uint64_t j = nz[t];
                const uint64_t v = rw[j];
                if (t == 0 || nz[t - 1] + 1 != j) prev_top = 0;
                const uint64_t heads = v & ~((v << 1) | prev_top);
                prev_top = v >> 63;
                for (uint64_t h = heads; h; h &= h - 1)
                    xs[heads_n++] = static_cast<uint32_t>(64 * j + ctz64(h));
                for (uint64_t b = v & ~heads; b; b &= b - 1)
                    xs[--rest] = static_cast<uint32_t>(64 * j + ctz64(b));
            }
            if (auto_mode) {
                // Pair bound: x_first and x_last need two free slots xl - xf apart.
                uint64_t& pc = pair_cursor[xl - xf];
                pc = occ.next_free_pair(std::max(pc, lf), xl - xf);
                if (pc > xf) o = std::max(o, pc - xf);
                // Run bound: the longest run of cells needs that many consecutive free slots.
                unsigned best_len = 1;
                uint64_t best_start = 0;
                for (uint64_t t = 0; t < heads_n && best_len < kMaxRun; ++t) {
                    const uint64_t h = xs[t];
                    const uint64_t j = h >> 6, s = h & 63;
                    const uint64_t bits = (rw[j] >> s) | ((rw[j + 1] << 1) << (63 - s));
                    const unsigned len = ~bits ? ctz64(~bits) : 64;
                    if (len > best_len) best_len = std::min(len, kMaxRun), best_start = h;
                }
                if (best_len >= 2) {
                    uint64_t& rc = run_cursor[best_len];
                    rc = occ.next_free_run(std::max(rc, lf), best_len);
                    if (rc > best_start) o = std::max(o, rc - best_start);
                }
            }
            o = occ.next_free(o + xf) - xf;  // x_first on a free slot
            if (!auto_mode || occ.first_conflict(o, rw.data(), nz.data(), nnz) != kAll) {
                // One 64-candidate window first (the fit is often right there), then wider ones:
                // per candidate they cost less, but they need more cells to rule all out.
                uint64_t d = occ.window<1>(o, xs.data(), count);
                if (d == kAll) {
                    o = occ.next_free(o + 64 + xf) - xf;
                    for (int tries = 0; tries < kMidTries && d == kAll; ++tries)
                        if ((d = occ.window<kMid>(o, xs.data(), count)) == kAll)
                            o = occ.next_free(o + 64 * kMid + xf) - xf;
                    if (d == kAll)
                        while ((d = occ.window<kWide>(o, xs.data(), count)) == kAll)
                            o = occ.next_free(o + 64 * kWide + xf) - xf;
                }
                o += d;
            }
        }

        if (o > std::numeric_limits<uint32_t>::max())
            throw std::overflow_error("FILLOFFSETS: row offset " + std::to_string(o) +
                                      " does not fit uint32");
        const uint64_t need = o + xl + 1;
        occ.ensure(need);
        for (uint64_t t = 0; t < nnz; ++t) {
            const uint64_t j = nz[t];
            occ.set(o + 64 * j, rw[j]);
        }
        O[r] = static_cast<uint32_t>(o);
        nh = std::max(nh, need);
        lf = occ.next_free(lf);
    }

    const auto t1 = std::chrono::steady_clock::now();
    return FillResult{nh, occ.capacity(), std::chrono::duration<double>(t1 - t0).count()};
}

}  // namespace gridbench

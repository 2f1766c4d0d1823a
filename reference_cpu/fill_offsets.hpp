// Single-threaded FILLOFFSETS: the CPU reference of the paper's compressed-grid row packing.
//
// Semantics (identical to harness.grids.reference.fill_offsets, see docs/ARCHITECTURE.md,
// section 2): rows r = y + My*z, each the bit slice [r*Mx, (r+1)*Mx) of the domain bits D, are
// visited in `order`; each non-empty row gets the smallest offset o >= 0 such that no non-empty
// cell x of the row lands on an occupied slot o + x, and those slots become occupied. Empty rows
// get O = 0. NH = 1 + max(o + x) over all non-empty cells (0 when there is none).
//
// The slot occupancy is a bit array of `capacity` slots (plus a read-only zero guard zone). When
// a placement needs slot >= capacity, the capacity becomes max(2 * capacity, needed) before
// anything is written; the final capacity is returned. NH <= capacity always holds.
#pragma once

#include <cstddef>
#include <cstdint>

namespace gridbench {

enum class Strategy {
    Auto,      // cursor lower bounds + a word-wide test of the first candidate + Window search
    WordSkip,  // word-wide test of one candidate offset, skip ahead past the conflicting slot
    Window,    // bit-parallel test of 64 (then 256) consecutive candidate offsets at once
};

struct FillResult {
    uint64_t nh;
    uint64_t capacity;  // final slot capacity
    double seconds;     // steady_clock time of the fill step (occupancy allocation + row loop)
};

// D: d_words uint32 words, d_words == ceil(mx * rows / 32). order: `rows` row indices (each <
// rows; a permutation for meaningful results), or nullptr for increasing r. O: `rows` outputs.
// Throws std::invalid_argument on bad sizes / indices, std::overflow_error if an offset does not
// fit uint32.
FillResult fill_offsets(const uint32_t* D, std::size_t d_words, uint64_t mx, uint64_t rows,
                        const uint32_t* order, uint32_t* O, uint64_t capacity,
                        Strategy strategy = Strategy::Auto);

}  // namespace gridbench

// nanobind module `gridbench_ref`: the C++ FILLOFFSETS reference, wrapped by harness/grids/cpu_reference.py.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>

#include <optional>
#include <stdexcept>
#include <string>

#include "fill_offsets.hpp"

namespace nb = nanobind;
using namespace nb::literals;

using InArray = nb::ndarray<const uint32_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using OutArray = nb::ndarray<uint32_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

static gridbench::Strategy parse_strategy(const std::string& s) {
    if (s == "auto") return gridbench::Strategy::Auto;
    if (s == "wordskip") return gridbench::Strategy::WordSkip;
    if (s == "window") return gridbench::Strategy::Window;
    throw std::invalid_argument("unknown FILLOFFSETS strategy '" + s +
                                "' (expected auto, wordskip or window)");
}

NB_MODULE(gridbench_ref, m) {
    m.doc() = "Single-threaded C++17 FILLOFFSETS reference (first-fit row packing) for gridbench.";
    m.attr("__version__") = "1.0.0";

    m.def(
        "fill_offsets",
        [](InArray D, uint64_t mx, uint64_t my, uint64_t mz, std::optional<InArray> order,
           OutArray O, uint64_t capacity, const std::string& strategy) {
            const gridbench::Strategy strat = parse_strategy(strategy);
            if (my != 0 && mz > UINT64_MAX / my)
                throw std::invalid_argument("FILLOFFSETS: My * Mz overflows");
            const uint64_t rows = my * mz;
            if (O.shape(0) != rows)
                throw std::invalid_argument("FILLOFFSETS: O has " + std::to_string(O.shape(0)) +
                                            " entries, expected My*Mz = " + std::to_string(rows));
            if (order && order->shape(0) != rows)
                throw std::invalid_argument("FILLOFFSETS: order has " +
                                            std::to_string(order->shape(0)) +
                                            " entries, expected My*Mz = " + std::to_string(rows));
            const uint32_t* d = D.data();
            const std::size_t nd = D.shape(0);
            const uint32_t* ord = order ? order->data() : nullptr;
            uint32_t* o = O.data();
            gridbench::FillResult res;
            {
                nb::gil_scoped_release release;
                res = gridbench::fill_offsets(d, nd, mx, rows, ord, o, capacity, strat);
            }
            return nb::make_tuple(res.nh, res.capacity, res.seconds);
        },
        "D"_a.noconvert(), "mx"_a, "my"_a, "mz"_a, "order"_a.noconvert().none(), "O"_a.noconvert(),
        "capacity"_a, "strategy"_a = "auto",
        "First-fit row offsets. Writes O in place; returns (nh, final_capacity, seconds).\n"
        "D: uint32 domain bits (ceil(Mx*My*Mz/32) words); order: uint32 row permutation or None\n"
        "(increasing r); O: uint32 output of My*Mz entries; capacity: initial slot capacity >= 1;\n"
        "seconds: steady_clock time of the fill step itself.");
}

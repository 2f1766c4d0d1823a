// nanobind module `gridbench_embree`: the C++ Embree speed peer, wrapped by harness/trace/peer.py.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>

#include <memory>
#include <stdexcept>
#include <string>

#include "embree_peer.hpp"

namespace nb = nanobind;
using namespace nb::literals;

using Vec3Array = nb::ndarray<const float, nb::ndim<2>, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using Face3Array = nb::ndarray<const uint32_t, nb::ndim<2>, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using FloatIn = nb::ndarray<const float, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using FloatOut = nb::ndarray<float, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using IntOut = nb::ndarray<int32_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using ByteOut = nb::ndarray<uint8_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

namespace {

RTCBuildQuality parse_quality(const std::string& q) {
    if (q == "low") return RTC_BUILD_QUALITY_LOW;
    if (q == "medium") return RTC_BUILD_QUALITY_MEDIUM;
    if (q == "high") return RTC_BUILD_QUALITY_HIGH;
    throw std::invalid_argument("Embree peer: build quality must be low, medium or high, got '" + q + "'");
}

gridbench::RayArrays rays_of(const Vec3Array& org, const Vec3Array& dir, const FloatIn& tmin, const FloatIn& tmax) {
    const std::size_t n = org.shape(0);
    if (dir.shape(0) != n || tmin.shape(0) != n || tmax.shape(0) != n)
        throw std::invalid_argument("Embree peer: origins, directions, tmin and tmax must have the same length");
    return {org.data(), dir.data(), tmin.data(), tmax.data(), n};
}

gridbench::TraceOptions options_of(int packet, bool coherent, int threads, std::size_t chunk) {
    gridbench::TraceOptions o;
    o.packet = packet;
    o.coherent = coherent;
    o.threads = threads;
    o.chunk = chunk;
    return o;
}

void check_out(std::size_t have, std::size_t n, const char* what) {
    if (have != n)
        throw std::invalid_argument(std::string("Embree peer: output '") + what + "' has " + std::to_string(have) +
                                    " entries for " + std::to_string(n) + " rays");
}

}  // namespace

NB_MODULE(gridbench_embree, m) {
    m.doc() = "Intel Embree 4 from C++ (the speed peer): packet and single-ray queries timed in C++.";
    m.def("version", &gridbench::embree_version, "Embree's version as an integer (40400 is 4.4.0).");
    m.def("device_report", &gridbench::embree_device_report, "device_config"_a = "",
          "Embree's verbose start-up report (CPU, ISA, tasking) and its native packet sizes, as text.");

    nb::class_<gridbench::EmbreePeer>(m, "Scene")
        .def(
            "__init__",
            [](gridbench::EmbreePeer* self, Vec3Array vertices, Face3Array faces, bool robust,
               const std::string& quality, int build_threads, bool compact, const std::string& device_config,
               bool share_faces) {
                const RTCBuildQuality q = parse_quality(quality);
                const float* v = vertices.data();
                const uint32_t* f = faces.data();
                const std::size_t nv = vertices.shape(0), nf = faces.shape(0);
                nb::gil_scoped_release release;
                new (self)
                    gridbench::EmbreePeer(v, nv, f, nf, robust, compact, q, build_threads, device_config, share_faces);
            },
            "vertices"_a.noconvert(), "faces"_a.noconvert(), "robust"_a, "quality"_a, "build_threads"_a = 0,
            "compact"_a = false, "device_config"_a = "", "share_faces"_a = false,
            "Uploads a triangle mesh (float32 n x 3 vertices, uint32 m x 3 faces) and commits its BVH; with "
            "share_faces, Embree reads `faces` in place, and the caller keeps it alive as long as the scene.")
        .def_prop_ro("build_seconds", &gridbench::EmbreePeer::build_seconds, "rtcCommitScene time (steady_clock).")
        .def_prop_ro("memory_bytes", &gridbench::EmbreePeer::memory_bytes,
                     "Bytes Embree holds after the build (geometry + BVH), from its memory monitor callback.")
        .def_prop_ro("peak_memory_bytes", &gridbench::EmbreePeer::peak_memory_bytes,
                     "Most bytes Embree held during the build.")
        .def_prop_ro("shared_bytes", &gridbench::EmbreePeer::shared_bytes,
                     "Bytes of the caller's buffers Embree reads in place (not in Embree's own count).")
        .def_prop_ro("n_triangles", &gridbench::EmbreePeer::n_triangles)
        .def(
            "intersect",
            [](const gridbench::EmbreePeer& p, Vec3Array org, Vec3Array dir, FloatIn tmin, FloatIn tmax, FloatOut t,
               IntOut prim, FloatOut u, FloatOut v, int packet, bool coherent, int threads, std::size_t chunk) {
                const auto rays = rays_of(org, dir, tmin, tmax);
                check_out(t.shape(0), rays.n, "t");
                check_out(prim.shape(0), rays.n, "prim");
                check_out(u.shape(0), rays.n, "u");
                check_out(v.shape(0), rays.n, "v");
                const gridbench::HitArrays hits{t.data(), prim.data(), u.data(), v.data()};
                const auto opt = options_of(packet, coherent, threads, chunk);
                nb::gil_scoped_release release;
                return p.intersect(rays, hits, opt);
            },
            "origins"_a.noconvert(), "directions"_a.noconvert(), "tmin"_a.noconvert(), "tmax"_a.noconvert(),
            "t"_a.noconvert(), "prim"_a.noconvert(), "u"_a.noconvert(), "v"_a.noconvert(), "packet"_a = 16,
            "coherent"_a = true, "threads"_a = 0, "chunk"_a = 1024,
            "Closest hits into t, prim, u, v; returns the trace's wall time in seconds.")
        .def(
            "occluded",
            [](const gridbench::EmbreePeer& p, Vec3Array org, Vec3Array dir, FloatIn tmin, FloatIn tmax, ByteOut out,
               int packet, bool coherent, int threads, std::size_t chunk) {
                const auto rays = rays_of(org, dir, tmin, tmax);
                check_out(out.shape(0), rays.n, "occluded");
                const auto opt = options_of(packet, coherent, threads, chunk);
                nb::gil_scoped_release release;
                return p.occluded(rays, out.data(), opt);
            },
            "origins"_a.noconvert(), "directions"_a.noconvert(), "tmin"_a.noconvert(), "tmax"_a.noconvert(),
            "occluded"_a.noconvert(), "packet"_a = 16, "coherent"_a = true, "threads"_a = 0, "chunk"_a = 1024,
            "1 where a ray is blocked inside its t range; returns the wall time in seconds.");
}

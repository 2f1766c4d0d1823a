// See embree_peer.hpp. Packets follow Embree's structure-of-arrays layout: for N lanes, the 12 ray
// fields (org_x .. flags) of N words each, then the hit fields Ng_x .. geomID of N words each,
// then instance ids, whose count depends on Embree's build options (embree_abi.hpp): `kHitSlack`
// spare words per lane leave room for up to eight instance levels with instance-array ids.
#include "embree_peer.hpp"

#include <unistd.h>
#include <xmmintrin.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <thread>
#include <vector>

namespace gridbench {
namespace {

constexpr std::size_t kRayWords = 12;
constexpr std::size_t kHitWords = 7;  // Ng_x, Ng_y, Ng_z, u, v, primID, geomID
constexpr std::size_t kHitSlack = 16;
constexpr float kInf = std::numeric_limits<float>::infinity();

// Embree asks every thread that calls it to run with flush-to-zero and denormals-are-zero set
// (denormal arithmetic in its traversal is otherwise slow); the guard restores the caller's MXCSR,
// so a Python thread that traces through the peer keeps its own floating-point mode.
struct FlushDenormals {
    unsigned saved = _mm_getcsr();
    FlushDenormals() { _mm_setcsr(saved | 0x8040u); }  // FTZ (bit 15) | DAZ (bit 6)
    ~FlushDenormals() { _mm_setcsr(saved); }
};

// Field f of lane i in an N-lane structure-of-arrays block.
template <typename T>
inline T& lane(void* block, std::size_t N, std::size_t f, std::size_t i) {
    return reinterpret_cast<T*>(block)[f * N + i];
}

RTCQueryArguments query_arguments(bool coherent) {
    RTCQueryArguments a;
    std::memset(&a, 0, sizeof a);
    a.flags = coherent ? RTC_RAY_QUERY_FLAG_COHERENT : RTC_RAY_QUERY_FLAG_INCOHERENT;
    a.feature_mask = RTC_FEATURE_FLAG_ALL;
    return a;
}

// Writes ray j of `rays` into lane i of an N-lane block (N = 1 is the single-ray RTCRay layout,
// which is the same as one lane of N = 1).
inline void put_ray(void* block, std::size_t N, std::size_t i, const RayArrays& rays, std::size_t j) {
    lane<float>(block, N, 0, i) = rays.org[3 * j];
    lane<float>(block, N, 1, i) = rays.org[3 * j + 1];
    lane<float>(block, N, 2, i) = rays.org[3 * j + 2];
    lane<float>(block, N, 3, i) = rays.tmin[j];
    lane<float>(block, N, 4, i) = rays.dir[3 * j];
    lane<float>(block, N, 5, i) = rays.dir[3 * j + 1];
    lane<float>(block, N, 6, i) = rays.dir[3 * j + 2];
    lane<float>(block, N, 7, i) = 0.0f;
    lane<float>(block, N, 8, i) = rays.tmax[j];
    lane<uint32_t>(block, N, 9, i) = 0xffffffffu;
    lane<uint32_t>(block, N, 10, i) = static_cast<uint32_t>(j);
    lane<uint32_t>(block, N, 11, i) = 0;
    lane<uint32_t>(block, N, kRayWords + 6, i) = RTC_INVALID_GEOMETRY_ID;  // geomID
}

inline void get_hit(void* block, std::size_t N, std::size_t i, const HitArrays& hits, std::size_t j) {
    const bool hit = lane<uint32_t>(block, N, kRayWords + 6, i) != RTC_INVALID_GEOMETRY_ID;
    hits.t[j] = hit ? lane<float>(block, N, 8, i) : kInf;
    hits.prim[j] = hit ? static_cast<int32_t>(lane<uint32_t>(block, N, kRayWords + 5, i)) : -1;
    hits.u[j] = hit ? lane<float>(block, N, kRayWords + 3, i) : 0.0f;
    hits.v[j] = hit ? lane<float>(block, N, kRayWords + 4, i) : 0.0f;
}

void call_intersect(int N, const int* valid, RTCScene s, void* b, RTCQueryArguments* a) {
    switch (N) {
        case 1: rtcIntersect1(s, b, a); break;
        case 4: rtcIntersect4(valid, s, b, a); break;
        case 8: rtcIntersect8(valid, s, b, a); break;
        default: rtcIntersect16(valid, s, b, a); break;
    }
}

void call_occluded(int N, const int* valid, RTCScene s, void* b, RTCQueryArguments* a) {
    switch (N) {
        case 1: rtcOccluded1(s, b, a); break;
        case 4: rtcOccluded4(valid, s, b, a); break;
        case 8: rtcOccluded8(valid, s, b, a); break;
        default: rtcOccluded16(valid, s, b, a); break;
    }
}

void check_options(const TraceOptions& opt) {
    if (opt.packet != 1 && opt.packet != 4 && opt.packet != 8 && opt.packet != 16)
        throw std::invalid_argument("Embree peer: packet must be 1, 4, 8 or 16 rays, got " +
                                    std::to_string(opt.packet));
    if (opt.threads < 0 || opt.threads > 1024)
        throw std::invalid_argument("Embree peer: threads must be 0 (all cores) to 1024, got " +
                                    std::to_string(opt.threads));
    if (opt.chunk == 0 || opt.chunk % static_cast<std::size_t>(opt.packet) != 0)
        throw std::invalid_argument("Embree peer: chunk must be a positive multiple of the packet size");
}

// Rays Embree leaves undefined are refused rather than traced (the oracle reports them as misses).
// An empty range (tmin > tmax) is legal: such a ray is inactive, as the secondary rays of pixels
// that hit nothing are, and misses (is not occluded) without a call to Embree.
void check_rays(const RayArrays& r) {
    for (std::size_t j = 0; j < r.n; ++j) {
        bool ok = std::isfinite(r.tmin[j]) && !std::isnan(r.tmax[j]);
        for (int k = 0; k < 3 && ok; ++k) ok = std::isfinite(r.org[3 * j + k]) && std::isfinite(r.dir[3 * j + k]);
        if (!ok)
            throw std::invalid_argument("Embree peer: ray " + std::to_string(j) +
                                        " has a non-finite origin, direction or tmin, or a NaN tmax; such rays are "
                                        "not traced");
    }
}

inline bool active(const RayArrays& r, std::size_t j) { return r.tmin[j] <= r.tmax[j]; }

// Runs body(first, last, block) over chunks of rays on `threads` threads; returns the wall time.
template <typename Body>
double parallel_chunks(std::size_t n, const TraceOptions& opt, Body body) {
    const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
    const unsigned threads = opt.threads > 0 ? static_cast<unsigned>(opt.threads) : hw;
    std::atomic<std::size_t> next{0};
    const std::size_t N = static_cast<std::size_t>(opt.packet);
    auto worker = [&] {
        FlushDenormals ftz;
        // 64-byte aligned scratch for one packet: ray, hit and slack words, N lanes each.
        std::vector<float> scratch((kRayWords + kHitWords + kHitSlack) * N + 16);
        void* block = reinterpret_cast<void*>((reinterpret_cast<uintptr_t>(scratch.data()) + 63) & ~uintptr_t(63));
        for (;;) {
            const std::size_t a = next.fetch_add(opt.chunk);
            if (a >= n) break;
            body(a, std::min(n, a + opt.chunk), block);
        }
    };
    const auto t0 = std::chrono::steady_clock::now();
    if (threads == 1) {
        worker();
    } else {
        std::vector<std::thread> pool;
        pool.reserve(threads);
        for (unsigned k = 0; k < threads; ++k) pool.emplace_back(worker);
        for (auto& th : pool) th.join();
    }
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

bool EmbreePeer::memory_monitor(void* self, ssize_t bytes, bool /*post*/) {
    auto* p = static_cast<EmbreePeer*>(self);
    const int64_t now = p->memory_.fetch_add(bytes) + bytes;
    int64_t seen = p->memory_max_.load();
    while (now > seen && !p->memory_max_.compare_exchange_weak(seen, now)) {
    }
    return true;  // never refuse an allocation: the peer measures, it does not limit
}

void EmbreePeer::on_error(void* self, RTCError code, const char* message) {
    auto* p = static_cast<EmbreePeer*>(self);
    std::lock_guard<std::mutex> lock(p->error_mutex_);
    p->last_error_ = "Embree error " + std::to_string(static_cast<int>(code)) + ": " + (message ? message : "");
}

void EmbreePeer::check(const char* what) const {
    if (rtcGetDeviceError(device_) == RTC_ERROR_NONE) return;
    std::lock_guard<std::mutex> lock(error_mutex_);
    throw std::runtime_error(std::string("Embree peer: ") + what + " failed: " + last_error_);
}

EmbreePeer::EmbreePeer(const float* vertices, std::size_t n_vertices, const uint32_t* faces, std::size_t n_faces,
                       bool robust, bool compact, RTCBuildQuality quality, int build_threads,
                       const std::string& device_config, bool share_faces)
    : n_faces_(n_faces) {
    if (n_faces == 0) throw std::invalid_argument("Embree peer: the mesh has no triangles");
    if (n_vertices == 0) throw std::invalid_argument("Embree peer: the mesh has no vertices");
    if (n_faces > 0xffffffffu || n_vertices > 0xffffffffu)
        throw std::invalid_argument("Embree peer: more than 2^32 - 1 triangles or vertices");
    for (std::size_t k = 0; k < 3 * n_faces; ++k)
        if (faces[k] >= n_vertices)
            throw std::invalid_argument("Embree peer: face " + std::to_string(k / 3) + " names vertex " +
                                        std::to_string(faces[k]) + " of " + std::to_string(n_vertices));
    std::string config = device_config;
    if (build_threads > 0) config += (config.empty() ? "" : ",") + std::string("threads=") + std::to_string(build_threads);
    device_ = rtcNewDevice(config.c_str());
    if (!device_) throw std::runtime_error("Embree peer: rtcNewDevice failed (unsupported CPU?)");
    rtcSetDeviceErrorFunction(device_, &EmbreePeer::on_error, this);
    rtcSetDeviceMemoryMonitorFunction(device_, &EmbreePeer::memory_monitor, this);

    RTCGeometry geom = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* vb = static_cast<float*>(
        rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), n_vertices));
    uint32_t* ib = nullptr;
    if (share_faces) {
        rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, faces, 0, 3 * sizeof(uint32_t),
                                   n_faces);
        shared_bytes_ = static_cast<int64_t>(3 * sizeof(uint32_t) * n_faces);
    } else {
        ib = static_cast<uint32_t*>(
            rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), n_faces));
    }
    const bool failed = rtcGetDeviceError(device_) != RTC_ERROR_NONE;  // reading it clears it
    if (failed || !vb || (!share_faces && !ib)) {
        rtcReleaseGeometry(geom);
        std::lock_guard<std::mutex> lock(error_mutex_);
        throw std::runtime_error("Embree peer: setting the geometry buffers failed" +
                                 (last_error_.empty() ? std::string() : ": " + last_error_));
    }
    std::memcpy(vb, vertices, 3 * sizeof(float) * n_vertices);
    if (ib) std::memcpy(ib, faces, 3 * sizeof(uint32_t) * n_faces);
    rtcSetGeometryBuildQuality(geom, quality);
    rtcCommitGeometry(geom);
    scene_ = rtcNewScene(device_);
    rtcSetSceneFlags(scene_, static_cast<RTCSceneFlags>((robust ? RTC_SCENE_FLAG_ROBUST : RTC_SCENE_FLAG_NONE) |
                                                        (compact ? RTC_SCENE_FLAG_COMPACT : RTC_SCENE_FLAG_NONE)));
    rtcSetSceneBuildQuality(scene_, quality);
    rtcAttachGeometry(scene_, geom);
    rtcReleaseGeometry(geom);
    check("creating the scene");
    memory_max_.store(memory_.load());
    FlushDenormals ftz;
    const auto t0 = std::chrono::steady_clock::now();
    rtcCommitScene(scene_);
    build_seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    check("rtcCommitScene");
    memory_after_build_ = memory_.load();
    memory_peak_ = memory_max_.load();
}

EmbreePeer::~EmbreePeer() {
    if (scene_) rtcReleaseScene(scene_);
    if (device_) rtcReleaseDevice(device_);
}

// The packet loop both queries share: for every chunk a thread takes, each packet of N consecutive
// rays is written into the block with its valid mask, `query(valid, block)` is called when a lane
// is active, and `read(block, lane, ray)` takes each ray's answer back out.
template <typename Query, typename Read>
double EmbreePeer::run_packets(const RayArrays& rays, const TraceOptions& opt, const char* what, Query query,
                               Read read) const {
    check_options(opt);
    check_rays(rays);
    const std::size_t N = static_cast<std::size_t>(opt.packet);
    const double s = parallel_chunks(rays.n, opt, [&](std::size_t a, std::size_t b, void* block) {
        RTCQueryArguments args = query_arguments(opt.coherent);
        alignas(64) int valid[16];
        for (std::size_t p = a; p < b; p += N) {
            const std::size_t m = std::min(N, b - p);
            bool any = false;
            for (std::size_t i = 0; i < N; ++i) {
                valid[i] = i < m && active(rays, p + i) ? -1 : 0;
                any |= valid[i] != 0;
                put_ray(block, N, i, rays, i < m ? p + i : p);
            }
            if (any) query(valid, block, &args);
            for (std::size_t i = 0; i < m; ++i) read(block, i, p + i);
        }
    });
    check(what);
    return s;
}

double EmbreePeer::intersect(const RayArrays& rays, const HitArrays& hits, const TraceOptions& opt) const {
    const std::size_t N = static_cast<std::size_t>(opt.packet);
    return run_packets(
        rays, opt, "rtcIntersect",
        [&](const int* valid, void* block, RTCQueryArguments* args) {
            call_intersect(opt.packet, valid, scene_, block, args);
        },
        // An inactive ray's geomID stays invalid: a miss.
        [&](void* block, std::size_t i, std::size_t j) { get_hit(block, N, i, hits, j); });
}

double EmbreePeer::occluded(const RayArrays& rays, uint8_t* occluded, const TraceOptions& opt) const {
    const std::size_t N = static_cast<std::size_t>(opt.packet);
    return run_packets(
        rays, opt, "rtcOccluded",
        [&](const int* valid, void* block, RTCQueryArguments* args) {
            call_occluded(opt.packet, valid, scene_, block, args);
        },
        // Embree sets tfar to -inf for an occluded ray; an inactive one keeps its tmax.
        [&](void* block, std::size_t i, std::size_t j) { occluded[j] = lane<float>(block, N, 8, i) == -kInf ? 1 : 0; });
}

int embree_version() {
    RTCDevice d = rtcNewDevice("");
    if (!d) return 0;
    const int v = static_cast<int>(rtcGetDeviceProperty(d, RTC_DEVICE_PROPERTY_VERSION));
    rtcReleaseDevice(d);
    return v;
}

// Embree prints its verbose report on stdout; it is captured through a temporary file that
// stands in for file descriptor 1 while the device is created.
std::string embree_device_report(const std::string& device_config) {
    std::fflush(stdout);
    FILE* tmp = std::tmpfile();
    if (!tmp) return "";
    const int saved = dup(1);
    dup2(fileno(tmp), 1);
    const std::string config = device_config.empty() ? "verbose=1" : device_config + ",verbose=1";
    RTCDevice d = rtcNewDevice(config.c_str());
    std::fflush(stdout);
    dup2(saved, 1);
    close(saved);
    std::string text;
    if (d) {
        text += "native packets:";
        if (rtcGetDeviceProperty(d, RTC_DEVICE_PROPERTY_NATIVE_RAY4_SUPPORTED)) text += " 4";
        if (rtcGetDeviceProperty(d, RTC_DEVICE_PROPERTY_NATIVE_RAY8_SUPPORTED)) text += " 8";
        if (rtcGetDeviceProperty(d, RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED)) text += " 16";
        text += "\n";
        rtcReleaseDevice(d);
    }
    std::rewind(tmp);
    char buf[4096];
    std::size_t k;
    while ((k = std::fread(buf, 1, sizeof buf, tmp)) > 0) text.append(buf, k);
    std::fclose(tmp);
    return text;
}

}  // namespace gridbench

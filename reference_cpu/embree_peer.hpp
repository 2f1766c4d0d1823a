// The speed peer: Intel Embree 4 called from C++ the way its documentation recommends for each
// job, timed in C++ with no Python in the loop. One `EmbreePeer` owns a device and one committed
// scene (a triangle mesh with one robust flag and one build quality); `intersect` and `occluded`
// trace float32 rays on `threads` std::threads that take chunks of consecutive rays, each chunk
// in packets of 1, 4, 8 or 16 consecutive rays (rtcIntersect1/4/8/16, rtcOccluded1/4/8/16) with
// the coherent or the incoherent query flag.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <mutex>
#include <string>

#include "embree_abi.hpp"

namespace gridbench {

struct RayArrays {  // n rays: origins and directions (n x 3, row-major), t ranges
    const float* org;
    const float* dir;
    const float* tmin;
    const float* tmax;
    std::size_t n;
};

struct HitArrays {  // closest hits: t (inf on a miss), triangle id (-1 on a miss), barycentrics
    float* t;
    int32_t* prim;
    float* u;
    float* v;
};

struct TraceOptions {
    int packet = 16;        // 1, 4, 8 or 16 rays per Embree call
    bool coherent = true;   // RTC_RAY_QUERY_FLAG_COHERENT (else INCOHERENT)
    int threads = 0;        // 0: std::thread::hardware_concurrency()
    std::size_t chunk = 1024;  // rays a thread takes at a time (whole packets)
};

class EmbreePeer {
public:
    // Builds the scene; throws std::invalid_argument for an empty or malformed mesh and
    // std::runtime_error with Embree's own message when Embree reports an error. `compact` is
    // RTC_SCENE_FLAG_COMPACT (Embree's smaller BVH layout); `device_config` is added to Embree's
    // device configuration string, e.g. "max_isa=avx2" to run as on an AVX2 CPU. `share_faces`:
    // Embree reads the caller's index buffer in place (rtcSetSharedGeometryBuffer, as its
    // documentation recommends to save memory), which must then outlive the peer; the vertices
    // are always copied, since a shared vertex buffer must be readable 4 bytes past its end.
    EmbreePeer(const float* vertices, std::size_t n_vertices, const uint32_t* faces, std::size_t n_faces,
               bool robust, bool compact, RTCBuildQuality quality, int build_threads,
               const std::string& device_config, bool share_faces = false);
    ~EmbreePeer();
    EmbreePeer(const EmbreePeer&) = delete;
    EmbreePeer& operator=(const EmbreePeer&) = delete;

    // Wall time (steady_clock) of the parallel trace, packing rays into and hits out of Embree's
    // structures included: what a renderer that keeps its rays in arrays pays.
    double intersect(const RayArrays& rays, const HitArrays& hits, const TraceOptions& opt) const;
    double occluded(const RayArrays& rays, uint8_t* occluded, const TraceOptions& opt) const;

    double build_seconds() const { return build_seconds_; }        // rtcCommitScene alone
    int64_t memory_bytes() const { return memory_after_build_; }   // Embree's own count: geometry + BVH
    int64_t peak_memory_bytes() const { return memory_peak_; }     // including the build's temporaries
    int64_t shared_bytes() const { return shared_bytes_; }         // the caller's buffers Embree reads
    std::size_t n_triangles() const { return n_faces_; }

    static bool memory_monitor(void* self, ssize_t bytes, bool post);
    static void on_error(void* self, RTCError code, const char* message);

private:
    void check(const char* what) const;
    template <typename Query, typename Read>
    double run_packets(const RayArrays& rays, const TraceOptions& opt, const char* what, Query query,
                       Read read) const;

    RTCDevice device_ = nullptr;
    RTCScene scene_ = nullptr;
    std::size_t n_faces_ = 0;
    double build_seconds_ = 0;
    std::atomic<int64_t> memory_{0};
    std::atomic<int64_t> memory_max_{0};
    int64_t memory_after_build_ = 0;
    int64_t memory_peak_ = 0;
    int64_t shared_bytes_ = 0;
    mutable std::mutex error_mutex_;
    mutable std::string last_error_;
};

// Embree's version and its verbose start-up report (CPU, ISA selected, tasking system), as text,
// for a device made with the given configuration string.
std::string embree_device_report(const std::string& device_config);
int embree_version();

}  // namespace gridbench

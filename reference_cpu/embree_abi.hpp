// The few declarations of Embree 4's C API that the speed peer uses, written from Embree's API
// documentation so that the peer links against the libembree4 shipped inside the embreex wheel
// (which ships no headers). Only what is declared here is called; every enum value and struct
// layout below is the documented one of Embree 4.x.
//
// Two layout details depend on how libembree4 was configured (RTC_MAX_INSTANCE_LEVEL_COUNT, and
// whether instance arrays add instPrimID to the hit): both only append fields after geomID. The
// peer therefore never relies on the size of a hit: each ray-hit block it hands to Embree is
// followed by `kHitSlack` spare words per lane (see embree_peer.cpp), and the argument structs
// end in zeroed spare words for fields that later 4.x versions append (minWidthDistanceFactor).
#pragma once

#include <cstddef>
#include <cstdint>
#include <sys/types.h>

extern "C" {

typedef struct RTCDeviceTy* RTCDevice;
typedef struct RTCSceneTy* RTCScene;
typedef struct RTCGeometryTy* RTCGeometry;

enum RTCError {
    RTC_ERROR_NONE = 0,
    RTC_ERROR_UNKNOWN = 1,
    RTC_ERROR_INVALID_ARGUMENT = 2,
    RTC_ERROR_INVALID_OPERATION = 3,
    RTC_ERROR_OUT_OF_MEMORY = 4,
    RTC_ERROR_UNSUPPORTED_CPU = 5,
    RTC_ERROR_CANCELLED = 6,
};

enum RTCDeviceProperty {
    RTC_DEVICE_PROPERTY_VERSION = 0,
    RTC_DEVICE_PROPERTY_NATIVE_RAY4_SUPPORTED = 32,
    RTC_DEVICE_PROPERTY_NATIVE_RAY8_SUPPORTED = 33,
    RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED = 34,
    RTC_DEVICE_PROPERTY_TASKING_SYSTEM = 128,
};

enum RTCGeometryType { RTC_GEOMETRY_TYPE_TRIANGLE = 0 };
enum RTCBufferType { RTC_BUFFER_TYPE_INDEX = 0, RTC_BUFFER_TYPE_VERTEX = 1 };
enum RTCFormat { RTC_FORMAT_UINT3 = 0x5003, RTC_FORMAT_FLOAT3 = 0x9003 };
enum RTCBuildQuality { RTC_BUILD_QUALITY_LOW = 0, RTC_BUILD_QUALITY_MEDIUM = 1, RTC_BUILD_QUALITY_HIGH = 2 };
enum RTCSceneFlags { RTC_SCENE_FLAG_NONE = 0, RTC_SCENE_FLAG_COMPACT = 1 << 1, RTC_SCENE_FLAG_ROBUST = 1 << 2 };
enum RTCRayQueryFlags { RTC_RAY_QUERY_FLAG_INCOHERENT = 0, RTC_RAY_QUERY_FLAG_COHERENT = 1 << 16 };
enum RTCFeatureFlags : uint32_t { RTC_FEATURE_FLAG_ALL = 0xffffffffu };

#define RTC_INVALID_GEOMETRY_ID (static_cast<unsigned int>(-1))

// RTCIntersectArguments / RTCOccludedArguments: flags, feature mask, context, filter and user
// callback pointers (all null here: Embree then uses its default context), then spare zeroed words.
struct RTCQueryArguments {
    RTCRayQueryFlags flags;
    RTCFeatureFlags feature_mask;
    void* context;
    void* filter;
    void* user_callback;
    float spare[8];
};

// The ray part of RTCRayHit and of RTCRayHitN/RTCRayN (structure of arrays, N lanes each).
struct alignas(16) RTCRay {
    float org_x, org_y, org_z, tnear;
    float dir_x, dir_y, dir_z, time;
    float tfar;
    unsigned int mask, id, flags;
};

// The hit fields the peer reads; Embree may write instID (and instPrimID) after geomID.
struct alignas(16) RTCHitHead {
    float Ng_x, Ng_y, Ng_z, u, v;
    unsigned int primID, geomID;
};

typedef void (*RTCErrorFunction)(void* userPtr, RTCError code, const char* str);
typedef bool (*RTCMemoryMonitorFunction)(void* ptr, ssize_t bytes, bool post);

RTCDevice rtcNewDevice(const char* config);
void rtcReleaseDevice(RTCDevice device);
ssize_t rtcGetDeviceProperty(RTCDevice device, RTCDeviceProperty prop);
RTCError rtcGetDeviceError(RTCDevice device);
void rtcSetDeviceErrorFunction(RTCDevice device, RTCErrorFunction error, void* userPtr);
void rtcSetDeviceMemoryMonitorFunction(RTCDevice device, RTCMemoryMonitorFunction monitor, void* userPtr);

RTCScene rtcNewScene(RTCDevice device);
void rtcReleaseScene(RTCScene scene);
void rtcSetSceneFlags(RTCScene scene, RTCSceneFlags flags);
void rtcSetSceneBuildQuality(RTCScene scene, RTCBuildQuality quality);
unsigned int rtcAttachGeometry(RTCScene scene, RTCGeometry geometry);
void rtcCommitScene(RTCScene scene);

RTCGeometry rtcNewGeometry(RTCDevice device, RTCGeometryType type);
void rtcReleaseGeometry(RTCGeometry geometry);
void* rtcSetNewGeometryBuffer(RTCGeometry geometry, RTCBufferType type, unsigned int slot, RTCFormat format,
                              size_t byteStride, size_t itemCount);
void rtcSetSharedGeometryBuffer(RTCGeometry geometry, RTCBufferType type, unsigned int slot, RTCFormat format,
                                const void* ptr, size_t byteOffset, size_t byteStride, size_t itemCount);
void rtcSetGeometryBuildQuality(RTCGeometry geometry, RTCBuildQuality quality);
void rtcCommitGeometry(RTCGeometry geometry);

// The ray-hit arguments are opaque here: the peer lays them out itself (embree_peer.cpp).
void rtcIntersect1(RTCScene scene, void* rayhit, RTCQueryArguments* args);
void rtcIntersect4(const int* valid, RTCScene scene, void* rayhit, RTCQueryArguments* args);
void rtcIntersect8(const int* valid, RTCScene scene, void* rayhit, RTCQueryArguments* args);
void rtcIntersect16(const int* valid, RTCScene scene, void* rayhit, RTCQueryArguments* args);
void rtcOccluded1(RTCScene scene, void* ray, RTCQueryArguments* args);
void rtcOccluded4(const int* valid, RTCScene scene, void* ray, RTCQueryArguments* args);
void rtcOccluded8(const int* valid, RTCScene scene, void* ray, RTCQueryArguments* args);
void rtcOccluded16(const int* valid, RTCScene scene, void* ray, RTCQueryArguments* args);
}

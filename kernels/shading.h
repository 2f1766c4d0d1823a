/* Secondary rays: the any-hit walk trace_occlusion and the shadow and AO ray generators, beside
 * shade_diffuse (shade.h). Only the declared effects are compiled in (EFFECT_SHADOWS, EFFECT_AO
 * with AO_SAMPLES), so a program without them has none of their code. Every secondary ray is
 * traced by the one-ray walk, whatever walk the primary rays use. */
#ifndef GRIDBENCH_SHADING_H
#define GRIDBENCH_SHADING_H
#include "shade.h"
#include "trace_grid.h"
#include "trace_math.h"
#include "walk.h"

#if defined(EFFECT_SHADOWS) || defined(EFFECT_AO)
__kernel void trace_occlusion(__global const float *restrict org, __global const float *restrict dir,
                              __global const float *restrict tmin, __global const float *restrict tmax,
                              uint n, GRID_ARGS, __global uchar *restrict occluded,
                              __global uint *restrict counters) {
    uint i = get_global_id(0);
    if (i >= n)
        return;
    float t, u, v;
    uint cells, tests;
    int prim = tr_walk(org[3 * i], org[3 * i + 1], org[3 * i + 2], dir[3 * i], dir[3 * i + 1],
                       dir[3 * i + 2], tmin[i], tmax[i], gp, mx, my, mz, g0, g1, g2, L, tris, mb, rb,
                       true, &t, &u, &v, &cells, &tests);
    occluded[i] = prim >= 0 ? 1 : 0;
    counters[2 * i] = cells;
    counters[2 * i + 1] = tests;
}

/* Secondary ray origin: the hit point moved off the surface along the facing normal by `offset`
 * (a fixed fraction of the scene diagonal, set by the host). Misses get an empty t range and zero
 * origin and direction. */
inline bool tr_hit_frame(__global const float *org, __global const float *dir,
                         __global const float *hit_t, __global const int *hit_prim,
                         __global const float *tris, uint i,
                         float offset, float *p, float *nrm) {
    int prim = hit_prim[i];
    if (prim < 0) { /* defined values, so that a miss's rays are the same on every run */
        p[0] = p[1] = p[2] = 0.0f;
        nrm[0] = nrm[1] = 0.0f;
        nrm[2] = 1.0f;
        return false;
    }
    float dx = dir[3 * i], dy = dir[3 * i + 1], dz = dir[3 * i + 2], t = hit_t[i];
    tr_facing_normal(tris, prim, dx, dy, dz, &nrm[0], &nrm[1], &nrm[2]);
    p[0] = org[3 * i] + t * dx + offset * nrm[0];
    p[1] = org[3 * i + 1] + t * dy + offset * nrm[1];
    p[2] = org[3 * i + 2] + t * dz + offset * nrm[2];
    return true;
}
#endif

#if defined(EFFECT_SHADOWS)
/* One shadow ray per primary ray towards the point light; direction unnormalised, t in [0, 1). */
__kernel void make_shadow_rays(__global const float *restrict org, __global const float *restrict dir,
                               __global const float *restrict hit_t, __global const int *restrict hit_prim,
                               __global const float *restrict tris,
                               uint n, float lx, float ly, float lz, float offset,
                               __global float *restrict sorg, __global float *restrict sdir,
                               __global float *restrict stmin, __global float *restrict stmax) {
    uint i = get_global_id(0);
    if (i >= n)
        return;
    float p[3], nrm[3];
    bool hit = tr_hit_frame(org, dir, hit_t, hit_prim, tris, i, offset, p, nrm);
    sorg[3 * i] = hit ? p[0] : 0.0f;
    sorg[3 * i + 1] = hit ? p[1] : 0.0f;
    sorg[3 * i + 2] = hit ? p[2] : 0.0f;
    sdir[3 * i] = hit ? lx - p[0] : 0.0f;
    sdir[3 * i + 1] = hit ? ly - p[1] : 0.0f;
    sdir[3 * i + 2] = hit ? lz - p[2] : 0.0f;
    stmin[i] = 0.0f;
    stmax[i] = hit ? 0.9999f : -1.0f;
}
#endif

#if defined(EFFECT_AO)
#ifndef AO_SAMPLES
#error "EFFECT_AO needs AO_SAMPLES"
#endif
inline uint tr_hash(uint x) {
    x ^= x >> 16;
    x *= 0x7feb352du;
    x ^= x >> 15;
    x *= 0x846ca68bu;
    x ^= x >> 16;
    return x;
}

/* AO_SAMPLES cosine-weighted rays per primary ray in the hemisphere of the facing normal,
 * t in [0, radius); ray i * AO_SAMPLES + k. Deterministic (hash of the ray and sample index). */
__kernel void make_ao_rays(__global const float *restrict org, __global const float *restrict dir,
                           __global const float *restrict hit_t, __global const int *restrict hit_prim,
                           __global const float *restrict tris,
                           uint n, float radius, float offset, uint seed,
                           __global float *restrict aorg, __global float *restrict adir,
                           __global float *restrict atmin, __global float *restrict atmax) {
    uint i = get_global_id(0);
    if (i >= n)
        return;
    float p[3], nrm[3];
    bool hit = tr_hit_frame(org, dir, hit_t, hit_prim, tris, i, offset, p, nrm);
    /* Orthonormal basis (Frisvad / Duff et al.) around the normal. */
    float sign = nrm[2] >= 0.0f ? 1.0f : -1.0f;
    float a = -1.0f / (sign + nrm[2]);
    float b = nrm[0] * nrm[1] * a;
    float t1x = 1.0f + sign * nrm[0] * nrm[0] * a, t1y = sign * b, t1z = -sign * nrm[0];
    float t2x = b, t2y = sign + nrm[1] * nrm[1] * a, t2z = -nrm[1];
    for (uint k = 0; k < AO_SAMPLES; k++) {
        uint j = i * AO_SAMPLES + k;
        uint h1 = tr_hash(j ^ seed), h2 = tr_hash(h1 + 0x9e3779b9u);
        float r1 = (float)(h1 >> 8) * (1.0f / 16777216.0f), r2 = (float)(h2 >> 8) * (1.0f / 16777216.0f);
        float r = sqrt(r1), phi = 6.2831853f * r2;
        float x = r * cos(phi), y = r * sin(phi), z = sqrt(tr_max(0.0f, 1.0f - r1));
        aorg[3 * j] = hit ? p[0] : 0.0f;
        aorg[3 * j + 1] = hit ? p[1] : 0.0f;
        aorg[3 * j + 2] = hit ? p[2] : 0.0f;
        adir[3 * j] = hit ? x * t1x + y * t2x + z * nrm[0] : 0.0f;
        adir[3 * j + 1] = hit ? x * t1y + y * t2y + z * nrm[1] : 0.0f;
        adir[3 * j + 2] = hit ? x * t1z + y * t2z + z * nrm[2] : 0.0f;
        atmin[j] = 0.0f;
        atmax[j] = hit ? radius : -1.0f;
    }
}
#endif

#endif

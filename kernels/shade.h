/* Shading of the primary hits: shade_diffuse (the paper's diffuse shading, with the declared
 * effects' shadow and AO terms) and the facing normal that it and the secondary rays' generators
 * (shading.h) take. It reads the hit records only, so every walk's program has it, the two-level
 * grid's included. */
#ifndef GRIDBENCH_SHADE_H
#define GRIDBENCH_SHADE_H
#include "trace_grid.h"
#include "trace_math.h"

/* Unit geometric normal of triangle prim, turned to face against the ray direction. */
inline void tr_facing_normal(__global const float *tris, int prim, float dx, float dy, float dz,
                             float *nx, float *ny, float *nz) {
    float4 a, b, c;
    tr_corners(tris, (uint)prim, &a, &b, &c);
    float ax = a.x, ay = a.y, az = a.z;
    float e1x = b.x - ax, e1y = b.y - ay, e1z = b.z - az;
    float e2x = c.x - ax, e2y = c.y - ay, e2z = c.z - az;
    float x = e1y * e2z - e1z * e2y, y = e1z * e2x - e1x * e2z, z = e1x * e2y - e1y * e2x;
    float len2 = x * x + y * y + z * z;
    float s = len2 > 0.0f ? rsqrt(len2) : 0.0f;
    if (x * dx + y * dy + z * dz > 0.0f)
        s = -s;
    *nx = x * s;
    *ny = y * s;
    *nz = z * s;
}

/* Diffuse shading as in the paper: albedo * (ambient + (1 - ambient) * max(0, n . l)) with the
 * geometric normal facing the viewer and a point light; declared effects multiply in shadow
 * visibility (direct term) and the unoccluded AO fraction (ambient term). RGBA8, gamma 2. */
__kernel void shade_diffuse(__global const float *restrict org, __global const float *restrict dir,
                            __global const float *restrict hit_t, __global const int *restrict hit_prim,
                            __global const float *restrict tris,
                            uint n, float lx, float ly, float lz, float ambient,
#if defined(EFFECT_SHADOWS)
                            __global const uchar *restrict shadowed,
#endif
#if defined(EFFECT_AO)
                            __global const uchar *restrict ao_occluded,
#endif
                            __global uchar4 *restrict rgba) {
    uint i = get_global_id(0);
    if (i >= n)
        return;
    int prim = hit_prim[i];
    if (prim < 0) {
        rgba[i] = (uchar4)(40, 44, 56, 255);
        return;
    }
    float dx = dir[3 * i], dy = dir[3 * i + 1], dz = dir[3 * i + 2], t = hit_t[i];
    float nx, ny, nz;
    tr_facing_normal(tris, prim, dx, dy, dz, &nx, &ny, &nz);
    float px = org[3 * i] + t * dx, py = org[3 * i + 1] + t * dy, pz = org[3 * i + 2] + t * dz;
    float wx = lx - px, wy = ly - py, wz = lz - pz;
    float w2 = wx * wx + wy * wy + wz * wz;
    float cosl = w2 > 0.0f ? (nx * wx + ny * wy + nz * wz) * rsqrt(w2) : 1.0f;
    float direct = (1.0f - ambient) * tr_max(cosl, 0.0f);
    float amb = ambient;
#if defined(EFFECT_SHADOWS)
    direct = shadowed[i] ? 0.0f : direct;
#endif
#if defined(EFFECT_AO)
    uint occ = 0;
    for (uint k = 0; k < AO_SAMPLES; k++)
        occ += ao_occluded[i * AO_SAMPLES + k];
    float open = 1.0f - (float)occ / (float)AO_SAMPLES;
    amb = ambient * (0.25f + 0.75f * open) * 2.0f;
    direct *= 0.5f + 0.5f * open;
#endif
    float c = tr_min(0.85f * (amb + direct), 1.0f);
    float g = sqrt(c);
    uchar r = (uchar)(255.0f * g + 0.5f), gg = (uchar)(250.0f * g + 0.5f), bb = (uchar)(238.0f * g + 0.5f);
    rgba[i] = (uchar4)(r, gg, bb, 255);
}

#endif

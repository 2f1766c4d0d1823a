/* The tracer's program (harness/trace/tracer.py compiles it with the defines of trace_defines):
 * trace_closest, and the kernels of the compiled options. Each concept is a header of its own and
 * this file only picks which of them the defines need, so a program holds no code it cannot run:
 *   trace_closest  walk.h (packet 1) | packet_dda.h (TR_PACKET=8, dda or robust) |
 *                  slices.h (TRAVERSAL_SLICES, TR_PACKET=8 or 16) | walk_two_level.h (LAYOUT_TWO_LEVEL,
 *                  packet 1) | packet_two_level.h (LAYOUT_TWO_LEVEL with TR_PACKET=8, dda or robust) |
 *                  slices_two_level.h (LAYOUT_TWO_LEVEL with TRAVERSAL_SLICES, TR_PACKET=8 or 16)
 *   block_bits     skip.h (TR_SKIP)          ref_boxes, ref_bins   ref_boxes.h (TR_REFBOX, TR_REFBINS)
 *   trace_occlusion, make_shadow_rays, make_ao_rays   shading.h (EFFECT_* as declared)
 *   shade_diffuse  shade.h (every program)
 * Below them: dda.h (a ray's entry and step), intersect.h and intersect_lanes.h (the tests),
 * lanes.h (packet lanes), dda_lanes.h (the DDA packets' lane state and shared steps),
 * trace_grid.h (the layouts' cell lookup), trace_math.h, grid_params.h.
 * Every walk keeps the same rules: cells in t order, triangles tested from the ray's point at the
 * cell entry, the least (t, id) wins, the walk ends only when the best hit lies in the current
 * cell; so hits equal bit for bit wherever a walk claims it (docs/ARCHITECTURE.md, section 3). */
/* The packets' 16-lane vectors pass between this program's functions: compiled without AVX-512,
 * clang warns on each that its calling convention differs from AVX-512 code's, which nothing here
 * calls (a program is one module), and PoCL prints the count of those warnings at each build. */
#if defined(__clang__)
#pragma clang diagnostic ignored "-Wpsabi"
#endif
#if defined(LAYOUT_TWO_LEVEL) && defined(TRAVERSAL_SLICES)
#include "shade.h"
#include "slices_two_level.h" /* the slice walk, no effects, user skipping or boxes */
#elif defined(LAYOUT_TWO_LEVEL) && defined(TR_PACKET)
#include "shade.h"
#include "packet_two_level.h" /* the DDA packet, no effects, skipping or boxes */
#elif defined(LAYOUT_TWO_LEVEL)
#include "shade.h"
#include "walk_two_level.h" /* one ray per work-item, no effects, skipping or boxes */
#else
#include "shading.h"
#include "skip.h"
#include "walk.h"
#endif

#if defined(LAYOUT_TWO_LEVEL)
#elif defined(TRAVERSAL_SLICES)
#include "slices.h"
#elif defined(TR_PACKET)
#include "packet_dda.h"
#else
/* One ray per work-item. */
__kernel void trace_closest(__global const float *restrict org, __global const float *restrict dir,
                            __global const float *restrict tmin, __global const float *restrict tmax,
                            uint n, GRID_ARGS, __global float *restrict hit_t,
                            __global int *restrict hit_prim, __global float *restrict hit_u,
                            __global float *restrict hit_v, __global uint *restrict counters) {
    uint i = get_global_id(0);
    if (i < n)
        tr_trace_one(i, org, dir, tmin, tmax, gp, mx, my, mz, g0, g1, g2, L, tris, mb, rb, hit_t, hit_prim,
                     hit_u, hit_v, counters);
}
#endif

#if defined(TR_REFBOX) || defined(TR_REFBINS)
#include "ref_boxes.h"
#endif

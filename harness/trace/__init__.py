"""Ray tracing through the grids on OpenCL (kernels/trace.cl), shading, images and the Embree peer.

- `rays`: ray buffers as data (camera rays in 16x16 tile order, rays.npz in, hits.npz out).
- `tracer`: `GridTracer` uploads a mesh and one grid layout and traces ray buffers (closest hit
  with counters, or any hit for secondary rays); layout, intersection and traversal are defines.
- `shading`: per-scene effects (diffuse, shadows, ao) compiled in only when declared; `render`.
- `images`: 8-bit PNG and float EXR (depth, triangle id) through OpenImageIO, written atomically.
- `commands`: `python -m harness render` and `python -m harness trace`.
- `benchmark`: frame rates per layout beside Embree on 1 and 2 threads (not a test).
"""

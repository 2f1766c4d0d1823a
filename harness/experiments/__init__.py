"""Experiments: the measurements of a run, and the tidy rows they write.

A run measures each scene once and every artefact is a view of those rows, so table 1, table 2
and figures 3 and 4 never disagree about a build they share. Measurements (one module each):

experiment "build" (harness.experiments.builds), per scene:
    variant <layout>    stage_<stage>_s (s, repeat i), build_total_s (s, repeat i)
                        bytes_<component>, bytes_total (B)  component: bits, offsets, cells, references
                        (layout: compressed, uncompressed, compact, and the variant rank: D as bits,
                        R as offsets, C as cells; its stages have no fill_offsets)
    variant compressed  triangles, vertices, cells, rows, mx, my, mz, non_empty, nh, capacity,
                        references (count), references_per_triangle (ratio)
    variant scene       bytes_triangles, bytes_vertices, [bytes_normals], bytes_total (B)
    variant cpp         fill_offsets_s (s, repeat i): the single-threaded C++ FILLOFFSETS
    variant compressed_decreasing (or _increasing, whichever the config did not build)
                        stage_fill_offsets_s (s, repeat i), nh (count), bytes_total (B): the
                        other row order on the same D
experiment "render" (harness.experiments.frames), per scene:
    variant <layout>    (each of render.layouts, rank included where configured)
                        frame_s (s, repeat i), rays (count), cells_per_ray (every level),
                        leaf_cells_per_ray (of them, a two-level grid's sub-grid cells),
                        entries_per_ray (read from L), loaded_per_ray (triangles read),
                        tris_per_ray (triangles tested; all means per ray, kernels/hit_record.h),
                        agreement (share of rays whose hit/miss and triangle equal Embree's),
                        max_t_diff_rel (largest |t - t_embree| / scene diagonal where ids differ),
                        peer_trace_s (s, repeat i: the fastest Embree mode traced right after frame i),
                        peer_ratio (ratio, repeat i: peer_trace_s / trace_s, above 1 = ours faster),
                        bytes_device_<component> (B: each buffer the tracer holds on the device,
                        GridTracer.footprint: triangles, grid_params, the layout's arrays, L,
                        block_bits, ref_boxes), bytes_device_total (B), bytes_device_per_triangle;
                        with run lists (<variant>+runs) L is the run words, the list starts count
                        words, and sort_lists_s, count_runs_s, scan_runs_s, write_runs_s (s) time
                        their device stages
    variant embree-<mode> (each of render.embree_modes and the coherent fast 4, 8 and 16-ray packets of
                        each BVH they build: the C++ Embree peer, harness.trace.peer.measured_modes)
                        frame_s = trace_s (s, repeat i: C++ wall time), bvh_build_s (s),
                        bytes_total (B: Embree's own count of geometry + BVH)
experiment "figure5" (harness.experiments.sweep), scene "<name>@<scale>":
    variant opencl|cpp  fill_offsets_s (s, repeat i)
    variant grid        triangles, mx, rows, non_empty, nh (count)
experiment "accuracy" (harness.experiments.accuracy), per scene; variant <intersect>-<traversal>-<overlap>
    (mt|watertight|mt64, dda|robust, bbox|exact) or embree-robust|embree-fast:
                        frame_s (s, repeat i: device trace time of accuracy.size² primary rays; Embree:
                        C++ wall time), rays (count), references (count), bytes_total (B: the grid; Embree:
                        its own count), differ_share (share of rays whose hit/miss or triangle
                        differs from the float64 reference mt64-robust-exact), hit_miss_differ,
                        prim_differ (count), t_rel_max, t_rel_mean (ratio |t - t_ref| / t_ref over rays
                        both hit); Embree's rows also packet (count: the native width it traced at);
                        crack test rows (scene = a closed mesh of accuracy.crack_scenes,
                        written with the first scene's part): crack_rays (count),
                        crack_miss_all|vertex|edge|near (share of crack rays that miss)
experiment "figure1": the frame file files/figure1_<scene>.png; rows variant compressed|uncompressed
    bytes_total (B) of the pictured grid.
"""

"""Experiments: the measurements of a run, and the tidy rows they write.

A run measures each scene once and every artefact is a view of those rows, so table 1, table 2
and figures 3 and 4 never disagree about a build they share. Measurements (one module each):

experiment "build" (harness.experiments.builds), per scene:
    variant <layout>    stage_<stage>_s (s, repeat i), build_total_s (s, repeat i)
                        bytes_<component>, bytes_total (B)  component: bits, offsets, cells, references
    variant compressed  triangles, vertices, cells, rows, mx, my, mz, non_empty, nh, capacity,
                        references (count), references_per_triangle (ratio)
    variant scene       bytes_triangles, bytes_vertices, [bytes_normals], bytes_total (B)
    variant cpp         fill_offsets_s (s, repeat i): the single-threaded C++ FILLOFFSETS
experiment "render" (harness.experiments.frames), per scene:
    variant <layout>    frame_s (s, repeat i), rays (count), cells_per_ray, tris_per_ray (mean),
                        agreement (share of rays whose hit/miss and triangle equal Embree's),
                        max_t_diff_rel (largest |t - t_embree| / scene diagonal where ids differ)
    variant embree_<n>t frame_s (s, repeat i) for n = 1, 2 threads
    variant embree      bvh_build_s (s, repeat i), bytes_total (B, measured)
experiment "figure5" (harness.experiments.sweep), scene "<name>@<scale>":
    variant opencl|cpp  fill_offsets_s (s, repeat i)
    variant grid        triangles, mx, rows, non_empty, nh (count)
experiment "figure1": the frame file files/figure1_<scene>.png; rows variant compressed|uncompressed
    bytes_total (B) of the pictured grid.
"""

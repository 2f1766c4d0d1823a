/* Inclusive prefix sum over uint counts, in three launches that each have their own timing
 * event (pyopencl's library scan cannot be profiled per launch; it serves as a test oracle).
 * Work-item i owns the chunk [i * chunk, (i + 1) * chunk): chunks read sequentially, which is
 * what a CPU device wants. Partial sums are 64-bit so that a total above 2^32 - 1 (more
 * references than uint32 L indices can address) is detected instead of wrapping. */
#ifndef GRIDBENCH_SCAN_H
#define GRIDBENCH_SCAN_H

__kernel void scan_reduce_chunks(__global const uint *data, ulong n, ulong chunk, uint parts,
                                 __global ulong *partial) {
    uint i = get_global_id(0);
    if (i >= parts)
        return;
    ulong begin = (ulong)i * chunk, end = min(begin + chunk, n);
    ulong s = 0;
    for (ulong k = begin; k < end; ++k)
        s += data[k];
    partial[i] = s;
}

/* One work-item: exclusive scan of the partial sums; partial[parts] receives the total. */
__kernel void scan_partials(__global ulong *partial, uint parts) {
    if (get_global_id(0) != 0)
        return;
    ulong run = 0;
    for (uint i = 0; i < parts; ++i) {
        ulong v = partial[i];
        partial[i] = run;
        run += v;
    }
    partial[parts] = run;
}

__kernel void scan_apply_chunks(__global uint *data, ulong n, ulong chunk, uint parts,
                                __global const ulong *partial) {
    uint i = get_global_id(0);
    if (i >= parts)
        return;
    ulong begin = (ulong)i * chunk, end = min(begin + chunk, n);
    ulong run = partial[i];
    for (ulong k = begin; k < end; ++k) {
        run += data[k];
        data[k] = (uint)run;
    }
}
#endif

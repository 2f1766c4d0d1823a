/* The two blocks of 12 floats the host passes as `gp`, named apart so that one GP_* name means one
 * offset everywhere. The build (harness/grids/build.py grid_params) passes lo, inv_cell, cell, eps;
 * the tracer (harness/trace/tracer.py grid_params) passes lo, hi, inv_cell, cell. Each is the layout
 * its own kernels read: the build needs eps for its conservative overlap test, the walk needs hi
 * for the ray-box clip. Shared by both sides, so a header of its own. */
#ifndef GRIDBENCH_GRID_PARAMS_H
#define GRIDBENCH_GRID_PARAMS_H

#define GP_BUILD_LO 0
#define GP_BUILD_INV 3
#define GP_BUILD_CELL 6
#define GP_BUILD_EPS 9

#define GP_TRACE_LO 0
#define GP_TRACE_HI 3
#define GP_TRACE_INV 6
#define GP_TRACE_CELL 9

#define GP_FLOATS 12

#endif

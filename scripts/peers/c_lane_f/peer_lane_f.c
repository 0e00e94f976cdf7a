/* The C peer with pdesync's per-instance source (kernel_lane_f.h), for float and double at
 * W = 32 and 64 lanes. Exported: int sim_lane_f_<f32|f64>_w<W>(...).
 * Build: ./build.sh (the C peer's flags: gcc -O3 -march=native -fopenmp -ffast-math). */
#include <math.h>
#include <stdlib.h>
#include <stddef.h>
#include <omp.h>

#define T float
#define TABS fabsf
#define W 32
#define FN(x) x##_lane_f_f32_w32
#include "kernel_lane_f.h"
#undef W
#undef FN
#define W 64
#define FN(x) x##_lane_f_f32_w64
#include "kernel_lane_f.h"
#undef W
#undef FN
#undef T
#undef TABS

#define T double
#define TABS fabs
#define W 32
#define FN(x) x##_lane_f_f64_w32
#include "kernel_lane_f.h"
#undef W
#undef FN
#define W 64
#define FN(x) x##_lane_f_f64_w64
#include "kernel_lane_f.h"
#undef W
#undef FN
#undef T
#undef TABS

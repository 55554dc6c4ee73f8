// The lock-step kernel's copies, one per instruction set, chosen at run time (RunKernel): no
// function of another set is ever called on a CPU without it. Each entry point inlines the loop
// (lockstep_kernel.inc, through lockstep_region.inc) and the laws' bodies, and compiles them for
// its own set.
//
// This file is compiled with -ffp-contract=off (CMakeLists.txt): a fused multiply-add would round
// once where the scalar path rounds twice; tests/lockstep_test.cc compares every lane with the
// scalar path bit for bit on every instruction set.
#include <array>
#include <cfloat>
#include <cmath>
#include <cstring>
#include <limits>
#include <span>

#include "bstune/control/backstepping_controller.h"
#include "bstune/sim/rk4.h"
#include "control/backstepping_step.h"
#include "control/baseline_step.h"
#include "control/lateral_kalman_body.h"
#include "lockstep_batch.h"
#include "sim/metrics_body.h"
#include "sim/plant_rhs.h"
#include "sim/sample_clock.h"
#include "sim/sensor_noise.h"
#include "vehicle/lateral_truth.h"
#include "vehicle/sensor_halves.h"

namespace bstune::tune_internal {

namespace {

using namespace bstune::control_internal;
using namespace bstune::sim_internal;
using namespace bstune::vehicle_internal;

// Each instruction set's region: the lane operations, the laws' bodies and the loop, compiled for
// that set from the start (BSTUNE_ISA_TARGET: the entry point's target attribute).
namespace isa_sse2 {
#define BSTUNE_ISA_TARGET
#include "lockstep_region.inc"
#undef BSTUNE_ISA_TARGET
}  // namespace isa_sse2
#if defined(__x86_64__)
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC push_options
#pragma GCC target("avx2")
#endif
namespace isa_avx2 {
#define BSTUNE_ISA_TARGET __attribute__((target("avx2")))
#include "lockstep_region.inc"
#undef BSTUNE_ISA_TARGET
}  // namespace isa_avx2
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC pop_options
#pragma GCC push_options
#pragma GCC target("avx512f")
#endif
namespace isa_avx512 {
#define BSTUNE_ISA_TARGET __attribute__((target("avx512f")))
#include "lockstep_region.inc"
#undef BSTUNE_ISA_TARGET
}  // namespace isa_avx512
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC pop_options
#endif
#endif

}  // namespace

template <int N, int R, int NW>
void RunKernel(Isa isa, const Batch<N, R, NW>& b, std::span<RunResult> all) {
  switch (isa) {
#if defined(__x86_64__)
    case Isa::kAvx512:
      isa_avx512::Kernel<N, R, NW>(b, all);
      break;
    case Isa::kAvx2:
      isa_avx2::Kernel<N, R, NW>(b, all);
      break;
#endif
    default:
      isa_sse2::Kernel<N, R, NW>(b, all);
  }
}

// The shapes built (lockstep.cc's kShapeDims).
template void RunKernel<4, 2, 2>(Isa, const Batch<4, 2, 2>&, std::span<RunResult>);
template void RunKernel<3, 1, 1>(Isa, const Batch<3, 1, 1>&, std::span<RunResult>);
template void RunKernel<2, 1, 0>(Isa, const Batch<2, 1, 0>&, std::span<RunResult>);

}  // namespace bstune::tune_internal

// The lock-step kernel (lockstep.h): Simulator::RunSampled, the linear coupled plant's inlined
// RK4 (plant.cc) or BrakingLateralPlant's (Rk4Integrate on its Derivative), the actuator's lag
// (rk4.h), BacksteppingController::Step, BaselineLaw::Step (baselines.cc) and the metrics the cost
// reads (metrics.cc), statement for statement, on kLockstepLanes lanes at once. A measurement model
// (the vehicle's sensors and their estimator) runs lane by lane: its own scalar code, called as
// RunSampled calls it.
//
// The kernel's body is lockstep_kernel.inc, compiled here once per instruction set (below).
//
// This file is compiled with -ffp-contract=off (CMakeLists.txt): a fused multiply-add would round
// once where the scalar path rounds twice. Each statement below names the scalar one it mirrors;
// a change to either side must be made to both (tests/lockstep_test.cc compares them bit for bit
// on every shipped job's first evaluation).
#include "bstune/tune/lockstep.h"

#include <algorithm>
#include <array>
#include <cfloat>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <vector>

#include "bstune/control/backstepping_controller.h"
#include "bstune/control/lateral_kalman_step.h"
#include "bstune/model/coupled_model_t.h"
#include "bstune/model/plants.h"
#include "bstune/sim/measurement.h"
#include "bstune/sim/plant.h"
#include "bstune/sim/rng.h"
#include "bstune/vehicle/sensors.h"

namespace bstune {

namespace {

#define BSTUNE_LANES inline __attribute__((always_inline))

const LinearCoupledFunctions* LinearFunctionsOf(const CoupledModel& model) {
  const auto* typed = dynamic_cast<const CoupledModelT<LinearCoupledFunctions>*>(&model);
  return typed ? &typed->functions() : nullptr;
}

const CoupledTruthPlant* CoupledPlantOf(const Simulator& sim) {
  return dynamic_cast<const CoupledTruthPlant*>(sim.scenario().plant.get());
}

const BrakingLateralPlant* BrakedPlantOf(const Simulator& sim) {
  return dynamic_cast<const BrakingLateralPlant*>(sim.scenario().plant.get());
}

// The shapes built: the lateral error model (83) (n = 4, r = 2, w = (δ, ψ̇_des)), and two small
// linear plants the tests use; each instruction set's kRuns has their kernels in this order.
struct ShapeDims {
  int n, r, num_w;
};
constexpr ShapeDims kShapeDims[] = {{4, 2, 2}, {3, 1, 1}, {2, 1, 0}};
int ShapeOf(const CoupledModel& m) {
  for (int i = 0; i < 3; ++i) {
    const ShapeDims& s = kShapeDims[i];
    if (s.n == m.n() && s.r == m.r() && s.num_w == m.num_w()) return i;
  }
  return -1;
}

enum class Isa { kSse2, kAvx2, kAvx512 };

std::vector<const char*> AvailableIsas() {
#if defined(__x86_64__)
  std::vector<const char*> isas = {"sse2"};
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx2")) isas.push_back("avx2");
  if (__builtin_cpu_supports("avx512f")) isas.push_back("avx512f");
  return isas;
#else
  return {"scalar"};
#endif
}

// One copy of the kernel per instruction set, chosen at run time (no function of another target
// is ever called on a CPU without it).
namespace isa_sse2 {
#define BSTUNE_ISA_NS isa_sse2
#define BSTUNE_ISA_TARGET
#include "bstune/control/lateral_kalman_step.inc"
#include "lockstep_kernel.inc"
#undef BSTUNE_ISA_TARGET
#undef BSTUNE_ISA_NS
}  // namespace isa_sse2
#if defined(__x86_64__)
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC push_options
#pragma GCC target("avx2")
#endif
namespace isa_avx2 {
#define BSTUNE_ISA_NS isa_avx2
#define BSTUNE_ISA_TARGET __attribute__((target("avx2")))
#include "bstune/control/lateral_kalman_step.inc"
#include "lockstep_kernel.inc"
#undef BSTUNE_ISA_TARGET
#undef BSTUNE_ISA_NS
}  // namespace isa_avx2
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC pop_options
#pragma GCC push_options
#pragma GCC target("avx512f")
#endif
namespace isa_avx512 {
#define BSTUNE_ISA_NS isa_avx512
#define BSTUNE_ISA_TARGET __attribute__((target("avx512f")))
#include "bstune/control/lateral_kalman_step.inc"
#include "lockstep_kernel.inc"
#undef BSTUNE_ISA_TARGET
#undef BSTUNE_ISA_NS
}  // namespace isa_avx512
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC pop_options
#endif
#endif
}  // namespace

std::span<const char* const> LockstepInstructionSets() {
  static const std::vector<const char*> isas = AvailableIsas();
  return isas;
}

const char* LockstepDefaultInstructionSet() {
  // AVX-512 where the CPU has it, else SSE2 (the AVX2 build, with half the registers for the
  // 8-lane vectors, measured no faster than SSE2: docs/performance.md).
  const std::span<const char* const> isas = LockstepInstructionSets();
  return std::string(isas.back()) == "avx512f" ? isas.back() : isas.front();
}

std::string LockstepUnsupported(const Simulator& sim) {
  const Scenario& sc = sim.scenario();
  if (sc.timing.mode != SimulationMode::kSampled) return "the continuous mode";
  if (!LinearFunctionsOf(*sc.model)) {
    return "the controller's model is not a linear coupled model (lateral_error or linear)";
  }
  if (sc.model_family) return "the controller's model follows the speed";
  const int n = sc.model->n(), r = sc.model->r(), num_w = sc.model->num_w();
  if (BrakedPlantOf(sim)) {  // the lateral error model (83) the brakes slow
    if (n != 4 || r != 2 || num_w != 2) {
      return "the plant and the controller's model differ in shape";
    }
  } else {
    const CoupledTruthPlant* plant = CoupledPlantOf(sim);
    if (!plant || !LinearFunctionsOf(plant->model())) {
      return "the plant is not a linear coupled model (lateral_error or linear)";
    }
    if (!plant->d1().empty() || !plant->d2().empty()) return "the plant has disturbances";
    if (plant->model().n() != n || plant->model().r() != r || plant->model().num_w() != num_w) {
      return "the plant and the controller's model differ in shape";
    }
  }
  if (ShapeOf(*sc.model) < 0) {
    return "no kernel for n = " + std::to_string(n) + ", r = " + std::to_string(r) + ", " +
           std::to_string(num_w) + " exogenous signals";
  }
  if (sc.measurement &&
      (sc.measurement->num_x() != sc.model->n() || sc.measurement->num_w() != sc.model->num_w())) {
    return "a sensor model of another shape than the controller's model";
  }
  if (sim.latency_steps() > 0) return "sensor latency";
  if (sc.actuator.rate_max < std::numeric_limits<double>::infinity()) {
    return "an actuator rate limit";
  }
  if (!sim.signal_table()) return "no signal table (the signals are evaluated as the run goes)";
  return "";
}

std::string LockstepUnsupported(const ControllerSpec& spec) {
  if (spec.kind == ControllerKind::kNone) return "no controller";
  if (!IsBackstepping(spec.kind)) return "";  // the LQR, the PID, the SMC
  if (!spec.gains.schedule.empty()) return "a gain schedule";
  if (spec.gains.s2d.kind == S2dSourceKind::kLevant) return "the levant s2d source";
  return "";
}

bool LockstepCompatible(const Simulator& a, const Simulator& b) {
  const Scenario& x = a.scenario();
  const Scenario& y = b.scenario();
  return x.model->n() == y.model->n() && x.model->r() == y.model->r() &&
         x.model->num_w() == y.model->num_w() &&
         x.timing.controller_period_s == y.timing.controller_period_s &&
         x.timing.plant_substeps == y.timing.plant_substeps && a.num_samples() == b.num_samples() &&
         a.sensor_every() == b.sensor_every() && x.controller_start_s == y.controller_start_s &&
         x.metrics.window_start_s == y.metrics.window_start_s &&
         x.metrics.window_end_s == y.metrics.window_end_s && a.signal_table() == b.signal_table() &&
         (x.measurement != nullptr) == (y.measurement != nullptr) &&
         (BrakedPlantOf(a) != nullptr) == (BrakedPlantOf(b) != nullptr);
}

void RunLockstep(std::span<const LockstepLane> lanes, const ControllerSpec& spec,
                 std::span<RunResult> results, const char* isa, LqrDesignCache* lqr_cache) {
  if (lanes.empty() || lanes.size() > static_cast<size_t>(kLockstepLanes) ||
      results.size() != lanes.size()) {
    throw std::invalid_argument("RunLockstep: 1 to 8 lanes, and a result for each");
  }
  if (const std::string why = LockstepUnsupported(spec); !why.empty()) {
    throw std::invalid_argument("RunLockstep: " + why);
  }
  for (size_t l = 0; l < lanes.size(); ++l) {
    const LockstepLane& lane = lanes[l];
    if (!lane.simulator) throw std::invalid_argument("RunLockstep: a lane without a simulator");
    if (const std::string why = LockstepUnsupported(*lane.simulator); !why.empty()) {
      throw std::invalid_argument("RunLockstep: " + why);
    }
    if (!LockstepCompatible(*lanes[0].simulator, *lane.simulator)) {
      throw std::invalid_argument("RunLockstep: lanes of different timing or shape");
    }
    const int c = lane.clean_lane;
    if (c >= 0 && (static_cast<size_t>(c) >= lanes.size() || lanes[static_cast<size_t>(c)].noise ||
                   lanes[static_cast<size_t>(c)].simulator != lane.simulator)) {
      throw std::invalid_argument(
          "RunLockstep: a clean lane must be a run of the same simulator without noise");
    }
  }
  Isa chosen = Isa::kSse2;
  const std::span<const char* const> isas = LockstepInstructionSets();
  const std::string want = isa ? isa : LockstepDefaultInstructionSet();
  bool known = false;
  for (const char* name : isas) known |= want == name;
  if (!known)
    throw std::invalid_argument("RunLockstep: instruction set " + want + " not available");
  if (want == "avx2") chosen = Isa::kAvx2;
  if (want == "avx512f") chosen = Isa::kAvx512;
  // Every lane has a shape with a kernel (LockstepUnsupported), the same (LockstepCompatible).
  const size_t shape = static_cast<size_t>(ShapeOf(*lanes[0].simulator->scenario().model));
  switch (chosen) {
#if defined(__x86_64__)
    case Isa::kAvx512:
      isa_avx512::kRuns[shape](lanes, spec, results, lqr_cache);
      break;
    case Isa::kAvx2:
      isa_avx2::kRuns[shape](lanes, spec, results, lqr_cache);
      break;
#endif
    default:
      isa_sse2::kRuns[shape](lanes, spec, results, lqr_cache);
  }
}

}  // namespace bstune

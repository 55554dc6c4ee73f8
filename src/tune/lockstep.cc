// The lock-step runs' interface (lockstep.h): which runs can be lanes, the instruction sets,
// and the set-up of a batch (SetUpBatch: each lane's constants gathered from its simulator);
// lockstep_kernel.cc runs it.
#include "bstune/tune/lockstep.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include "bstune/model/coupled_model_t.h"
#include "bstune/model/plants.h"
#include "bstune/sim/plant.h"
#include "bstune/sim/rk4.h"
#include "control/backstepping_step.h"
#include "control/baseline_step.h"
#include "lockstep_batch.h"

namespace bstune {

namespace tune_internal {

namespace {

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

}  // namespace

// Lane l of the batch from its run (an unused lane: lane 0's, `used` false).
template <int N, int R, int NW>
void SetUpLane(const LockstepLane& lane, bool used, const BacksteppingRatesT<double>& rates,
               double alpha_tau, const std::array<double, kMaxStates + 1>& lqr_k,
               const ControllerSpec& spec, int l, Batch<N, R, NW>* out) {
  Batch<N, R, NW>& b = *out;
  const size_t L = static_cast<size_t>(l);
  const Simulator& sim = *lane.simulator;
  const Scenario& sc = sim.scenario();
  b.used[l] = used ? -1 : 0;
  if (const BrakingLateralPlant* braked = BrakedPlantOf(sim)) {
    b.braked = true;
    const std::array<double, LateralCoefficients::kCount> ref = braked->reference().Values();
    for (int i = 0; i < LateralCoefficients::kCount; ++i)
      b.br_ref[i][l] = ref[static_cast<size_t>(i)];
    b.br_vx_ref[l] = braked->reference().vx;
    b.br_mass[l] = braked->mass_kg();
    b.vx0[l] = sc.x0[4];
  } else {
    const CoupledTruthPlant& plant = *CoupledPlantOf(sim);
    b.plant.Set(l, *LinearFunctionsOf(plant.model()), plant.model().a_coefficients());
  }
  b.model.Set(l, *LinearFunctionsOf(*sc.model), sc.model->a_coefficients());
  const ControllerOptions co = sim.ControllerOptionsFor();
  if (IsBackstepping(spec.kind)) {
    for (int i = 0; i < R; ++i)
      b.rates.sigma[static_cast<size_t>(i)][l] = rates.sigma[static_cast<size_t>(i)];
    b.rates.k_s1[l] = rates.k_s1;
    b.rates.k_z1[l] = rates.k_z1;
    b.rates.k_z2[l] = rates.k_z2;
    b.rates.alpha1[l] = rates.alpha1;
    b.rates.alpha2[l] = rates.alpha2;
    b.rates.beta1[l] = rates.beta1;
    b.rates.beta2[l] = rates.beta2;
    b.alpha_tau[l] = alpha_tau;
  } else {
    for (int i = 0; i <= N; ++i) b.lqr_k[i][l] = lqr_k[static_cast<size_t>(i)];
    b.pid_sign[l] = control_internal::InputSign(*sc.model);
    for (int i = 0; i < N; ++i) b.smc_c[i][l] = spec.baseline.smc_c[static_cast<size_t>(i)];
  }
  b.ctl_u_min[l] = co.u_min;
  b.ctl_u_max[l] = co.u_max;
  b.d1_hat0[l] = co.d1_hat0;
  b.d2_hat0[l] = co.d2_hat0;
  b.act_u_min[l] = sc.actuator.u_min;
  b.act_u_max[l] = sc.actuator.u_max;
  // HeldInput::At's e^{−τ/lag} at τ = j h, j h + h/2, j h + h.
  const double lag = sc.actuator.lag_s;
  b.lagged[l] = lag > 0.0 ? -1 : 0;
  if (lag > 0.0) {
    for (int j = 0; j < b.substeps; ++j) {
      const double tau = 0.0 + j * b.h;
      const size_t at = static_cast<size_t>(3 * j);
      b.decay[at * W + L] = LagDecay(tau, lag);
      b.decay[(at + 1) * W + L] = LagDecay(tau + 0.5 * b.h, lag);
      b.decay[(at + 2) * W + L] = LagDecay(tau + b.h, lag);
    }
    b.decay_T[l] = LagDecay(b.T, lag);
  } else {
    b.decay_T[l] = 0.0;
  }
  b.state_limit[l] = sc.divergence.state_limit;
  b.met_u_min[l] = sc.metrics.u_min;
  b.met_u_max[l] = sc.metrics.u_max;
  for (int i = 0; i < N; ++i) b.x0[i][l] = sc.x0[static_cast<size_t>(i)];
  b.noisy[L] = used && lane.noise && sc.HasNoise();
  if (b.noisy[L] && !sc.measurement) {  // plain sensors (a measurement model has its own)
    for (int i = 0; i < N; ++i)
      b.noise_std[L][static_cast<size_t>(i)] = sc.sensors.noise_std[static_cast<size_t>(i)];
  }
  b.clean_lane[L] = used ? lane.clean_lane : -1;
  b.seed[L] = sim.NoiseSeed(lane.seed);
  if (used && lane.normals) {
    if (lane.normals->seed() != b.seed[L]) {
      throw std::invalid_argument("RunLockstep: a lane's drawn normals are another seed's");
    }
    b.normals[L] = lane.normals;
  }
  b.open_loop[L] = &sc.open_loop_u;
  b.meas[L] = sc.measurement.get();
  b.scales[L] = spec.estimator.Over(sc.controller.estimator);
}

// The filters side by side where every lane's sensors are the vehicle's behind a Kalman filter
// (n = 4, w = (δ, ψ̇_des)) of one timing, and their truth on the lanes where each reads its own
// lateral plant.
template <int N, int R, int NW>
void SetUpFilters(std::span<const LockstepLane> lanes, Batch<N, R, NW>* out) {
  Batch<N, R, NW>& b = *out;
  for (size_t l = 0; l < W; ++l)
    b.vehicle_sensors[l] = dynamic_cast<const VehicleSensors*>(b.meas[l]);
  const LateralKalman* kf0 = b.vehicle_sensors[0] ? b.vehicle_sensors[0]->kalman() : nullptr;
  b.kalman_lanes = b.measured && kf0;
  for (const VehicleSensors* vs : b.vehicle_sensors) {
    if (!b.kalman_lanes) break;
    const LateralKalman* kf = vs ? vs->kalman() : nullptr;
    if (!kf || kf->config().frame_every != kf0->config().frame_every ||
        kf->config().frame_latency != kf0->config().frame_latency ||
        kf->config().period_s != kf0->config().period_s ||
        kf->config().follow_speed != kf0->config().follow_speed) {
      b.kalman_lanes = false;
    }
  }
  if (b.kalman_lanes) {
    for (int l = 0; l < W; ++l) {
      const LateralKalmanConstantsT<double>& c =
          b.vehicle_sensors[static_cast<size_t>(l)]->kalman()->constants();
      LateralKalmanConstantsT<V>& k = b.kalman;
      k.speed_min[l] = c.speed_min;
      k.speed_max[l] = c.speed_max;
      k.model_vx[l] = c.model_vx;
      k.speed_alpha[l] = c.speed_alpha;
      k.r_gyro[l] = c.r_gyro;
      k.r_ay[l] = c.r_ay;
      k.r_steer[l] = c.r_steer;
      for (size_t i = 0; i < 2; ++i) k.r_frame[i][l] = c.r_frame[i];
      for (size_t i = 0; i < 3; ++i) k.steer_q[i][l] = c.steer_q[i];
      for (size_t i = 0; i < c.reference.size(); ++i) k.reference[i][l] = c.reference[i];
      k.period_s = c.period_s;
      k.frame_latency = c.frame_latency;
      k.follow_speed = c.follow_speed;
    }
  }
  b.truth_on_lanes = b.kalman_lanes;
  for (size_t l = 0; l < W && b.truth_on_lanes; ++l) {
    const SensorTruthSource& truth = b.vehicle_sensors[l]->truth();
    b.truth_on_lanes =
        truth.lateral_plant() == lanes[l < lanes.size() ? l : 0].simulator->scenario().plant.get();
    b.truth_vx[static_cast<int>(l)] = truth.lateral_speed();
  }
}

template <int N, int R, int NW>
void SetUpBatch(std::span<const LockstepLane> lanes, const ControllerSpec& spec,
                LqrDesignStore* lqr_designs, Batch<N, R, NW>* out) {
  Batch<N, R, NW>& b = *out;
  const Simulator& first = *lanes[0].simulator;
  const Scenario& sc0 = first.scenario();
  b.T = sc0.timing.controller_period_s;
  b.substeps = sc0.timing.plant_substeps;
  b.h = b.T / b.substeps;
  b.samples = first.num_samples();
  b.sensor_every = first.sensor_every();
  b.controller_start = sc0.controller_start_s;
  b.metrics.window_start_s = sc0.metrics.window_start_s;
  b.metrics.window_end_s = sc0.metrics.window_end_s;
  b.kind = spec.kind;
  b.observer = spec.kind == ControllerKind::kBackstepping;
  b.pid_kp = spec.baseline.pid_kp;
  b.pid_ki = spec.baseline.pid_ki;
  b.pid_kd = spec.baseline.pid_kd;
  b.smc_k = spec.baseline.smc_k;
  b.smc_phi = spec.baseline.smc_phi;
  b.s2d = spec.gains.s2d.kind;
  b.table = first.signal_table();
  b.decay.assign(static_cast<size_t>(3 * b.substeps * W), 0.0);
  b.used = M{};
  b.lagged = M{};
  b.br_vx_ref = b.br_mass = b.vx0 = V{};
  for (V& c : b.br_ref) c = V{};
  // The controller's discrete constants (the proposed one's rates, the LQR's design), once per
  // simulator: a case's clean and noisy lanes, and the unused lanes (lane 0's), share them.
  struct Constants {
    BacksteppingRatesT<double> rates{};
    double alpha_tau = 0.0;
    std::array<double, kMaxStates + 1> lqr_k{};
  };
  std::array<Constants, W> constants;
  for (size_t l = 0; l < lanes.size(); ++l) {
    if (l > 0 && lanes[l].simulator == lanes[l - 1].simulator) {
      constants[l] = constants[l - 1];
      continue;
    }
    const Simulator& sim = *lanes[l].simulator;
    ControllerOptions co = sim.ControllerOptionsFor();
    if (IsBackstepping(spec.kind)) {
      const CoupledModel& model = *sim.scenario().model;
      if (auto e = spec.gains.Check(model.r())) throw *e;
      if (auto e = model.CheckAssumption2()) throw *e;
      const Gains& g = spec.gains;
      constants[l].rates = control_internal::MakeRates(co.period_s, model.r(), g.sigma.data(),
                                                       g.k_s1, g.k_z1, g.k_z2, g.eps1, g.eps2);
      constants[l].alpha_tau = control_internal::DifferenceAlpha(co.period_s, g.s2d.tau);
    } else if (spec.kind == ControllerKind::kLqr) {
      co.lqr_designs = lqr_designs;
      constants[l].lqr_k = LqrGains(*sim.scenario().model, spec, co);
    }
  }
  for (int l = 0; l < W; ++l) {
    // Unused lanes run lane 0's case, unrecorded.
    const size_t L = static_cast<size_t>(l);
    const bool used = L < lanes.size();
    const LockstepLane& lane = lanes[used ? L : 0];
    SetUpLane(lane, used, constants[used ? L : 0].rates, constants[used ? L : 0].alpha_tau,
              constants[used ? L : 0].lqr_k, spec, l, &b);
  }
  b.measured = b.meas[0] != nullptr;
  if constexpr (N == 4 && NW == 2) SetUpFilters(lanes, &b);
}

namespace {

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

}  // namespace

template <int N, int R, int NW>
void SetUpAndRun(std::span<const LockstepLane> lanes, const ControllerSpec& spec,
                 std::span<RunResult> results, LqrDesignStore* lqr_designs, Isa isa) {
  Batch<N, R, NW> b;
  SetUpBatch(lanes, spec, lqr_designs, &b);
  std::array<RunResult, W> all;
  RunKernel(isa, b, all);
  std::copy(all.begin(), all.begin() + static_cast<long>(results.size()), results.begin());
}

}  // namespace tune_internal

using tune_internal::BrakedPlantOf;
using tune_internal::CoupledPlantOf;
using tune_internal::LinearFunctionsOf;
using tune_internal::ShapeOf;

std::span<const char* const> LockstepInstructionSets() {
  static const std::vector<const char*> isas = tune_internal::AvailableIsas();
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
                 std::span<RunResult> results, const char* isa, LqrDesignStore* lqr_designs) {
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
  using tune_internal::Isa;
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
  switch (tune_internal::ShapeOf(*lanes[0].simulator->scenario().model)) {
    case 0:
      tune_internal::SetUpAndRun<4, 2, 2>(lanes, spec, results, lqr_designs, chosen);
      break;
    case 1:
      tune_internal::SetUpAndRun<3, 1, 1>(lanes, spec, results, lqr_designs, chosen);
      break;
    default:
      tune_internal::SetUpAndRun<2, 1, 0>(lanes, spec, results, lqr_designs, chosen);
  }
}

}  // namespace bstune

// Internal: what a lock-step batch reads (lockstep.h), gathered lane by lane from its runs'
// simulators by SetUpBatch (lockstep.cc), once for every instruction set; the kernel's loop
// (lockstep_kernel.inc) runs it.
#pragma once

#include <algorithm>
#include <array>
#include <cstring>
#include <limits>
#include <span>
#include <vector>

#include "bstune/control/backstepping_controller.h"
#include "bstune/control/controller_spec.h"
#include "bstune/control/lateral_kalman_step.h"
#include "bstune/model/lateral_model.h"
#include "bstune/sim/measurement.h"
#include "bstune/sim/metrics.h"
#include "bstune/sim/simulator.h"
#include "bstune/vehicle/sensors.h"
#include "control/baseline_step.h"
#include "lanes.h"
#include "sim/metrics_body.h"
#include "vehicle/sensor_halves.h"

namespace bstune::tune_internal {

/// No rate limit (LockstepUnsupported refuses one).
inline constexpr double kNoRateLimit = std::numeric_limits<double>::infinity();

/// Per lane (V, one lane each) or shared by the lanes.
template <int N, int R, int NW>
struct Batch {
  LinearLanes<N, R, NW> plant, model;
  // A plant the brakes slow (BrakingLateralPlant, n = 4 with v_x a fifth state): its reference
  // coefficients (kNames order) at br_vx_ref, the car's mass and the initial speed.
  bool braked = false;
  V br_ref[LateralCoefficients::kCount], br_vx_ref, br_mass, vx0;
  // The proposed controller's rates and constants (backstepping_step.h).
  BacksteppingRatesT<V> rates;
  V ctl_u_min, ctl_u_max, d1_hat0, d2_hat0, alpha_tau;
  // The baselines (baseline_step.h): the LQR's K on [e₀, e], the PID's sign, the SMC's surface.
  V lqr_k[N + 1], pid_sign, smc_c[N];
  double pid_kp = 0.0, pid_ki = 0.0, pid_kd = 0.0, smc_k = 0.0, smc_phi = 1.0;
  // The actuator: limits, and the lag's decay e^{−τ/lag} at each sub-step's three stage offsets
  // (lanes W (3j + stage) … of decay) and at T.
  V act_u_min, act_u_max, decay_T;
  M lagged;
  std::vector<double> decay;
  V state_limit, met_u_min, met_u_max;
  MetricsOptions metrics;  // the window (shared)
  V x0[N];
  std::array<std::array<double, N>, W> noise_std{};
  std::array<bool, W> noisy{};
  std::array<int, W> clean_lane{};
  std::array<uint64_t, W> seed{};
  std::array<const DrawnNormals*, W> normals{};  // a lane's noise drawn ahead (or null)
  std::array<const TimeSignal*, W> open_loop{};
  // The lanes' measurement models (every lane has one, or none has) and their estimator scales.
  bool measured = false;
  std::array<const MeasurementModel*, W> meas{};
  // Every lane's sensors are the vehicle's behind a Kalman filter of one timing: the filters
  // step side by side, the sensors lane by lane around them.
  bool kalman_lanes = false;
  std::array<const VehicleSensors*, W> vehicle_sensors{};
  LateralKalmanConstantsT<V> kalman;
  // And each lane's sensors read its own plant (LateralPlantTruth): their truth is formed on the
  // lanes, at truth_vx where the plant has no speed of its own.
  bool truth_on_lanes = false;
  V truth_vx;
  std::array<EstimatorScales, W> scales{};
  M used;
  // Shared.
  double T = 0.0, h = 0.0, controller_start = 0.0;
  int substeps = 1, samples = 0, sensor_every = 1;
  ControllerKind kind = ControllerKind::kBackstepping;
  bool observer = true;
  S2dSourceKind s2d = S2dSourceKind::kModel;
  const SignalTable* table = nullptr;
};

/// What a lane ends with.
struct LaneEnd {
  RunStatus status = RunStatus::kCompleted;
  const char* reason = "";
  int samples = 0;
  double t_end = 0.0;
};

/// The lanes' state as a batch runs that the measurement models and the filters reach by address
/// (the plant's, the controller's and the metrics' are the loop's own, in registers).
template <int N, int R, int NW>
struct LaneRuns {
  std::array<Rng, W> rng;
  std::array<MeasurementModel::NoiseTally, W> tally{};
  std::vector<double> meas_state;  // each lane's measurement state, `stride` doubles apart
  size_t stride = 0;
  LateralKalmanStateT<V> ks;                // the filters side by side
  std::array<const double*, W> cell{};      // each lane's grid row gathered (null: none yet)
  V gathered[2 * LateralKalman::kGridRow];  // r0's row, then r1 − r0
  std::array<LaneEnd, W> end{};
};

/// Lane l of the filters' state from one run's (after its Reset and scales).
BSTUNE_LANES void SetLane(LateralKalmanStateT<V>* ks, int l, const LateralKalman::State& s0) {
  for (size_t i = 0; i < s0.x.size(); ++i) ks->x[i][l] = s0.x[i];
  for (size_t i = 0; i < s0.P.size(); ++i) ks->P[i][l] = s0.P[i];
  for (size_t i = 0; i < 2; ++i) ks->u_prev[i][l] = s0.u_prev[i];
  ks->speed[l] = s0.speed;
  ks->k = s0.k;
  for (size_t j = 0; j < s0.pending.size(); ++j) {
    ks->pending[j].capture = s0.pending[j].capture;
    for (size_t i = 0; i < s0.pending[j].x.size(); ++i) ks->pending[j].x[i][l] = s0.pending[j].x[i];
    for (size_t i = 0; i < s0.pending[j].P.size(); ++i) {
      ks->pending[j].P[i][l] = s0.pending[j].P[i];
      ks->pending[j].M[i][l] = s0.pending[j].M[i];
    }
  }
  ks->updates_skipped[l] = s0.updates_skipped;
  for (size_t i = 0; i < 2; ++i) ks->steer[i][l] = s0.steer[i];
  for (size_t i = 0; i < 3; ++i) ks->steer_P[i][l] = s0.steer_P[i];
  ks->q_scale[l] = s0.q_scale;
  ks->r_scale[l] = s0.r_scale;
}

/// Lane l of the filters' input from one run's.
BSTUNE_LANES void SetLane(LateralKalmanInputT<V, M>* kin, int l, const LateralKalman::Sample& kf) {
  kin->speed[l] = kf.speed;
  kin->delta[l] = kf.delta;
  kin->psi_dot_des[l] = kf.psi_dot_des;
  kin->yaw_rate[l] = kf.yaw_rate;
  kin->ay[l] = kf.ay;
  kin->kappa_rate[l] = kf.kappa_rate;
  kin->force_cmd_prev[l] = kf.force_cmd_prev;
  kin->e1_frame[l] = kf.e1_frame;
  kin->e3_frame[l] = kf.e3_frame;
  kin->frame_valid[l] = kf.frame_valid ? -1 : 0;
}

/// Lane l of the filters' estimate.
BSTUNE_LANES LateralKalman::Estimate LaneOf(const LateralKalmanOutputT<V>& kout, int l) {
  LateralKalman::Estimate est;
  for (size_t i = 0; i < est.x.size(); ++i) est.x[i] = kout.x[i][l];
  est.delta = kout.delta[l];
  est.delta_dot = kout.delta_dot[l];
  est.psi_ddot_des = kout.psi_ddot_des[l];
  return est;
}

/// Lane l of what the controller measures, from its measurement model.
template <int N, int NW>
BSTUNE_LANES void SetLanes(int l, const double* ym, const double* cw, const double* cw_dot, V* y,
                           V* wc, V* wc_dot) {
  for (int i = 0; i < N; ++i) y[i][l] = ym[i];
  for (int i = 0; i < NW; ++i) {
    wc[i][l] = cw[i];
    wc_dot[i][l] = cw_dot[i];
  }
}

/// The lanes at t = 0: RunSampled's start (the generators seeded or replaying, the measurement
/// models reset with their scales, the filters' states gathered).
template <int N, int R, int NW>
BSTUNE_LANES void StartLanes(const Batch<N, R, NW>& b, LaneRuns<N, R, NW>* s) {
  for (size_t l = 0; l < W; ++l) {
    if (b.normals[l]) {
      s->rng[l].Replay(*b.normals[l]);
    } else {
      s->rng[l].Seed(b.seed[l]);
    }
  }
  if (b.measured) {
    for (const MeasurementModel* m : b.meas) {
      s->stride = std::max(s->stride, static_cast<size_t>(std::max(1, m->state_size())));
    }
    s->meas_state.assign(s->stride * W, 0.0);
    for (size_t l = 0; l < W; ++l) {
      b.meas[l]->Reset(&s->meas_state[s->stride * l]);
      b.meas[l]->SetEstimatorScales(&s->meas_state[s->stride * l], b.scales[l]);
    }
  }
  if (b.kalman_lanes) {
    for (int l = 0; l < W; ++l) {
      const size_t L = static_cast<size_t>(l);
      SetLane(&s->ks, l,
              *vehicle_internal::SensorHalves::KalmanState(*b.vehicle_sensors[L],
                                                           &s->meas_state[s->stride * L]));
    }
  }
}

/// The lanes in `ended` diverged (their runs stop recording; the others go on).
template <int N, int R, int NW>
BSTUNE_LANES void EndLanes(M ended, const char* reason, LaneRuns<N, R, NW>* s) {
  for (int l = 0; l < W; ++l) {
    if (!ended[l]) continue;
    s->end[static_cast<size_t>(l)].status = RunStatus::kDiverged;
    s->end[static_cast<size_t>(l)].reason = reason;
  }
}

/// Every lane's result: its end, its metrics (metrics_body.h, the cost's) and noise metrics.
template <int N, int R, int NW>
BSTUNE_LANES void FinishLanes(const Batch<N, R, NW>& b, const LaneRuns<N, R, NW>& s,
                              const MetricsTallyT<V, M>& metrics, const V& du_sq,
                              std::span<RunResult> results) {
  for (size_t l = 0; l < results.size(); ++l) {
    const int L = static_cast<int>(l);
    RunResult& r = results[l];
    r = RunResult{};
    r.status = s.end[l].status;
    r.reason = s.end[l].reason;
    r.samples = s.end[l].samples;
    r.t_end = s.end[l].t_end;
    r.metrics = sim_internal::FinishMetrics<true>(sim_internal::LaneOf(metrics, L));
    sim_internal::FinishNoiseMetrics(b.noisy[l], s.tally[l].sum_sq, s.tally[l].count,
                                     b.clean_lane[l] >= 0, du_sq[L], r.samples, &r.metrics);
  }
}

/// Gathers the lanes (RunLockstep's, validated) into *b; lanes beyond them run lane 0's case,
/// unrecorded.
template <int N, int R, int NW>
void SetUpBatch(std::span<const LockstepLane> lanes, const ControllerSpec& spec,
                LqrDesignStore* lqr_designs, Batch<N, R, NW>* b);

enum class Isa { kSse2, kAvx2, kAvx512 };

/// Runs a batch on the instruction set's copy of the kernel (lockstep_kernel.cc): every lane's
/// result in `all`.
template <int N, int R, int NW>
void RunKernel(Isa isa, const Batch<N, R, NW>& b, std::span<RunResult> all);

}  // namespace bstune::tune_internal

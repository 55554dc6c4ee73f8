// The lock-step kernel's body, without an include guard: lockstep.cc includes it once per
// instruction set, each time inside its own namespace (BSTUNE_ISA_NS) and, under GCC, inside a
// `#pragma GCC target` region, with BSTUNE_ISA_TARGET the entry point's target attribute. So
// every function here is compiled for that instruction set from the start: GCC splits a vector
// comparison of a function compiled for SSE2 into scalar ones before it inlines it into an
// AVX-512 caller (measured: the lane-keeping evaluation 6.3 -> 3.8 ms). Everything it names
// from outside is included by lockstep.cc before the first region.
constexpr int W = kLockstepLanes;
static_assert(W == 8, "Splat below lists 8 lanes");

// GCC / Clang vector types: element-wise IEEE arithmetic on W doubles; comparisons give masks of
// all-ones / all-zeros lanes.
typedef double V __attribute__((vector_size(W * sizeof(double))));
typedef int64_t M __attribute__((vector_size(W * sizeof(double))));

BSTUNE_LANES V Splat(double s) {
  const V v = {s, s, s, s, s, s, s, s};
  return v;
}
BSTUNE_LANES M SplatMask(int64_t s) {
  const M m = {s, s, s, s, s, s, s, s};
  return m;
}
BSTUNE_LANES V Select(M m, V a, V b) { return (V)(((M)a & m) | ((M)b & ~m)); }
BSTUNE_LANES V Abs(V a) { return (V)((M)a & SplatMask(INT64_MAX)); }
BSTUNE_LANES M Finite(V a) { return Abs(a) <= DBL_MAX; }  // std::isfinite
BSTUNE_LANES bool Any(M m) {
  bool any = false;
  for (int l = 0; l < W; ++l) any |= m[l] != 0;
  return any;
}
// Sgn(v) = (v > 0) − (v < 0) (common.h).
BSTUNE_LANES V Sgn(V a) {
  return Select(a > 0.0, Splat(1.0), Splat(0.0)) - Select(a < 0.0, Splat(1.0), Splat(0.0));
}
BSTUNE_LANES V Sqrt(V a) {
  V r = a;
  for (int l = 0; l < W; ++l) r[l] = std::sqrt(a[l]);
  return r;
}
// SqrtSgn(v) = √|v| sgn v (common.h).
BSTUNE_LANES V SqrtSgn(V a) { return Sqrt(Abs(a)) * Sgn(a); }
// std::clamp(v, lo, hi) = v < lo ? lo : hi < v ? hi : v.
BSTUNE_LANES V Clamp(V v, V lo, V hi) { return Select(v < lo, lo, Select(hi < v, hi, v)); }

// The lanes for LateralKalmanStep (lateral_kalman_step.h).
struct KalmanLaneOps {
  using T = V;
  using Mask = M;
  static BSTUNE_LANES V Splat(double s) { return BSTUNE_ISA_NS::Splat(s); }
  static BSTUNE_LANES V Select(M m, V a, V b) { return BSTUNE_ISA_NS::Select(m, a, b); }
  static BSTUNE_LANES M Finite(V a) { return BSTUNE_ISA_NS::Finite(a); }
  static BSTUNE_LANES M And(M a, M b) { return a & b; }
  static BSTUNE_LANES M Not(M a) { return ~a; }
};

// A linear coupled model's coefficients, lane by lane (LinearCoupledFunctions, plants.h).
template <int N, int R, int NW>
struct LinearLanes {
  static constexpr int kW = NW > 0 ? NW : 1;
  V c_r[R], c_n[N], b_r[kW], b_n[kW], k_r, k_n, g0, a[N - R];

  void Set(int l, const LinearCoupledFunctions& f, std::span<const double> a_coefficients) {
    for (int j = 0; j < R; ++j) c_r[j][l] = f.c_r[static_cast<size_t>(j)];
    for (int j = 0; j < N; ++j) c_n[j][l] = f.c_n[static_cast<size_t>(j)];
    for (int k = 0; k < NW; ++k) {
      b_r[k][l] = f.b_r[static_cast<size_t>(k)];
      b_n[k][l] = f.b_n[static_cast<size_t>(k)];
    }
    k_r[l] = f.k_r;
    k_n[l] = f.k_n;
    g0[l] = f.g0;
    for (int i = 0; i < N - R; ++i) a[i][l] = a_coefficients[static_cast<size_t>(i)];
  }
  // LinearCoupledFunctions::f_r, f_n: v = k; v += c_j x_j; v += b_k w_k. The signals w are
  // the lanes' shared ones (double) or each lane's measured ones (V).
  template <class Wt>
  BSTUNE_LANES V f_r(const V* x, const Wt* w) const {
    V v = k_r;
    for (int j = 0; j < R; ++j) v += c_r[j] * x[j];
    for (int k = 0; k < NW; ++k) v += b_r[k] * w[k];
    return v;
  }
  template <class Wt>
  BSTUNE_LANES V f_n(const V* x, const Wt* w) const {
    V v = k_n;
    for (int j = 0; j < N; ++j) v += c_n[j] * x[j];
    for (int k = 0; k < NW; ++k) v += b_n[k] * w[k];
    return v;
  }
  // CoupledModel::VirtualInput, eq. (18).
  BSTUNE_LANES V s2(const V* x) const {
    V s = Splat(0.0);
    for (int i = R; i < N; ++i) s += a[i - R] * x[i];
    return s;
  }
  // CoupledModelT::f_r_directional's tangent: a Jet with zero tangent at k_r, then + c_j ẋ_j and
  // + b_k ẇ_k (f_r does not read t).
  template <class Wt>
  BSTUNE_LANES V f_r_dot(const V* dx_a, const Wt* w_dot) const {
    V d = Splat(0.0);
    for (int j = 0; j < R; ++j) d = d + dx_a[j] * c_r[j];
    for (int k = 0; k < NW; ++k) d = d + w_dot[k] * b_r[k];
    return d;
  }
};

// Everything a batch reads: per lane (V, one lane each) or shared by the lanes.
template <int N, int R, int NW>
struct Batch {
  LinearLanes<N, R, NW> plant, model;
  // A plant the brakes slow (BrakingLateralPlant, n = 4 with v_x a fifth state): its reference
  // coefficients (kNames order) at br_vx_ref, the car's mass and the initial speed.
  bool braked = false;
  V br_ref[LateralCoefficients::kCount], br_vx_ref, br_mass, vx0;
  // The controller's rates (BacksteppingController::Rates) and limits.
  V sigma[R], k_s1, k_z1, k_z2, alpha1, alpha2, beta1, beta2, alpha_tau;
  V ctl_u_min, ctl_u_max, d1_hat0, d2_hat0;
  // The actuator: limits, and the lag's decay e^{−τ/lag} at each sub-step's three stage offsets
  // (lanes W (3j + stage) … of decay) and at T.
  V act_u_min, act_u_max, decay_T;
  M lagged;
  std::vector<double> decay;
  V state_limit, met_u_min, met_u_max;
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
  // step side by side (LateralKalmanStep on the lanes), the sensors lane by lane around them.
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
  double T = 0.0, h = 0.0, controller_start = 0.0, window_start = 0.0, window_end = 0.0;
  int substeps = 1, samples = 0, sensor_every = 1;
  // The baselines (BaselineLaw): the LQR's K on [e₀, e], the PID's gains and sign, the SMC's.
  V lqr_k[N + 1], pid_sign, smc_c[N];
  double pid_kp = 0.0, pid_ki = 0.0, pid_kd = 0.0, smc_k = 0.0, smc_phi = 1.0;
  ControllerKind kind = ControllerKind::kBackstepping;
  bool observer = true;
  S2dSourceKind s2d = S2dSourceKind::kModel;
  const SignalTable* table = nullptr;
};

// What a lane ends with.
struct LaneEnd {
  RunStatus status = RunStatus::kCompleted;
  const char* reason = "";
  int samples = 0;
  double t_end = 0.0;
};

template <int N, int R, int NW>
BSTUNE_LANES void RunBatch(const Batch<N, R, NW>& b, std::span<RunResult> results) {
  const SignalTable& table = *b.table;
  const double T = b.T, h = b.h;
  const int S = b.substeps;
  std::array<Rng, W> rng;
  for (size_t l = 0; l < W; ++l) {
    if (b.normals[l]) {
      rng[l].Replay(*b.normals[l]);
    } else {
      rng[l].Seed(b.seed[l]);
    }
  }
  std::array<LaneEnd, W> end{};
  // Each lane's noise tally (either sensors') and measurement state (RunSampled: Reset, then
  // SetEstimatorScales).
  std::array<MeasurementModel::NoiseTally, W> tally{};
  std::vector<double> meas_state;
  size_t stride = 0;
  if (b.measured) {
    for (const MeasurementModel* m : b.meas) {
      stride = std::max(stride, static_cast<size_t>(std::max(1, m->state_size())));
    }
    meas_state.assign(stride * W, 0.0);
    for (size_t l = 0; l < W; ++l) {
      b.meas[l]->Reset(&meas_state[stride * l]);
      b.meas[l]->SetEstimatorScales(&meas_state[stride * l], b.scales[l]);
    }
  }
  // The filters' states side by side, from each lane's after Reset and SetEstimatorScales.
  LateralKalmanStateT<V> ks;
  if (b.kalman_lanes) {
    for (int l = 0; l < W; ++l) {
      const LateralKalman::State& s0 =
          *b.vehicle_sensors[static_cast<size_t>(l)]->kalman_state(&meas_state[stride * l]);
      for (size_t i = 0; i < s0.x.size(); ++i) ks.x[i][l] = s0.x[i];
      for (size_t i = 0; i < s0.P.size(); ++i) ks.P[i][l] = s0.P[i];
      for (size_t i = 0; i < 2; ++i) ks.u_prev[i][l] = s0.u_prev[i];
      ks.speed[l] = s0.speed;
      ks.k = s0.k;
      for (size_t j = 0; j < s0.pending.size(); ++j) {
        ks.pending[j].capture = s0.pending[j].capture;
        for (size_t i = 0; i < s0.pending[j].x.size(); ++i)
          ks.pending[j].x[i][l] = s0.pending[j].x[i];
        for (size_t i = 0; i < s0.pending[j].P.size(); ++i) {
          ks.pending[j].P[i][l] = s0.pending[j].P[i];
          ks.pending[j].M[i][l] = s0.pending[j].M[i];
        }
      }
      ks.updates_skipped[l] = s0.updates_skipped;
      for (size_t i = 0; i < 2; ++i) ks.steer[i][l] = s0.steer[i];
      for (size_t i = 0; i < 3; ++i) ks.steer_P[i][l] = s0.steer_P[i];
      ks.q_scale[l] = s0.q_scale;
      ks.r_scale[l] = s0.r_scale;
    }
  }
  // Each lane's discrete model at its speed: LateralKalman::Interpolate's rows and weight lane by
  // lane, its r0 + f (r1 − r0) on the lanes. A lane's r0 and r1 − r0 are gathered into vectors
  // when its grid cell changes (rarely: the filter's speed is low-passed), not at every sample.
  constexpr int kRowSize = LateralKalman::kGridRow;
  std::array<const double*, W> cell{};  // each lane's r0 in the gathered vectors (null: none yet)
  V gathered[2 * kRowSize];             // r0's row, then r1 − r0
  auto interpolate = [&](const V& v, V* A, V* B, V* Q) __attribute__((always_inline)) {
    constexpr int NA = kLateralKalmanStates * kLateralKalmanStates;
    constexpr int NB = kLateralKalmanStates * kLateralKalmanInputs;
    double f[W];
    for (int l = 0; l < W; ++l) {
      const double *r0 = nullptr, *r1 = nullptr;
      b.vehicle_sensors[static_cast<size_t>(l)]->kalman()->InterpolationRows(v[l], &r0, &r1, &f[l]);
      if (r0 == cell[static_cast<size_t>(l)]) continue;  // r1 follows from r0 (the next row)
      cell[static_cast<size_t>(l)] = r0;
      for (int i = 0; i < kRowSize; ++i) {
        gathered[i][l] = r0[i];
        gathered[kRowSize + i][l] = r1[i] - r0[i];
      }
    }
    const V fv = {f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7]};
    const V* a = gathered;
    const V* d = a + kRowSize;
    for (int i = 0; i < NA; ++i) A[i] = a[i] + fv * d[i];
    for (int i = 0; i < NB; ++i) B[i] = a[NA + i] + fv * d[NA + i];
    for (int i = 0; i < NA; ++i) Q[i] = a[NA + NB + i] + fv * d[NA + NB + i];
  };
  // The plant's right-hand side (CoupledTruthPlantT::Derivative), and BrakingLateralPlant's on
  // (e₁ … e₄, v_x).
  auto rhs = [&](const V* xs, V us, const double* ws, V* dx) {
    for (int i = 0; i < N - 1; ++i) dx[i] = xs[i + 1];
    const V s2 = b.plant.s2(xs);
    // f_r + s₂ + d₁'s time part (0) + its state part (0), as the plant adds them.
    dx[R - 1] = b.plant.f_r(xs, ws) + s2 + 0.0 + 0.0;
    dx[N - 1] = b.plant.f_n(xs, ws) + b.plant.g0 * us + 0.0 + 0.0;
  };
  using L = LateralCoefficients;
  auto braked_rhs = [&](const V* xs, V us, const double* ws, V* dx) {
    // LateralCoefficientsAtSpeed at max(v_x, kMinSpeed).
    const V v = Select(xs[4] < BrakingLateralPlant::kMinSpeed,
                       Splat(BrakingLateralPlant::kMinSpeed), xs[4]);
    const V s = b.br_vx_ref / v;
    const V c22 = b.br_ref[L::kA22] * s, c24 = b.br_ref[L::kA24] * s;
    const V c42 = b.br_ref[L::kA42] * s, c44 = b.br_ref[L::kA44] * s;
    const V cw4 = b.br_ref[L::kBw4] * s;
    const V cw2 = (b.br_ref[L::kBw2] + b.br_vx_ref) * s - v;
    dx[0] = xs[1];
    dx[1] = c22 * xs[1] + b.br_ref[L::kA23] * xs[2] + c24 * xs[3] +
            b.br_ref[L::kBd2] * ws[0] + cw2 * ws[1];
    dx[2] = xs[3];
    dx[3] = c42 * xs[1] + b.br_ref[L::kA43] * xs[2] + c44 * xs[3] +
            b.br_ref[L::kBd4] * ws[0] + cw4 * ws[1] + b.br_ref[L::kBF4] * us;
    dx[4] = Select(xs[4] > 0.0, -Abs(us) / b.br_mass, Splat(0.0));
  };
  M alive = b.used;
  V x[N], y[N];
  for (int i = 0; i < N; ++i) {
    x[i] = b.x0[i];
    y[i] = Splat(0.0);
  }
  V vx = b.vx0;  // the braked plant's speed (x[4] of BrakingLateralPlant)
  // BacksteppingController::State.
  bool started = false;
  V e0 = Splat(0.0), xi1 = e0, xi2 = e0, phi2 = e0, s2d_prev = e0, s2d_dot_filtered = e0;
  V e1_prev = e0, xr_prev = e0, xn_prev = e0, drift1_prev = e0, fn_prev = e0, g_prev = e0;
  V u_prev = e0;
  V u_act = e0;    // the actuator's output
  V u_given = e0;  // the clamped command of the period that ends now (RunSampled's u_given)
  // MetricsAccumulator (the fields the cost reads), and Σ(u − u_clean)².
  V n = e0, n_sat = e0, e1_max = e0, e1_sq = e0, u_sq_int = e0, u_sq = e0, u_tv = e0;
  V u_last = e0, t_first = e0, t_last = e0, du_sq = e0;
  M have_last = SplatMask(0);
  const int num_ref = table.num_reference;

  for (int k = 0; k < b.samples; ++k) {
    const double t = k * T;
    // SampleSignals: w, ẇ and the reference at sample k.
    std::array<double, (NW > 0 ? NW : 1)> w{}, w_dot{};
    for (int i = 0; i < NW; ++i) {
      w[static_cast<size_t>(i)] = table.w_sample[static_cast<size_t>(2 * NW) * k + i];
      w_dot[static_cast<size_t>(i)] = table.w_sample[static_cast<size_t>(2 * NW) * k + NW + i];
    }
    const double* y_d = table.reference.data() + static_cast<size_t>(num_ref) * k;
    // The controller's exogenous signals: the shared ones, or each lane's measured ones.
    V wc[NW > 0 ? NW : 1], wc_dot[NW > 0 ? NW : 1];
    for (int i = 0; i < NW; ++i) {
      wc[i] = Splat(w[static_cast<size_t>(i)]);
      wc_dot[i] = Splat(w_dot[static_cast<size_t>(i)]);
    }

    // 1. Sensors: a measurement model lane by lane (MeasurementModel::Sample), or sample-and-hold
    //    of the plant's output plus seeded noise.
    if (b.kalman_lanes) {
      if constexpr (N == 4 && NW == 2) {  // the only shape a filter runs on (SetUpAndRun)
        // VehicleSensors::Sample: its front lane by lane, the filters' steps on the lanes, its back
        // lane by lane.
        std::array<VehicleSensors::Front, W> front;
        LateralKalmanInputT<V, M> kin;  // the lanes not running read zeros
        kin.speed = kin.delta = kin.psi_dot_des = kin.yaw_rate = kin.ay = Splat(0.0);
        kin.kappa_rate = kin.force_cmd_prev = kin.e1_frame = kin.e3_frame = Splat(0.0);
        kin.capture = kin.deliver = false;
        kin.frame_valid = SplatMask(0);
        bool flags = false;
        // LateralPlantTruthSource::At on the lanes: ė₂ from the plant's right-hand side at u = 0,
        // the plant's speed where it has one.
        V ay_t, kappa_t, yaw_t, vx_t;
        if (b.truth_on_lanes) {
          V dx[5];
          if (b.braked) {
            const V z[5] = {x[0], x[1], x[2], x[3], vx};
            braked_rhs(z, Splat(0.0), w.data(), dx);
            vx_t = Select(Finite(vx), vx, b.truth_vx);
          } else {
            rhs(x, Splat(0.0), w.data(), dx);
            vx_t = b.truth_vx;
          }
          const V w1 = Splat(w[1]);
          kappa_t = w1 / Select(vx_t < BrakingLateralPlant::kMinSpeed,
                                Splat(BrakingLateralPlant::kMinSpeed), vx_t);
          yaw_t = x[3] + w1;
          ay_t = dx[1] + vx_t * w1;
        }
        for (int l = 0; l < W; ++l) {
          if (!alive[l]) continue;
          const size_t L = static_cast<size_t>(l);
          VehicleSensors::Front& f = front[L];
          if (b.truth_on_lanes) {
            SensorTruth truth;
            truth.e_y = x[0][l];
            truth.e_psi = x[2][l];
            truth.kappa = kappa_t[l];
            truth.kappa_rate = 0.0;
            truth.yaw_rate = yaw_t[l];
            truth.vx = vx_t[l];
            truth.ay = ay_t[l];
            truth.delta = w[0];
            b.vehicle_sensors[L]->SampleFrontGiven(truth, T, u_given[l], b.noisy[L], &rng[L],
                                                   &meas_state[stride * L], &tally[L], &f);
          } else {
            double xs[N + 1];
            for (int i = 0; i < N; ++i) xs[i] = x[i][l];
            xs[N] = vx[l];
            b.vehicle_sensors[L]->SampleFront(t, T, xs, w.data(), u_given[l], b.noisy[L],
                                              &rng[L], &meas_state[stride * L], &tally[L], &f);
          }
          kin.speed[l] = f.kf.speed;
          kin.delta[l] = f.kf.delta;
          kin.psi_dot_des[l] = f.kf.psi_dot_des;
          kin.yaw_rate[l] = f.kf.yaw_rate;
          kin.ay[l] = f.kf.ay;
          kin.kappa_rate[l] = f.kf.kappa_rate;
          kin.force_cmd_prev[l] = f.kf.force_cmd_prev;
          kin.e1_frame[l] = f.kf.e1_frame;
          kin.e3_frame[l] = f.kf.e3_frame;
          kin.frame_valid[l] = f.kf.frame_valid ? -1 : 0;
          if (!flags) {  // the same at every lane (one camera clock, one filter timing)
            kin.capture = f.kf.capture;
            kin.deliver = f.kf.deliver;
            flags = true;
          }
        }
        LateralKalmanOutputT<V> kout;
        BSTUNE_ISA_NS::LateralKalmanStep<KalmanLaneOps>(b.kalman, interpolate, kin, &ks, &kout);
        for (int l = 0; l < W; ++l) {
          if (!alive[l]) continue;
          const size_t L = static_cast<size_t>(l);
          LateralKalman::Estimate est;
          for (size_t i = 0; i < est.x.size(); ++i) est.x[i] = kout.x[i][l];
          est.delta = kout.delta[l];
          est.delta_dot = kout.delta_dot[l];
          est.psi_ddot_des = kout.psi_ddot_des[l];
          double ym[N], cw[NW > 0 ? NW : 1], cw_dot[NW > 0 ? NW : 1];
          b.vehicle_sensors[L]->SampleBack(front[L], &est, T, &meas_state[stride * L], ym, cw,
                                           cw_dot);
          for (int i = 0; i < N; ++i) y[i][l] = ym[i];
          for (int i = 0; i < NW; ++i) {
            wc[i][l] = cw[i];
            wc_dot[i][l] = cw_dot[i];
          }
        }
      }
    } else if (b.measured) {
      for (int l = 0; l < W; ++l) {
        if (!alive[l]) continue;
        const size_t L = static_cast<size_t>(l);
        double xs[N + 1], ym[N], cw[NW > 0 ? NW : 1], cw_dot[NW > 0 ? NW : 1];
        for (int i = 0; i < N; ++i) xs[i] = x[i][l];
        xs[N] = vx[l];
        b.meas[L]->Sample(t, T, xs, w.data(), u_given[l], b.noisy[L], &rng[L],
                          &meas_state[stride * L], ym, cw, cw_dot, &tally[L]);
        for (int i = 0; i < N; ++i) y[i][l] = ym[i];
        for (int i = 0; i < NW; ++i) {
          wc[i][l] = cw[i];
          wc_dot[i][l] = cw_dot[i];
        }
      }
    } else if (k % b.sensor_every == 0) {
      for (int i = 0; i < N; ++i) y[i] = x[i];
      for (int l = 0; l < W; ++l) {
        const size_t L = static_cast<size_t>(l);
        if (!b.noisy[L] || !alive[l]) continue;
        for (int i = 0; i < N; ++i) {
          const double sd = b.noise_std[L][static_cast<size_t>(i)];
          const double v = sd * rng[L].Normal();
          y[i][l] += v;
          if (sd > 0.0) {
            tally[L].sum_sq += v * v;
            ++tally[L].count;
          }
        }
      }
    }

    // 2. The controller (BacksteppingController::Step), or the open-loop input.
    V u;
    M finite = SplatMask(-1);
    const bool active = t >= b.controller_start - 1e-9 * T;
    if (active && !IsBackstepping(b.kind)) {
      // BaselineLaw::Step: e_i = x_i − y_d^(i−1) for i ≤ r, x_i beyond.
      V e[N];
      for (int i = 0; i < N; ++i) e[i] = i < R ? y[i] - y_d[i] : y[i] - 0.0;
      for (int i = 0; i < N; ++i) finite &= Finite(e[i]);
      V raw = Splat(0.0);
      if (b.kind == ControllerKind::kLqr) {
        raw = -b.lqr_k[0] * e0;
        for (int i = 0; i < N; ++i) raw -= b.lqr_k[i + 1] * e[i];
      } else if (b.kind == ControllerKind::kPid) {
        const V e1_dot = R >= 2 ? e[1] : (started ? (e[0] - e1_prev) / T : Splat(0.0));
        raw = -b.pid_sign * (b.pid_kp * e[0] + b.pid_ki * e0 + b.pid_kd * e1_dot);
      } else {  // kSmc
        const V f_r = b.model.f_r(y, wc);
        const V f_n = b.model.f_n(y, wc);
        const V g = b.model.g0;
        const V s2 = b.model.s2(y);
        V s_value = e[N - 1];
        V drift = f_n;  // ė_n without u
        for (int i = 0; i + 1 < N; ++i) {
          const V e_dot = i + 1 == R ? f_r + s2 - y_d[R] : e[i + 1];
          s_value += b.smc_c[i] * e[i];
          drift += b.smc_c[i] * e_dot;
        }
        const V sat = Clamp(s_value / b.smc_phi, Splat(-1.0), Splat(1.0));
        raw = (-drift - b.smc_k * sat) / g;
      }
      u = Clamp(raw, b.ctl_u_min, b.ctl_u_max);
      // The integral of e₁, held while the input saturates (anti-windup).
      if (started) e0 = Select(u == raw, e0 + 0.5 * T * (e1_prev + e[0]), e0);
      e1_prev = e[0];
      started = true;
      finite &= Finite(u);
      u = Select(finite, u, Splat(0.0));
    } else if (active) {
      for (int i = 0; i < N; ++i) finite &= Finite(y[i]);
      const V xr = y[R - 1], xn = y[N - 1];
      const V e1 = y[0] - y_d[0];
      if (started) e0 += 0.5 * T * (e1_prev + e1);
      const V f_r = b.model.f_r(y, wc);
      const V f_n = b.model.f_n(y, wc);
      const V g = b.model.g0;
      const V s2 = b.model.s2(y);
      const V drift1 = f_r + s2;
      if (!started) {
        xi1 = b.d1_hat0 - b.beta1 * xr;
        xi2 = b.d2_hat0 - b.beta2 * xn;
      } else {
        const V drift1_mean = 0.5 * (drift1_prev + drift1);
        const V drift2_mean = 0.5 * (fn_prev + f_n) + 0.5 * (g_prev + g) * u_prev;
        xi1 = b.alpha1 * xi1 - (1.0 - b.alpha1) * (b.beta1 * xr_prev + drift1_mean);
        xi2 = b.alpha2 * xi2 - (1.0 - b.alpha2) * (b.beta2 * xn_prev + drift2_mean);
      }
      const V d1_hat = b.observer ? xi1 + b.beta1 * xr : Splat(0.0);  // eq. (7)
      const V d2_hat = b.observer ? xi2 + b.beta2 * xn : Splat(0.0);
      // Surfaces, eqs. (13), (16), (45).
      V e[R + 1];
      e[0] = e0;
      for (int i = 1; i <= R; ++i) e[i] = y[i - 1] - y_d[i - 1];
      V s1 = e[R];
      for (int i = 0; i < R; ++i) s1 += b.sigma[i] * e[i];
      V sigma_e = Splat(0.0);
      for (int i = 0; i < R; ++i) sigma_e += b.sigma[i] * e[i + 1];
      const V s2d = -f_r + y_d[R] - d1_hat - sigma_e - b.k_s1 * s1;
      const V z2 = s2 - s2d;
      V s2d_dot;
      if (b.s2d == S2dSourceKind::kModel) {  // ModelS2dDot
        V dx_a[R];
        for (int i = 0; i < R - 1; ++i) dx_a[i] = y[i + 1];
        const V xr_dot = drift1 + d1_hat;
        dx_a[R - 1] = xr_dot;
        V e_dot[R + 1];
        for (int j = 1; j < R; ++j) e_dot[j] = e[j + 1];
        e_dot[R] = xr_dot - y_d[R];
        V sigma_e_dot = Splat(0.0);
        V s1_dot = e_dot[R];
        for (int i = 0; i < R; ++i) {
          sigma_e_dot += b.sigma[i] * e_dot[i + 1];
          s1_dot += b.sigma[i] * e[i + 1];
        }
        const V f_r_dot = b.model.f_r_dot(dx_a, wc_dot);
        s2d_dot = -f_r_dot + y_d[R + 1] - sigma_e_dot - b.k_s1 * s1_dot;
      } else {  // kDifference
        const V raw = started ? (s2d - s2d_prev) / T : Splat(0.0);
        s2d_dot_filtered =
            started ? b.alpha_tau * s2d_dot_filtered + (1.0 - b.alpha_tau) * raw : Splat(0.0);
        s2d_prev = s2d;
        s2d_dot = s2d_dot_filtered;
      }
      // ComputeInput, eq. (45).
      const V phi1 = b.k_z1 * SqrtSgn(z2);
      V chain = Splat(0.0);
      for (int i = R + 1; i <= N - 1; ++i) chain += b.model.a[i - R - 1] * y[i];
      const V a_n = b.model.a[N - R - 1];
      u = -(chain - s2d_dot + phi1 - phi2) / (a_n * g) - (f_n + d2_hat) / g;
      const M u_finite = Finite(u);
      finite &= u_finite;
      u = Select(u_finite, u, Splat(0.0));
      u = Select(u < b.ctl_u_min, b.ctl_u_min, u);
      u = Select(u > b.ctl_u_max, b.ctl_u_max, u);
      phi2 -= T * b.k_z2 * Sgn(z2);
      e1_prev = e1;
      xr_prev = xr;
      xn_prev = xn;
      drift1_prev = drift1;
      fn_prev = f_n;
      g_prev = g;
      u_prev = u;
      started = true;
      finite &= Finite(s2d) & Finite(s2d_dot) & Finite(d1_hat) & Finite(d2_hat);
      u = Select(finite, u, Splat(0.0));
    } else {
      u = Splat(0.0);
      for (int l = 0; l < W; ++l) {
        const TimeSignal* open = b.open_loop[static_cast<size_t>(l)];
        u[l] = open->empty() ? 0.0 : open->Value(t);
      }
    }
    const M failed = alive & ~(finite & Finite(u));
    for (int l = 0; l < W; ++l) {
      if (!failed[l]) continue;
      end[static_cast<size_t>(l)].status = RunStatus::kDiverged;
      end[static_cast<size_t>(l)].reason = "controller output not finite";
    }
    alive &= ~failed;
    if (!Any(alive)) break;
    // The noise amplification's Σ(u − u_clean)² over the samples both runs have (the noisy run's
    // and its clean run's u_samples, SetNoiseAmplification).
    for (int l = 0; l < W; ++l) {
      const int c = b.clean_lane[static_cast<size_t>(l)];
      if (c < 0 || !alive[l] || !alive[c]) continue;
      const double du = u[l] - u[c];
      du_sq[l] += du * du;
    }

    // 3. Record: MetricsAccumulator::Add with the true e₁.
    if (!(t < b.window_start || t > b.window_end)) {
      const V e1 = x[0] - y_d[0];
      const double hold = k + 1 < b.samples ? T : 0.0;
      n = Select(alive, n + 1.0, n);
      const V abs_e1 = Abs(e1);
      e1_max = Select(alive & (e1_max < abs_e1), abs_e1, e1_max);
      e1_sq = Select(alive, e1_sq + e1 * e1, e1_sq);
      u_sq_int = Select(alive, u_sq_int + u * u * hold, u_sq_int);
      u_sq = Select(alive, u_sq + u * u, u_sq);
      u_tv = Select(alive & have_last, u_tv + Abs(u - u_last), u_tv);
      t_first = Select(alive & ~have_last, Splat(t), t_first);
      t_last = Select(alive, Splat(t), t_last);
      u_last = Select(alive, u, u_last);
      have_last |= alive;
      n_sat = Select(alive & ((u <= b.met_u_min) | (u >= b.met_u_max)), n_sat + 1.0, n_sat);
    }
    for (int l = 0; l < W; ++l) {
      if (!alive[l]) continue;
      end[static_cast<size_t>(l)].samples = k + 1;
      end[static_cast<size_t>(l)].t_end = t;
    }
    if (k + 1 == b.samples) break;

    // 4. Actuator and plant: RK4 sub-steps (Rk4Integrate, CoupledTruthPlantT::Integrate) with
    //    the lag's exact response to the clamped command.
    const V u_target = Clamp(u, b.act_u_min, b.act_u_max);
    const V u_start = u_act;
    const double* stages = table.w_stage.data() + static_cast<size_t>(3 * NW) * (k * S);
    for (int j = 0; j < S; ++j) {
      V decay[3];
      std::memcpy(decay, &b.decay[static_cast<size_t>(3 * j * W)], sizeof decay);
      const V ua = Select(b.lagged, u_target + (u_start - u_target) * decay[0], u_target);
      const V um = Select(b.lagged, u_target + (u_start - u_target) * decay[1], u_target);
      const V ub = Select(b.lagged, u_target + (u_start - u_target) * decay[2], u_target);
      const double* w_a = stages + (3 * j + 0) * NW;
      const double* w_m = stages + (3 * j + 1) * NW;
      const double* w_b = stages + (3 * j + 2) * NW;
      if constexpr (N == 4 && R == 2 && NW == 2) {
        if (b.braked) {
          // BrakingLateralPlant::Derivative on (e₁ … e₄, v_x), in Rk4Step's order, and after
          // the segment its Integrate's v_x = max(v_x, 0).
          V z[5] = {x[0], x[1], x[2], x[3], vx};
          V k1[5], k2[5], k3[5], k4[5], tmp[5];
          braked_rhs(z, ua, w_a, k1);
          for (int i = 0; i < 5; ++i) tmp[i] = z[i] + 0.5 * h * k1[i];
          braked_rhs(tmp, um, w_m, k2);
          for (int i = 0; i < 5; ++i) tmp[i] = z[i] + 0.5 * h * k2[i];
          braked_rhs(tmp, um, w_m, k3);
          for (int i = 0; i < 5; ++i) tmp[i] = z[i] + h * k3[i];
          braked_rhs(tmp, ub, w_b, k4);
          for (int i = 0; i < 5; ++i) z[i] += (h / 6.0) * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
          for (int i = 0; i < 4; ++i) x[i] = z[i];
          vx = z[4];
          if (j + 1 == S) vx = Select(vx < 0.0, Splat(0.0), vx);
          continue;
        }
      }
      V k1[N], k2[N], k3[N], k4[N], tmp[N];
      rhs(x, ua, w_a, k1);
      for (int i = 0; i < N; ++i) tmp[i] = x[i] + 0.5 * h * k1[i];
      rhs(tmp, um, w_m, k2);
      for (int i = 0; i < N; ++i) tmp[i] = x[i] + 0.5 * h * k2[i];
      rhs(tmp, um, w_m, k3);
      for (int i = 0; i < N; ++i) tmp[i] = x[i] + h * k3[i];
      rhs(tmp, ub, w_b, k4);
      for (int i = 0; i < N; ++i) x[i] += (h / 6.0) * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    }
    u_act = Select(b.lagged, u_target + (u_start - u_target) * b.decay_T, u_target);
    u_given = u_target;

    // 5. Divergence.
    M within = SplatMask(-1);
    for (int i = 0; i < N; ++i) within &= Abs(x[i]) <= b.state_limit;  // also catches NaN
    if (b.braked) within &= Abs(vx) <= b.state_limit;
    const M diverged = alive & ~within;
    for (int l = 0; l < W; ++l) {
      if (!diverged[l]) continue;
      end[static_cast<size_t>(l)].status = RunStatus::kDiverged;
      end[static_cast<size_t>(l)].reason = "state not finite or beyond divergence.state_limit";
    }
    alive &= within;
    if (!Any(alive)) break;
  }

  // MetricsAccumulator::Finish, the noise tally and SetNoiseAmplification.
  for (size_t l = 0; l < results.size(); ++l) {
    const int L = static_cast<int>(l);
    RunResult& r = results[l];
    r = RunResult{};
    r.status = end[l].status;
    r.reason = end[l].reason;
    r.samples = end[l].samples;
    r.t_end = end[l].t_end;
    Metrics& m = r.metrics;
    const int count = static_cast<int>(n[L]);
    m.samples = count;
    if (count > 0) {
      m.e1_max_abs = e1_max[L];
      m.e1_rms = std::sqrt(e1_sq[L] / count);
      m.u_integral_sq = u_sq_int[L];
      m.u_rms = std::sqrt(u_sq[L] / count);
      m.u_total_variation = u_tv[L];
      m.u_total_variation_per_s = t_last[L] > t_first[L] ? u_tv[L] / (t_last[L] - t_first[L]) : 0.0;
      m.u_saturated_fraction = static_cast<double>(static_cast<int>(n_sat[L])) / count;
    }
    if (b.noisy[l] && tally[l].count > 0) {
      m.noise_rms = std::sqrt(tally[l].sum_sq / static_cast<double>(tally[l].count));
    }
    const int c = b.clean_lane[l];
    if (c >= 0 && r.samples > 0 && m.noise_rms > 0.0) {
      m.du_rms = std::sqrt(du_sq[L] / static_cast<double>(r.samples));
      m.noise_amplification = m.du_rms / m.noise_rms;
    }
  }
}

// This instruction set's entry point (BSTUNE_ISA_TARGET: its target attribute).
template <int N, int R, int NW>
BSTUNE_ISA_TARGET void Kernel(const Batch<N, R, NW>& b, std::span<RunResult> results) {
  RunBatch<N, R, NW>(b, results);
}

template <int N, int R, int NW>
void SetUpAndRun(std::span<const LockstepLane> lanes, const ControllerSpec& spec,
                 std::span<RunResult> results, LqrDesignCache* lqr_cache) {
  Batch<N, R, NW> b;
  const Simulator& first = *lanes[0].simulator;
  const Scenario& sc0 = first.scenario();
  b.T = sc0.timing.controller_period_s;
  b.substeps = sc0.timing.plant_substeps;
  b.h = b.T / b.substeps;
  b.samples = first.num_samples();
  b.sensor_every = first.sensor_every();
  b.controller_start = sc0.controller_start_s;
  b.window_start = sc0.metrics.window_start_s;
  b.window_end = sc0.metrics.window_end_s;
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
  b.used = SplatMask(0);
  b.lagged = SplatMask(0);
  b.br_vx_ref = b.br_mass = b.vx0 = Splat(0.0);
  for (V& c : b.br_ref) c = Splat(0.0);
  // The controller's discrete constants (the proposed one's rates, the LQR's design), once per
  // simulator: a case's clean and noisy lanes, and the unused lanes (lane 0's), share them.
  struct Constants {
    BacksteppingController::Rates rates;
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
    co.observer = b.observer;
    if (IsBackstepping(spec.kind)) {
      const BacksteppingController controller(*sim.scenario().model, spec.gains, co);
      constants[l].rates = controller.fixed_rates();
      constants[l].alpha_tau = controller.alpha_tau();
    } else if (spec.kind == ControllerKind::kLqr) {
      co.lqr_cache = lqr_cache;
      constants[l].lqr_k = LqrGains(*sim.scenario().model, spec, co);
    }
  }
  for (int l = 0; l < W; ++l) {
    // Unused lanes run lane 0's case, unrecorded.
    const size_t L = static_cast<size_t>(l);
    const bool used = L < lanes.size();
    const LockstepLane& lane = lanes[used ? L : 0];
    const Constants& c = constants[used ? L : 0];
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
      for (int i = 0; i < R; ++i) b.sigma[i][l] = c.rates.sigma[static_cast<size_t>(i)];
      b.k_s1[l] = c.rates.k_s1;
      b.k_z1[l] = c.rates.k_z1;
      b.k_z2[l] = c.rates.k_z2;
      b.alpha1[l] = c.rates.alpha1;
      b.alpha2[l] = c.rates.alpha2;
      b.beta1[l] = c.rates.beta1;
      b.beta2[l] = c.rates.beta2;
      b.alpha_tau[l] = c.alpha_tau;
    } else {
      for (int i = 0; i <= N; ++i) b.lqr_k[i][l] = c.lqr_k[static_cast<size_t>(i)];
      // BaselineLaw's sign of the input's effect, a_n g at x = 0.
      b.pid_sign[l] = sc.model->a_n() * LinearFunctionsOf(*sc.model)->g0 >= 0.0 ? 1.0 : -1.0;
      for (int i = 0; i < N; ++i) b.smc_c[i][l] = spec.baseline.smc_c[static_cast<size_t>(i)];
    }
    b.ctl_u_min[l] = co.u_min;
    b.ctl_u_max[l] = co.u_max;
    b.d1_hat0[l] = co.d1_hat0;
    b.d2_hat0[l] = co.d2_hat0;
    b.act_u_min[l] = sc.actuator.u_min;
    b.act_u_max[l] = sc.actuator.u_max;
    // HeldInput::At: u_target + (u_start − u_target) e^{−τ/lag} at τ = j h, j h + h/2, j h + h.
    const double lag = sc.actuator.lag_s;
    b.lagged[l] = lag > 0.0 ? -1 : 0;
    if (lag > 0.0) {
      for (int j = 0; j < b.substeps; ++j) {
        const double tau = 0.0 + j * b.h;
        const size_t at = static_cast<size_t>(3 * j);
        b.decay[at * W + L] = std::exp(-tau / lag);
        b.decay[(at + 1) * W + L] = std::exp(-(tau + 0.5 * b.h) / lag);
        b.decay[(at + 2) * W + L] = std::exp(-(tau + b.h) / lag);
      }
      b.decay_T[l] = std::exp(-b.T / lag);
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
  b.measured = b.meas[0] != nullptr;
  // The filters side by side: every lane's the vehicle's sensors behind a Kalman filter (n = 4,
  // w = (δ, ψ̇_des)), all of one timing.
  if constexpr (N == 4 && NW == 2) {
    for (size_t l = 0; l < W; ++l) {
      b.vehicle_sensors[l] = dynamic_cast<const VehicleSensors*>(b.meas[l]);
    }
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
      b.truth_on_lanes = truth.lateral_plant() == lanes[l < lanes.size() ? l : 0]
                                                      .simulator->scenario()
                                                      .plant.get();
      b.truth_vx[static_cast<int>(l)] = truth.lateral_speed();
    }
  }
  std::array<RunResult, W> all;
  Kernel<N, R, NW>(b, all);
  std::copy(all.begin(), all.begin() + static_cast<long>(results.size()), results.begin());
}

// The shapes built (kShapeDims): their kernels.
using RunFn = void (*)(std::span<const LockstepLane>, const ControllerSpec&, std::span<RunResult>,
                       LqrDesignCache*);
constexpr RunFn kRuns[] = {&SetUpAndRun<4, 2, 2>, &SetUpAndRun<3, 1, 1>, &SetUpAndRun<2, 1, 0>};

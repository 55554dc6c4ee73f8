// The lock-step kernel's loop (lockstep.h): Simulator::RunSampled's steps for kLockstepLanes runs
// side by side. Every law is its one body instantiated on the lanes: the controller
// (control/backstepping_step.inc), the baselines (control/baseline_step.inc), the plants
// (sim/plant_rhs.h, sim/braking_rhs.inc, rk4.h), the metrics (sim/metrics_add.inc), the Kalman
// filter (control/lateral_kalman_step.inc) and the sensors' truth (vehicle/lateral_truth.inc).
// What is here is batching: gathering lanes, the measurement models lane by lane, and the masks of
// runs that end early. lockstep_kernel.cc includes this file once per instruction set, after the
// bodies, in that set's region.
using Ops = VectorLaneOps;

// The vehicle's sensors behind the Kalman filters at sample k: each lane's front half
// (VehicleSensors::SampleFrontGiven, with the truth formed on the lanes, or SampleFront), the
// filters' step on the lanes, each lane's back half.
template <int N, int R, int NW>
BSTUNE_LANES void SenseBehindFilters(const Batch<N, R, NW>& b, double t, const double* w, M alive,
                                     const V* x, const V& vx, const V& u_given,
                                     LaneRuns<N, R, NW>* s, V* y, V* wc, V* wc_dot) {
  if constexpr (N == 4 && NW == 2) {  // the only shape a filter runs on (SetUpBatch)
    std::array<SensorHalves::Front, W> front;
    LateralKalmanInputT<V, M> kin;  // the lanes not running read zeros
    kin.speed = kin.delta = kin.psi_dot_des = kin.yaw_rate = kin.ay = Ops::Splat(0.0);
    kin.kappa_rate = kin.force_cmd_prev = kin.e1_frame = kin.e3_frame = Ops::Splat(0.0);
    kin.capture = kin.deliver = false;
    kin.frame_valid = Ops::SplatMask(0);
    SensorTruthT<V> truth;
    if (b.truth_on_lanes) {  // LateralPlantTruthSource::At: ė₂ at u = 0, the plant's speed
      V dx[5];
      const V ws[2] = {Ops::Splat(w[0]), Ops::Splat(w[1])};
      V vx_t = b.truth_vx;
      if (b.braked) {
        const V z[5] = {x[0], x[1], x[2], x[3], vx};
        BrakingLateralRhs<Ops>(b.br_ref, b.br_vx_ref, b.br_mass, z, Ops::Splat(0.0), w, dx);
        vx_t = Ops::Select(Ops::Finite(vx), vx, b.truth_vx);
      } else {
        const LinearLanes<N, R, NW>& p = b.plant;
        CoupledRhs(
            N, R, x, VirtualInputOf(N, R, p.a, x), [&] { return AffineFr(p, x, w); },
            [&] { return AffineFn(p, x, w); }, [&] { return p.g0; }, Ops::Splat(0.0), 0.0, 0.0, dx);
      }
      LateralTruth<Ops>(x, ws, dx[1], vx_t, &truth);
    }
    bool flags = false;
    for (int l = 0; l < W; ++l) {
      if (!alive[l]) continue;
      const size_t L = static_cast<size_t>(l);
      SensorHalves::Front& f = front[L];
      double* state = &s->meas_state[s->stride * L];
      if (b.truth_on_lanes) {
        SensorHalves::SampleFrontGiven(*b.vehicle_sensors[L], LaneOf(truth, l), b.T, u_given[l],
                                       b.noisy[L], &s->rng[L], state, &s->tally[L], &f);
      } else {
        double xs[N + 1];
        for (int i = 0; i < N; ++i) xs[i] = x[i][l];
        xs[N] = vx[l];
        SensorHalves::SampleFront(*b.vehicle_sensors[L], t, b.T, xs, w, u_given[l], b.noisy[L],
                                  &s->rng[L], state, &s->tally[L], &f);
      }
      SetLane(&kin, l, f.kf);
      if (!flags) {  // the same at every lane (one camera clock, one filter timing)
        kin.capture = f.kf.capture;
        kin.deliver = f.kf.deliver;
        flags = true;
      }
    }
    // Each lane's discrete model at its speed: its grid rows gathered when its cell changes
    // (rarely: the filter's speed is low-passed), interpolated on the lanes.
    auto interpolate = [&](const V& v, V* A, V* B, V* Q) __attribute__((always_inline)) {
      constexpr int kRow = LateralKalman::kGridRow;
      double f[W];
      for (int l = 0; l < W; ++l) {
        const double *r0 = nullptr, *r1 = nullptr;
        b.vehicle_sensors[static_cast<size_t>(l)]->kalman()->InterpolationRows(v[l], &r0, &r1,
                                                                               &f[l]);
        if (r0 == s->cell[static_cast<size_t>(l)]) continue;  // r1 follows from r0
        s->cell[static_cast<size_t>(l)] = r0;
        for (int i = 0; i < kRow; ++i) {
          s->gathered[i][l] = r0[i];
          s->gathered[kRow + i][l] = r1[i] - r0[i];
        }
      }
      const V fv = {f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7]};
      const V* d = s->gathered + kRow;
      InterpolateGrid(
          s->gathered, fv, [d](int i) __attribute__((always_inline)) { return d[i]; }, A, B, Q);
    };
    LateralKalmanOutputT<V> kout;
    LateralKalmanStep<Ops>(b.kalman, interpolate, kin, &s->ks, &kout);
    for (int l = 0; l < W; ++l) {
      if (!alive[l]) continue;
      const size_t L = static_cast<size_t>(l);
      const LateralKalman::Estimate est = LaneOf(kout, l);
      double ym[N], cw[NW], cw_dot[NW];
      SensorHalves::SampleBack(*b.vehicle_sensors[L], front[L], &est, b.T,
                               &s->meas_state[s->stride * L], ym, cw, cw_dot);
      SetLanes<N, NW>(l, ym, cw, cw_dot, y, wc, wc_dot);
    }
  }
}

// 1. Sensors at sample k: a measurement model lane by lane (the vehicle's behind the filters on
//    the lanes), or sample-and-hold of the plant's output plus seeded noise (sensor_noise.h).
template <int N, int R, int NW>
BSTUNE_LANES void SenseLanes(const Batch<N, R, NW>& b, int k, double t, const double* w, M alive,
                             const V* x, const V& vx, const V& u_given, LaneRuns<N, R, NW>* s, V* y,
                             V* wc, V* wc_dot) {
  constexpr int kW = NW > 0 ? NW : 1;
  if (b.kalman_lanes) {
    SenseBehindFilters(b, t, w, alive, x, vx, u_given, s, y, wc, wc_dot);
  } else if (b.measured) {
    for (int l = 0; l < W; ++l) {
      if (!alive[l]) continue;
      const size_t L = static_cast<size_t>(l);
      double xs[N + 1], ym[N], cw[kW], cw_dot[kW];
      for (int i = 0; i < N; ++i) xs[i] = x[i][l];
      xs[N] = vx[l];
      b.meas[L]->Sample(t, b.T, xs, w, u_given[l], b.noisy[L], &s->rng[L],
                        &s->meas_state[s->stride * L], ym, cw, cw_dot, &s->tally[L]);
      SetLanes<N, NW>(l, ym, cw, cw_dot, y, wc, wc_dot);
    }
  } else if (k % b.sensor_every == 0) {
    for (int i = 0; i < N; ++i) y[i] = x[i];
    for (int l = 0; l < W; ++l) {
      const size_t L = static_cast<size_t>(l);
      if (!b.noisy[L] || !alive[l]) continue;
      double yl[N];
      for (int i = 0; i < N; ++i) yl[i] = y[i][l];
      AddSensorNoise(N, b.noise_std[L].data(), &s->rng[L], yl, &s->tally[L]);
      for (int i = 0; i < N; ++i) y[i][l] = yl[i];
    }
  }
}

// 2. The controller (the proposed one or a baseline) once it is active, else the open-loop input;
//    *finite: the lanes whose output is finite.
template <int N, int R, int NW>
BSTUNE_LANES V ControlLanes(const Batch<N, R, NW>& b, const LaneModel<N, R, NW>& model, double t,
                            const double* y_d, const V* y, const V* wc, const V* wc_dot,
                            BacksteppingStateT<V>* ctl, BaselineStateT<V>* base, M* finite) {
  *finite = Ops::SplatMask(-1);
  if (!ControllerActive(t, b.controller_start, b.T)) {
    V u = Ops::Splat(0.0);
    for (int l = 0; l < W; ++l) {
      const TimeSignal* open = b.open_loop[static_cast<size_t>(l)];
      u[l] = open->empty() ? 0.0 : open->Value(t);
    }
    return u;
  }
  if (IsBackstepping(b.kind)) {
    const StepConstantsT<V> k{&b.rates,    b.ctl_u_min, b.ctl_u_max,  b.d1_hat0,  b.d2_hat0,
                              b.alpha_tau, b.T,         kNoRateLimit, b.observer, b.s2d};
    StepOutputT<V, M, R> out;
    Step<Ops>(model, k, {t, y, wc, wc_dot, y_d}, ctl, &out,
              [](const V&) { return Ops::Splat(0.0); });  // no levant source on lanes
    *finite = out.finite;
    return out.u;
  }
  const BaselineConstantsT<V> k{b.lqr_k,   b.pid_sign, b.smc_c,     b.ctl_u_min, b.ctl_u_max,
                                b.kind,    b.pid_kp,   b.pid_ki,    b.pid_kd,    b.smc_k,
                                b.smc_phi, b.T,        kNoRateLimit};
  V diag[N + 2];
  return BaselineStep<Ops, N>(
      N, R, k, y, y_d, [&] { return model.Sample(y, wc, t); }, base, diag, finite);
}

// 4. The actuator and the plant over sample k's period: RK4 sub-steps (rk4.h) with the lag's exact
//    response to the command (the braked plant's speed ≥ 0 after the period, as its Integrate).
template <int N, int R, int NW>
BSTUNE_LANES void AdvanceLanes(const Batch<N, R, NW>& b, int k, const V& u_target, const V& u_start,
                               V* x, V* vx) {
  const double* stages = b.table->w_stage.data() + static_cast<size_t>(3 * NW) * (k * b.substeps);
  for (int j = 0; j < b.substeps; ++j) {
    V ua[3];  // the input at the sub-step's start, midpoint and end
    for (int st = 0; st < 3; ++st) {
      V decay;
      std::memcpy(&decay, &b.decay[static_cast<size_t>((3 * j + st) * W)], sizeof decay);
      ua[st] = Ops::Select(b.lagged, LaggedInput(u_target, u_start, decay), u_target);
    }
    const double* w_at[3] = {stages + (3 * j) * NW, stages + (3 * j + 1) * NW,
                             stages + (3 * j + 2) * NW};
    const int at[4] = {0, 1, 1, 2};  // Rk4Step's stages: start, midpoint twice, end
    V k1[5], k2[5], k3[5], k4[5], tmp[5];
    if constexpr (N == 4 && R == 2 && NW == 2) {
      if (b.braked) {
        V z[5] = {x[0], x[1], x[2], x[3], *vx};
        Rk4Step(5, b.h, z, k1, k2, k3, k4, tmp, [&](int stage, const V* xs, V* dx) {
          BrakingLateralRhs<Ops>(b.br_ref, b.br_vx_ref, b.br_mass, xs, ua[at[stage]],
                                 w_at[at[stage]], dx);
        });
        for (int i = 0; i < 4; ++i) x[i] = z[i];
        *vx = j + 1 == b.substeps ? Ops::Select(z[4] < 0.0, Ops::Splat(0.0), z[4]) : z[4];
        continue;
      }
    }
    const LinearLanes<N, R, NW>& p = b.plant;
    Rk4Step(N, b.h, x, k1, k2, k3, k4, tmp, [&](int stage, const V* xs, V* dx) {
      const double* ws = w_at[at[stage]];
      CoupledRhs(
          N, R, xs, VirtualInputOf(N, R, p.a, xs), [&] { return AffineFr(p, xs, ws); },
          [&] { return AffineFn(p, xs, ws); }, [&] { return p.g0; }, ua[at[stage]], kNoDisturbance,
          kNoDisturbance, dx);  // none: LockstepUnsupported
    });
  }
}

template <int N, int R, int NW>
BSTUNE_LANES void RunBatch(const Batch<N, R, NW>& b, std::span<RunResult> results) {
  constexpr int kW = NW > 0 ? NW : 1;
  const SignalTable& table = *b.table;
  const double T = b.T;
  const V zero = Ops::Splat(0.0);
  LaneRuns<N, R, NW> s;
  StartLanes(b, &s);
  // The plant (vx: the braked plant's fifth state), what the controller measures, the controllers'
  // states, the actuator (its output, and the clamped command of the period that ends now), the
  // metrics and Σ(u − u_clean)² of a noisy lane: the loop's own, in registers.
  V x[N], vx = b.vx0, y[N], wc[kW], wc_dot[kW];
  for (int i = 0; i < N; ++i) x[i] = b.x0[i], y[i] = zero;
  BacksteppingStateT<V> ctl;  // zeros, not started (field by field: the loop keeps it in
  ctl.started = false;        // registers, which a memset of it would prevent)
  ctl.e0 = ctl.xi1 = ctl.xi2 = ctl.phi2 = ctl.s2d_prev = ctl.s2d_dot_filtered = zero;
  ctl.e1_prev = ctl.xr_prev = ctl.xn_prev = ctl.drift1_prev = ctl.fn_prev = ctl.g_prev = zero;
  ctl.u_prev = zero;
  BaselineStateT<V> base;
  base.started = false;
  base.e0 = base.e1_prev = base.u_prev = zero;
  V u_act = zero, u_given = zero, du_sq = zero;
  MetricsTallyT<V, M> metrics;
  ResetTally(&metrics, zero, Ops::SplatMask(0));
  const LaneModel<N, R, NW> model{b.model};
  M alive = b.used;
  for (int k = 0; k < b.samples; ++k) {
    const double t = SampleTime(k, T);
    const double* w = table.w_sample.data() + static_cast<size_t>(2 * NW) * k;  // w, then ẇ
    const double* y_d = table.reference.data() + static_cast<size_t>(table.num_reference) * k;
    for (int i = 0; i < NW; ++i) {
      wc[i] = Ops::Splat(w[i]);
      wc_dot[i] = Ops::Splat(w[NW + i]);
    }
    SenseLanes(b, k, t, w, alive, x, vx, u_given, &s, y, wc, wc_dot);  // 1.
    M finite;
    const V u = ControlLanes(b, model, t, y_d, y, wc, wc_dot, &ctl, &base, &finite);  // 2.
    const M failed = alive & ~(finite & Ops::Finite(u));
    EndLanes(failed, "controller output not finite", &s);
    alive &= ~failed;
    if (!Ops::Any(alive)) break;
    // The noise amplification's Σ(u − u_clean)² over the samples both runs have.
    for (int l = 0; l < W; ++l) {
      const int c = b.clean_lane[static_cast<size_t>(l)];
      if (c < 0 || !alive[l] || !alive[c]) continue;
      double d = du_sq[l];
      AddInputDifference(u[l], u[c], &d);
      du_sq[l] = d;
    }
    // 3. Record: the metrics with the true e₁.
    struct {
      double t;
      V e1, u;
      double hold_s;
    } sample{t, x[0] - y_d[0], u, k + 1 < b.samples ? T : 0.0};
    AddMetricsSample<Ops, true>(b.metrics, b.met_u_min, b.met_u_max, sample, alive, &metrics);
    for (int l = 0; l < W; ++l) {
      if (!alive[l]) continue;
      s.end[static_cast<size_t>(l)].samples = k + 1;
      s.end[static_cast<size_t>(l)].t_end = t;
    }
    if (k + 1 == b.samples) break;
    // 4. Actuator and plant.
    const V u_target = Ops::Clamp(u, b.act_u_min, b.act_u_max);
    AdvanceLanes(b, k, u_target, u_act, x, &vx);
    u_act = Ops::Select(b.lagged, LaggedInput(u_target, u_act, b.decay_T), u_target);
    u_given = u_target;
    // 5. Divergence.
    M within = Ops::SplatMask(-1);
    for (int i = 0; i < N; ++i) within &= Ops::Abs(x[i]) <= b.state_limit;  // also NaN
    if (b.braked) within &= Ops::Abs(vx) <= b.state_limit;
    EndLanes(alive & ~within, "state not finite or beyond divergence.state_limit", &s);
    alive &= within;
    if (!Ops::Any(alive)) break;
  }
  FinishLanes(b, s, metrics, du_sq, results);
}

// This instruction set's entry point.
template <int N, int R, int NW>
BSTUNE_ISA_TARGET void Kernel(const Batch<N, R, NW>& b, std::span<RunResult> results) {
  RunBatch<N, R, NW>(b, results);
}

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
    std::array<VehicleSensors::Front, W> front;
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
        CoupledRhs(N, R, x, AffineFr(p, x, w), VirtualInputOf(N, R, p.a, x), AffineFn(p, x, w),
                   p.g0, Ops::Splat(0.0), 0.0, 0.0, dx);
      }
      LateralTruth<Ops>(x, ws, dx[1], vx_t, &truth);
    }
    bool flags = false;
    for (int l = 0; l < W; ++l) {
      if (!alive[l]) continue;
      const size_t L = static_cast<size_t>(l);
      VehicleSensors::Front& f = front[L];
      double* state = &s->meas_state[s->stride * L];
      if (b.truth_on_lanes) {
        b.vehicle_sensors[L]->SampleFrontGiven(LaneOf(truth, l), b.T, u_given[l], b.noisy[L],
                                               &s->rng[L], state, &s->tally[L], &f);
      } else {
        double xs[N + 1];
        for (int i = 0; i < N; ++i) xs[i] = x[i][l];
        xs[N] = vx[l];
        b.vehicle_sensors[L]->SampleFront(t, b.T, xs, w, u_given[l], b.noisy[L], &s->rng[L], state,
                                          &s->tally[L], &f);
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
      b.vehicle_sensors[L]->SampleBack(front[L], &est, b.T, &s->meas_state[s->stride * L], ym, cw,
                                       cw_dot);
      SetLanes<N, NW>(l, ym, cw, cw_dot, y, wc, wc_dot);
    }
  }
}

template <int N, int R, int NW>
BSTUNE_LANES void RunBatch(const Batch<N, R, NW>& b, std::span<RunResult> results) {
  constexpr int kW = NW > 0 ? NW : 1;
  const SignalTable& table = *b.table;
  const double T = b.T, h = b.h;
  const int S = b.substeps;
  const V zero = Ops::Splat(0.0);
  LaneRuns<N, R, NW> s;
  StartLanes(b, &s);
  // The plant (vx: the braked plant's fifth state), what the controller measures, the controllers'
  // states, the actuator (its output, and the clamped command of the period that ends now), the
  // metrics and Σ(u − u_clean)² of a noisy lane.
  V x[N], vx = b.vx0, y[N], wc[kW], wc_dot[kW];
  for (int i = 0; i < N; ++i) x[i] = b.x0[i], y[i] = zero;
  BacksteppingStateT<V> ctl;
  std::memset(&ctl, 0, sizeof ctl);  // zeros, not started
  BaselineStateT<V> base;
  std::memset(&base, 0, sizeof base);
  V u_act = zero, u_given = zero, du_sq = zero;
  MetricsTallyT<V, M> metrics;
  ResetTally(&metrics, zero, Ops::SplatMask(0));
  const LaneModel<N, R, NW> model{b.model};
  const StepConstantsT<V> ctl_k{
      &b.rates,   b.ctl_u_min, b.ctl_u_max, b.d1_hat0,
      b.d2_hat0,  b.alpha_tau, T,           std::numeric_limits<double>::infinity(),
      b.observer, b.s2d};
  const BaselineConstantsT<V> base_k{b.lqr_k,
                                     b.pid_sign,
                                     b.smc_c,
                                     b.ctl_u_min,
                                     b.ctl_u_max,
                                     b.kind,
                                     b.pid_kp,
                                     b.pid_ki,
                                     b.pid_kd,
                                     b.smc_k,
                                     b.smc_phi,
                                     T,
                                     std::numeric_limits<double>::infinity()};
  M alive = b.used;
  for (int k = 0; k < b.samples; ++k) {
    const double t = SampleTime(k, T);
    const double* w = table.w_sample.data() + static_cast<size_t>(2 * NW) * k;  // w, then ẇ
    const double* y_d = table.reference.data() + static_cast<size_t>(table.num_reference) * k;
    for (int i = 0; i < NW; ++i) {
      wc[i] = Ops::Splat(w[i]);
      wc_dot[i] = Ops::Splat(w[NW + i]);
    }
    // 1. Sensors: a measurement model lane by lane, or sample-and-hold of the plant's output plus
    //    seeded noise (sensor_noise.h).
    if (b.kalman_lanes) {
      SenseBehindFilters(b, t, w, alive, x, vx, u_given, &s, y, wc, wc_dot);
    } else if (b.measured) {
      for (int l = 0; l < W; ++l) {
        if (!alive[l]) continue;
        const size_t L = static_cast<size_t>(l);
        double xs[N + 1], ym[N], cw[kW], cw_dot[kW];
        for (int i = 0; i < N; ++i) xs[i] = x[i][l];
        xs[N] = vx[l];
        b.meas[L]->Sample(t, T, xs, w, u_given[l], b.noisy[L], &s.rng[L],
                          &s.meas_state[s.stride * L], ym, cw, cw_dot, &s.tally[L]);
        SetLanes<N, NW>(l, ym, cw, cw_dot, y, wc, wc_dot);
      }
    } else if (k % b.sensor_every == 0) {
      for (int i = 0; i < N; ++i) y[i] = x[i];
      for (int l = 0; l < W; ++l) {
        const size_t L = static_cast<size_t>(l);
        if (!b.noisy[L] || !alive[l]) continue;
        double yl[N];
        for (int i = 0; i < N; ++i) yl[i] = y[i][l];
        AddSensorNoise(N, b.noise_std[L].data(), &s.rng[L], yl, &s.tally[L]);
        for (int i = 0; i < N; ++i) y[i][l] = yl[i];
      }
    }

    // 2. The controller, or the open-loop input.
    V u;
    M finite = Ops::SplatMask(-1);
    const bool active = ControllerActive(t, b.controller_start, T);
    if (active && IsBackstepping(b.kind)) {
      StepOutputT<V, M, R> out;
      Step<Ops>(model, ctl_k, {t, y, wc, wc_dot, y_d}, &ctl, &out,
                [](const V&) { return Ops::Splat(0.0); });  // no levant source on lanes
      u = out.u;
      finite = out.finite;
    } else if (active) {
      V diag[N + 2];
      u = BaselineStep<Ops, N>(
          N, R, base_k, y, y_d, [&] { return model.Sample(y, wc, t); }, &base, diag, &finite);
    } else {
      u = zero;
      for (int l = 0; l < W; ++l) {
        const TimeSignal* open = b.open_loop[static_cast<size_t>(l)];
        u[l] = open->empty() ? 0.0 : open->Value(t);
      }
    }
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

    // 4. Actuator and plant: RK4 sub-steps (rk4.h) with the lag's exact response to the command.
    const V u_target = Ops::Clamp(u, b.act_u_min, b.act_u_max);
    const V u_start = u_act;
    const double* stages = table.w_stage.data() + static_cast<size_t>(3 * NW) * (k * S);
    for (int j = 0; j < S; ++j) {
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
        if (b.braked) {  // and after the segment, BrakingLateralPlant::Integrate's v_x ≥ 0
          V z[5] = {x[0], x[1], x[2], x[3], vx};
          Rk4Step(5, h, z, k1, k2, k3, k4, tmp, [&](int stage, const V* xs, V* dx) {
            BrakingLateralRhs<Ops>(b.br_ref, b.br_vx_ref, b.br_mass, xs, ua[at[stage]],
                                   w_at[at[stage]], dx);
          });
          for (int i = 0; i < 4; ++i) x[i] = z[i];
          vx = j + 1 == S ? Ops::Select(z[4] < 0.0, zero, z[4]) : z[4];
          continue;
        }
      }
      const LinearLanes<N, R, NW>& p = b.plant;
      const DisturbanceParts none{0.0, 0.0};  // no disturbances (LockstepUnsupported)
      Rk4Step(N, h, x, k1, k2, k3, k4, tmp, [&](int stage, const V* xs, V* dx) {
        const double* ws = w_at[at[stage]];
        CoupledRhs(N, R, xs, AffineFr(p, xs, ws), VirtualInputOf(N, R, p.a, xs),
                   AffineFn(p, xs, ws), p.g0, ua[at[stage]], none, none, dx);
      });
    }
    u_act = Ops::Select(b.lagged, LaggedInput(u_target, u_start, b.decay_T), u_target);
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

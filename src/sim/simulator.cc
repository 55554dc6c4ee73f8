#include "bstune/sim/simulator.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace bstune {

const char* ToString(RunStatus status) {
  switch (status) {
    case RunStatus::kCompleted:
      return "completed";
    case RunStatus::kDiverged:
      return "diverged";
  }
  return "?";
}

bool Scenario::HasNoise() const {
  if (measurement) return measurement->HasNoise();
  return std::any_of(sensors.noise_std.begin(), sensors.noise_std.end(),
                     [](double s) { return s > 0.0; });
}

ControllerSpec Scenario::Controller() const {
  ControllerSpec spec;
  spec.kind = controller_kind;
  spec.observer = observer;
  spec.gains = gains;
  spec.baseline = baseline;
  return spec;
}

void Scenario::Validate() const {
  if (!plant) throw ConfigError("plant: missing");
  if (!model) throw ConfigError("model: missing");
  const int n = model->n();
  if (plant->num_outputs() != n) {
    throw ConfigError("model: the controller's model has n = " + std::to_string(n) +
                      " but the plant outputs " + std::to_string(plant->num_outputs()) +
                      " model coordinates");
  }
  if (static_cast<int>(w.size()) != plant->num_w()) {
    throw ConfigError("w: the plant reads " + std::to_string(plant->num_w()) +
                      " exogenous signals (got " + std::to_string(w.size()) + ")");
  }
  if (measurement) {
    if (measurement->num_x() != n) {
      throw ConfigError("sensors: measure " + std::to_string(measurement->num_x()) +
                        " states but the model has n = " + std::to_string(n));
    }
    if (measurement->num_w() != model->num_w()) {
      throw ConfigError("sensors: measure " + std::to_string(measurement->num_w()) +
                        " exogenous signals but the model reads " + std::to_string(model->num_w()));
    }
  } else if (plant->num_w() != model->num_w()) {
    throw ConfigError("w: the plant reads " + std::to_string(plant->num_w()) +
                      " exogenous signals, the model " + std::to_string(model->num_w()));
  }
  if (!std::isfinite(controller_start_s) || controller_start_s < 0.0) {
    throw ConfigError("controller.start_s: must be finite and >= 0");
  }
  if (static_cast<int>(x0.size()) != plant->num_states()) {
    throw ConfigError("initial_state: needs " + std::to_string(plant->num_states()) +
                      " entries (got " + std::to_string(x0.size()) + ")");
  }
  for (size_t i = 0; i < x0.size(); ++i) {
    if (!std::isfinite(x0[i])) {
      throw ConfigError("initial_state[" + std::to_string(i) + "]: not finite");
    }
  }
  const TimingConfig& tm = timing;
  if (!std::isfinite(tm.duration_s) || tm.duration_s <= 0.0) {
    throw ConfigError("timing.duration_s: must be finite and > 0");
  }
  if (!std::isfinite(tm.controller_period_s) || tm.controller_period_s <= 0.0) {
    throw ConfigError("timing.controller_period_s: must be finite and > 0");
  }
  if (tm.controller_period_s > tm.duration_s) {
    throw ConfigError("timing.controller_period_s: longer than the duration");
  }
  if (tm.duration_s / tm.controller_period_s > 5e7) {
    throw ConfigError("timing.duration_s: more than 5e7 controller samples");
  }
  if (tm.plant_substeps < 1 || tm.plant_substeps > 10000) {
    throw ConfigError("timing.plant_substeps: must be in [1, 10000]");
  }
  if (!sensors.noise_std.empty() && static_cast<int>(sensors.noise_std.size()) != n) {
    throw ConfigError("sensors.noise_std: needs n = " + std::to_string(n) + " entries (got " +
                      std::to_string(sensors.noise_std.size()) + ")");
  }
  for (size_t i = 0; i < sensors.noise_std.size(); ++i) {
    if (!std::isfinite(sensors.noise_std[i]) || sensors.noise_std[i] < 0.0) {
      throw ConfigError("sensors.noise_std[" + std::to_string(i) + "]: must be finite and >= 0");
    }
  }
  if (!std::isfinite(sensors.latency_s) || sensors.latency_s < 0.0 || sensors.latency_s > 10.0) {
    throw ConfigError("sensors.latency_s: must be in [0, 10] s");
  }
  if (!std::isfinite(sensors.period_s) || sensors.period_s < 0.0) {
    throw ConfigError("sensors.period_s: must be finite and >= 0");
  }
  if (std::isnan(actuator.u_min) || std::isnan(actuator.u_max) ||
      !(actuator.u_min < actuator.u_max)) {
    throw ConfigError("actuator: need u_min < u_max");
  }
  if (!std::isfinite(actuator.lag_s) || actuator.lag_s < 0.0) {
    throw ConfigError("actuator.lag_s: must be finite and >= 0");
  }
  if (!(divergence.state_limit > 0.0)) {
    throw ConfigError("divergence.state_limit: must be > 0");
  }
  if (tm.mode == SimulationMode::kContinuous) {
    if (measurement) throw ConfigError("sensors: a sensor model needs the sampled mode");
    if (!controller_enabled || controller_start_s > 0.0) {
      throw ConfigError("controller: continuous mode needs the controller active from t = 0");
    }
    if (HasNoise()) throw ConfigError("sensors.noise_std: not available in continuous mode");
    if (sensors.latency_s > 0.0) {
      throw ConfigError("sensors.latency_s: not available in continuous mode");
    }
    if (actuator.lag_s > 0.0) throw ConfigError("actuator.lag_s: not available in continuous mode");
    if (gains.s2d.kind == S2dSourceKind::kDifference && !(gains.s2d.tau > 0.0)) {
      throw ConfigError(
          "controller.gains.s2d.tau: the difference source needs tau > 0 in continuous mode "
          "(it becomes the filtered derivative s/(tau s + 1))");
    }
  }
}

Simulator::Simulator(Scenario scenario) : scenario_(std::move(scenario)) {
  scenario_.Validate();
  n_ = scenario_.model->n();
  r_ = scenario_.model->r();
  num_states_ = scenario_.plant->num_states();
  scenario_.metrics.u_min = scenario_.actuator.u_min;
  scenario_.metrics.u_max = scenario_.actuator.u_max;
  controller_ = MakeController(scenario_.Controller());
  const double T = scenario_.timing.controller_period_s;
  num_samples_ = static_cast<int>(std::llround(scenario_.timing.duration_s / T)) + 1;
  const double h = T / scenario_.timing.plant_substeps;
  latency_steps_ = static_cast<int>(std::llround(scenario_.sensors.latency_s / h));
  sensor_every_ = scenario_.sensors.period_s > 0.0
                      ? std::max(1, static_cast<int>(std::llround(scenario_.sensors.period_s / T)))
                      : 1;
  has_noise_ = scenario_.HasNoise();
  // The measured states differ from the true ones (and are written to the trace) with a sensor
  // model, noise, latency or a slower sensor.
  has_measured_columns_ =
      scenario_.measurement || has_noise_ || latency_steps_ > 0 || sensor_every_ > 1;
  num_plant_columns_ = static_cast<int>(scenario_.plant->StateNames().size());
  if (num_plant_columns_ != 0 && num_plant_columns_ != num_states_) {
    throw ConfigError("plant: StateNames() must name every state or none");
  }
  num_extra_columns_ =
      scenario_.measurement ? static_cast<int>(scenario_.measurement->TraceColumns().size()) : 0;
}

std::vector<std::string> Simulator::TraceColumns() const {
  std::vector<std::string> c = {"t"};
  for (int i = 1; i <= n_; ++i) c.push_back("x" + std::to_string(i));
  for (const char* name :
       {"y_d", "e1", "u", "d1", "d1_hat", "d2", "d2_hat", "s1", "s2", "s2d", "z2", "e0"}) {
    c.emplace_back(name);
  }
  for (int i = 2; i <= r_; ++i) c.push_back("e" + std::to_string(i));
  for (const char* name : {"s2d_dot", "phi1", "phi2", "u_applied"}) c.emplace_back(name);
  for (size_t i = 0; i < scenario_.w.size(); ++i) {
    c.push_back(i < scenario_.w_names.size() ? scenario_.w_names[i] : "w" + std::to_string(i + 1));
  }
  const MeasurementModel* m = scenario_.measurement.get();
  if (m) {
    for (const std::string& name : m->w_names()) c.push_back(name);
  }
  if (has_measured_columns_) {
    for (int i = 1; i <= n_; ++i) c.push_back("x" + std::to_string(i) + "_meas");
  }
  if (m) {
    for (const std::string& name : m->TraceColumns()) c.push_back(name);
  }
  for (const std::string& name : scenario_.plant->StateNames()) c.push_back(name);
  return c;
}

Simulator::Workspace Simulator::MakeWorkspace(bool with_trace) const {
  Workspace ws;
  const int total = num_states_ + (scenario_.timing.mode == SimulationMode::kContinuous
                                       ? BacksteppingController::kNumContinuousStates
                                       : 0);
  for (auto* v : {&ws.state, &ws.k1, &ws.k2, &ws.k3, &ws.k4, &ws.tmp}) {
    AssignPadded(v, static_cast<size_t>(total));
  }
  for (auto* v : {&ws.y_true, &ws.y_meas, &ws.y_sampled, &ws.noise}) {
    AssignPadded(v, static_cast<size_t>(n_));
  }
  AssignPadded(&ws.latency_ring, static_cast<size_t>(latency_steps_ + 1) * n_);
  AssignPadded(&ws.w, std::max<size_t>(1, scenario_.w.size()));
  AssignPadded(&ws.w_dot, std::max<size_t>(1, scenario_.w.size()));
  const size_t cw = static_cast<size_t>(std::max(1, scenario_.model->num_w()));
  AssignPadded(&ws.cw, cw);
  AssignPadded(&ws.cw_dot, cw);
  if (scenario_.measurement) {
    AssignPadded(&ws.meas_state,
                 static_cast<size_t>(std::max(1, scenario_.measurement->state_size())));
    AssignPadded(&ws.meas_columns, static_cast<size_t>(std::max(1, num_extra_columns_)));
  }
  AssignPadded(&ws.u_samples, static_cast<size_t>(num_samples_));
  ws.rk4.Resize(num_states_, static_cast<int>(scenario_.w.size()));
  std::vector<std::string> columns = TraceColumns();
  const double bytes = static_cast<double>(num_samples_) * columns.size() * sizeof(double);
  if (with_trace && bytes > 4.0 * (1 << 30)) {
    throw ConfigError("timing.duration_s: the trace would need " +
                      std::to_string(bytes / (1 << 30)) +
                      " GiB; shorten the run or raise controller_period_s");
  }
  ws.trace.Reset(std::move(columns), with_trace ? num_samples_ : 0);
  return ws;
}

void Simulator::EvaluateW(double t, Workspace* ws) const {
  for (size_t i = 0; i < scenario_.w.size(); ++i) {
    double v[2];
    scenario_.w[i].Evaluate(t, 1, v);
    ws->w[i] = v[0];
    ws->w_dot[i] = v[1];
  }
}

void Simulator::EvaluateReference(double t, double* y) const {
  scenario_.reference.Evaluate(t, r_ + 1, y);
}

namespace {

bool AllFiniteWithin(const double* x, int size, double limit) {
  for (int i = 0; i < size; ++i) {
    if (!(std::abs(x[i]) <= limit)) return false;  // also catches NaN
  }
  return true;
}

// What one trace row holds besides the controller's output.
struct RowData {
  double t;
  const double* x_true;  // model coordinates
  int n, r;
  const double* y_d;
  double u_applied;
  double d1, d2;
  const double* w;  // the plant's exogenous signals
  int num_w;
  const double* cw;  // the controller's measured w (sensor model only)
  int num_cw;
  const double* y_meas;
  bool measured;
  const double* extra;  // sensor model columns
  int num_extra;
  const double* plant_x;  // the plant's own states
  int num_plant;
};

void WriteRow(double* row, const RowData& d, const BacksteppingController::Output& out) {
  int c = 0;
  row[c++] = d.t;
  for (int i = 0; i < d.n; ++i) row[c++] = d.x_true[i];
  row[c++] = d.y_d[0];
  row[c++] = d.x_true[0] - d.y_d[0];
  row[c++] = out.u;
  row[c++] = d.d1;
  row[c++] = out.d1_hat;
  row[c++] = d.d2;
  row[c++] = out.d2_hat;
  row[c++] = out.s1;
  row[c++] = out.s2;
  row[c++] = out.s2d;
  row[c++] = out.z2;
  row[c++] = out.e[0];
  for (int i = 2; i <= d.r; ++i) row[c++] = out.e[i];
  row[c++] = out.s2d_dot;
  row[c++] = out.phi1;
  row[c++] = out.phi2;
  row[c++] = d.u_applied;
  for (int i = 0; i < d.num_w; ++i) row[c++] = d.w[i];
  for (int i = 0; i < d.num_cw; ++i) row[c++] = d.cw[i];
  if (d.measured) {
    for (int i = 0; i < d.n; ++i) row[c++] = d.y_meas[i];
  }
  for (int i = 0; i < d.num_extra; ++i) row[c++] = d.extra[i];
  for (int i = 0; i < d.num_plant; ++i) row[c++] = d.plant_x[i];
}

// The controller's output while it is not acting: input from the open-loop signal, the rest NaN.
void InactiveOutput(double u, int r, BacksteppingController::Output* out) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  *out = BacksteppingController::Output{};
  for (int i = 0; i <= r; ++i) out->e[i] = nan;
  out->s1 = out->s2 = out->s2d = out->s2d_dot = out->z2 = nan;
  out->phi1 = out->phi2 = out->d1_hat = out->d2_hat = nan;
  out->u = u;
  out->finite = true;
}

}  // namespace

std::unique_ptr<ControlLaw> Simulator::MakeController(const Gains& gains) const {
  ControllerSpec spec = scenario_.Controller();
  spec.gains = gains;
  return MakeController(spec);
}

std::unique_ptr<ControlLaw> Simulator::MakeController(const ControllerSpec& spec) const {
  ControllerOptions co;
  co.period_s = scenario_.timing.controller_period_s;
  if (scenario_.actuator.controller_knows_limits) {
    co.u_min = scenario_.actuator.u_min;
    co.u_max = scenario_.actuator.u_max;
  }
  co.d1_hat0 = scenario_.d1_hat0;
  co.d2_hat0 = scenario_.d2_hat0;
  if (spec.kind != ControllerKind::kBackstepping &&
      scenario_.timing.mode == SimulationMode::kContinuous) {
    throw ConfigError("timing.mode: the continuous mode runs only the proposed controller (not " +
                      spec.Name() + ")");
  }
  try {
    return MakeControlLaw(*scenario_.model, spec, co);
  } catch (const ConfigError& e) {
    const std::string what = e.what();
    // Gain errors start with the gain's name; model errors with "a:".
    if (what.rfind("a:", 0) == 0) throw ConfigError("model." + what);
    if (what.rfind("period_s", 0) == 0) throw ConfigError("timing.controller_" + what);
    if (what.rfind("u_min", 0) == 0) throw ConfigError("actuator." + what);
    if (spec.kind != ControllerKind::kBackstepping) throw ConfigError("controller." + what);
    throw ConfigError("controller.gains." + what);
  }
}

RunResult Simulator::Run(Workspace* ws, const RunOptions& options) const {
  if (scenario_.timing.mode == SimulationMode::kContinuous) return RunContinuous(ws, options);
  return RunSampled(ws, options);
}

RunResult Simulator::RunSampled(Workspace* ws, const RunOptions& options) const {
  const Scenario& sc = scenario_;
  const Plant& plant = *sc.plant;
  const ControlLaw& ctrl = options.controller ? *options.controller : *controller_;
  const double T = sc.timing.controller_period_s;
  const int substeps = sc.timing.plant_substeps;
  const double h = T / substeps;
  const int N = num_states_;
  const int n = n_;
  const int num_w = static_cast<int>(sc.w.size());
  const double limit = sc.divergence.state_limit;
  const double lag = sc.actuator.lag_s;
  const bool noisy = options.noise && has_noise_;
  const bool amplification = noisy && !options.u_clean.empty();
  ws->rng.Seed(options.seed != 0 ? options.seed : sc.sensors.seed);
  if (options.record_trace) ws->trace.Clear();

  double* x = ws->state.data();
  double* w = ws->w.data();
  for (int i = 0; i < N; ++i) x[i] = sc.x0[i];

  const int ring = latency_steps_ + 1;
  plant.Output(0.0, x, ws->y_true.data());
  if (latency_steps_ > 0) {
    for (int j = 0; j < ring; ++j) {
      for (int i = 0; i < n; ++i) ws->latency_ring[static_cast<size_t>(j) * n + i] = ws->y_true[i];
    }
  }

  ControlLawState cstate;
  ctrl.Reset(&cstate);
  BacksteppingController::Output out;
  std::array<double, kMaxStates + 2> y_d{};
  MetricsAccumulator metrics(sc.metrics);
  double du_sq = 0.0;

  RunResult result;
  double u_act = 0.0;  // actuator output (plant input)
  long substep_index = 0;

  const MeasurementModel* meas = sc.measurement.get();
  if (meas) meas->Reset(ws->meas_state.data());
  const int num_cw = meas ? meas->num_w() : 0;
  const int num_extra = num_extra_columns_;
  const int num_plant_names = num_plant_columns_;
  MeasurementModel::NoiseTally tally;

  for (int k = 0; k < num_samples_; ++k) {
    const double t = k * T;
    plant.Output(t, x, ws->y_true.data());
    EvaluateW(t, ws);  // the plant's exogenous signals at t
    // 1. Sensors.
    if (meas) {
      meas->Sample(t, T, x, w, noisy, &ws->rng, ws->meas_state.data(), ws->y_meas.data(),
                   ws->cw.data(), ws->cw_dot.data(), &tally);
      if (num_extra > 0) meas->TraceValues(ws->meas_state.data(), ws->meas_columns.data());
    } else {
      if (k % sensor_every_ == 0) {
        const double* source = ws->y_true.data();
        if (latency_steps_ > 0) {
          const long idx = std::max<long>(0, substep_index - latency_steps_);
          source = &ws->latency_ring[static_cast<size_t>(idx % ring) * n];
        }
        for (int i = 0; i < n; ++i) ws->y_sampled[i] = source[i];
        if (noisy) {
          for (int i = 0; i < n; ++i) {
            const double sd = sc.sensors.noise_std[i];
            const double v = sd * ws->rng.Normal();
            ws->y_sampled[i] += v;
            if (sd > 0.0) {
              tally.sum_sq += v * v;
              ++tally.count;
            }
          }
        }
      }
      for (int i = 0; i < n; ++i) ws->y_meas[i] = ws->y_sampled[i];
    }

    // 2. Controller (or the open-loop input while it is not acting).
    EvaluateReference(t, y_d.data());
    const bool active = sc.controller_enabled && t >= sc.controller_start_s - 1e-9 * T;
    if (active) {
      BacksteppingController::Input in;
      in.t = t;
      in.x = ws->y_meas.data();
      in.w = meas ? ws->cw.data() : w;
      in.w_dot = meas ? ws->cw_dot.data() : ws->w_dot.data();
      in.y_d = y_d.data();
      ctrl.Step(in, &cstate, &out);
    } else {
      InactiveOutput(sc.open_loop_u.empty() ? 0.0 : sc.open_loop_u.Value(t), r_, &out);
    }
    if (!out.finite || !std::isfinite(out.u)) {
      result.status = RunStatus::kDiverged;
      result.reason = "controller output not finite";
      break;
    }
    const double u_cmd = out.u;
    if (options.store_u) ws->u_samples[static_cast<size_t>(k)] = u_cmd;
    if (amplification && k < static_cast<int>(options.u_clean.size())) {
      const double du = u_cmd - options.u_clean[static_cast<size_t>(k)];
      du_sq += du * du;
    }

    // 3. Record.
    double d1, d2;
    plant.Disturbances(t, x, &d1, &d2);
    if (options.record_trace) {
      if (double* row = ws->trace.AppendRow()) {
        const RowData rd{t,
                         ws->y_true.data(),
                         n,
                         r_,
                         y_d.data(),
                         u_act,
                         d1,
                         d2,
                         w,
                         num_w,
                         ws->cw.data(),
                         num_cw,
                         ws->y_meas.data(),
                         has_measured_columns_,
                         ws->meas_columns.data(),
                         num_extra,
                         x,
                         num_plant_names};
        WriteRow(row, rd, out);
      }
    }
    MetricsSample sample;
    sample.t = t;
    sample.e1 = ws->y_true[0] - y_d[0];
    sample.u = u_cmd;
    sample.hold_s = k + 1 < num_samples_ ? T : 0.0;
    sample.z2 = out.z2;
    sample.d1 = d1;
    sample.d1_hat = out.d1_hat;
    sample.d2 = d2;
    sample.d2_hat = out.d2_hat;
    if (n >= 3) sample.x3 = ws->y_true[2];
    sample.speed = plant.ForwardSpeed(x);
    metrics.Add(sample);
    result.samples = k + 1;
    result.t_end = t;
    if (k + 1 == num_samples_) break;

    // 4. Actuator and plant, RK4 sub-steps (one call per period unless the latency buffer
    //    needs every sub-step's output).
    Rk4Segment seg;
    seg.h = h;
    seg.input.u_target = std::clamp(u_cmd, sc.actuator.u_min, sc.actuator.u_max);
    seg.input.u_start = u_act;
    seg.input.lag_s = lag;
    seg.w = num_w > 0 ? &sc.w : nullptr;
    if (latency_steps_ == 0) {
      seg.t0 = t;
      seg.steps = substeps;
      plant.Integrate(seg, x, &ws->rk4);
      substep_index += substeps;
    } else {
      seg.steps = 1;
      for (int j = 0; j < substeps; ++j) {
        seg.t0 = t + j * h;
        seg.tau0 = j * h;
        plant.Integrate(seg, x, &ws->rk4);
        ++substep_index;
        plant.Output(t + (j + 1) * h, x,
                     &ws->latency_ring[static_cast<size_t>(substep_index % ring) * n]);
      }
    }
    u_act = seg.input.At(T);

    // 5. Divergence.
    if (!AllFiniteWithin(x, N, limit)) {
      result.status = RunStatus::kDiverged;
      result.reason = "state not finite or beyond divergence.state_limit";
      break;
    }
  }
  result.metrics = metrics.Finish();
  if (noisy && tally.count > 0) {
    result.metrics.noise_rms = std::sqrt(tally.sum_sq / static_cast<double>(tally.count));
  }
  if (amplification && tally.count > 0 && result.samples > 0) {
    result.metrics.du_rms = std::sqrt(du_sq / result.samples);
    result.metrics.noise_amplification = result.metrics.du_rms / result.metrics.noise_rms;
  }
  return result;
}

RunResult Simulator::RunContinuous(Workspace* ws, const RunOptions& options) const {
  const Scenario& sc = scenario_;
  const Plant& plant = *sc.plant;
  // The continuous mode runs only the proposed controller (MakeController checks it).
  const BacksteppingController& ctrl =
      *(options.controller ? *options.controller : *controller_).backstepping();
  const double T = sc.timing.controller_period_s;
  const int substeps = sc.timing.plant_substeps;
  const double h = T / substeps;
  const int N = num_states_;
  const int M = N + BacksteppingController::kNumContinuousStates;
  const int n = n_;
  const int num_w = static_cast<int>(sc.w.size());
  const double limit = sc.divergence.state_limit;
  if (options.record_trace) ws->trace.Clear();

  double* s = ws->state.data();
  double* tmp = ws->tmp.data();
  double* w = ws->w.data();
  for (int i = 0; i < N; ++i) s[i] = sc.x0[i];
  std::array<double, kMaxStates + 2> y_d{};
  std::array<double, kMaxStates> y{};
  BacksteppingController::Output out;

  auto make_input = [&](double t, const double* state) {
    plant.Output(t, state, y.data());
    EvaluateW(t, ws);
    EvaluateReference(t, y_d.data());
    BacksteppingController::Input in;
    in.t = t;
    in.x = y.data();
    in.w = w;
    in.w_dot = ws->w_dot.data();
    in.y_d = y_d.data();
    return in;
  };
  // Closed-loop right-hand side over [plant; controller].
  auto rhs = [&](double t, const double* state, double* d) {
    const BacksteppingController::Input in = make_input(t, state);
    ctrl.ContinuousDerivatives(in, state + N, &out, d + N);
    const double u = std::clamp(out.u, sc.actuator.u_min, sc.actuator.u_max);
    plant.Derivative(t, state, u, w, d);
  };

  ctrl.ContinuousInitialState(make_input(0.0, s), s + N);
  MetricsAccumulator metrics(sc.metrics);
  RunResult result;
  for (int k = 0; k < num_samples_; ++k) {
    const double t = k * T;
    // Sample for the record: the controller's algebraic outputs at (t, state).
    rhs(t, s, ws->k1.data());
    if (!out.finite) {
      result.status = RunStatus::kDiverged;
      result.reason = "controller output not finite";
      break;
    }
    double d1, d2;
    plant.Disturbances(t, s, &d1, &d2);
    const double u_applied = std::clamp(out.u, sc.actuator.u_min, sc.actuator.u_max);
    if (options.store_u) ws->u_samples[static_cast<size_t>(k)] = out.u;
    if (options.record_trace) {
      if (double* row = ws->trace.AppendRow()) {
        const RowData rd{t,        y.data(), n,       r_,    y_d.data(), u_applied,
                         d1,       d2,       w,       num_w, nullptr,    0,
                         y.data(), false,    nullptr, 0,     s,          num_plant_columns_};
        WriteRow(row, rd, out);
      }
    }
    MetricsSample sample;
    sample.t = t;
    sample.e1 = y[0] - y_d[0];
    sample.u = out.u;
    sample.hold_s = k + 1 < num_samples_ ? T : 0.0;
    sample.z2 = out.z2;
    sample.d1 = d1;
    sample.d1_hat = out.d1_hat;
    sample.d2 = d2;
    sample.d2_hat = out.d2_hat;
    if (n >= 3) sample.x3 = y[2];
    sample.speed = plant.ForwardSpeed(s);
    metrics.Add(sample);
    result.samples = k + 1;
    result.t_end = t;
    if (k + 1 == num_samples_) break;

    for (int j = 0; j < substeps; ++j) {
      const double ts = t + j * h;
      double* k1 = ws->k1.data();
      double* k2 = ws->k2.data();
      double* k3 = ws->k3.data();
      double* k4 = ws->k4.data();
      if (j > 0) rhs(ts, s, k1);  // j = 0 was evaluated for the record
      for (int i = 0; i < M; ++i) tmp[i] = s[i] + 0.5 * h * k1[i];
      rhs(ts + 0.5 * h, tmp, k2);
      for (int i = 0; i < M; ++i) tmp[i] = s[i] + 0.5 * h * k2[i];
      rhs(ts + 0.5 * h, tmp, k3);
      for (int i = 0; i < M; ++i) tmp[i] = s[i] + h * k3[i];
      rhs(ts + h, tmp, k4);
      for (int i = 0; i < M; ++i) s[i] += (h / 6.0) * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    }
    if (!AllFiniteWithin(s, M, limit)) {
      result.status = RunStatus::kDiverged;
      result.reason = "state not finite or beyond divergence.state_limit";
      break;
    }
  }
  result.metrics = metrics.Finish();
  return result;
}

RunResult Simulator::Evaluate(Workspace* ws, bool record_trace, uint64_t seed,
                              const ControlLaw* controller) const {
  RunOptions noisy;
  noisy.record_trace = record_trace;
  noisy.seed = seed;
  noisy.controller = controller;
  if (!has_noise_) return Run(ws, noisy);
  RunOptions clean;
  clean.record_trace = false;
  clean.noise = false;
  clean.store_u = true;
  clean.controller = controller;
  const RunResult clean_result = Run(ws, clean);
  noisy.u_clean =
      std::span<const double>(ws->u_samples.data(), static_cast<size_t>(clean_result.samples));
  return Run(ws, noisy);
}

}  // namespace bstune

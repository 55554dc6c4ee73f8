// The closed-loop simulator (simulator.h): its set-up, its workspace, the trace's columns and
// record, the controllers it makes, and the sampled-data loop. The continuous mode is
// continuous.cc, the signal tables signal_table.cc, the evaluation and its shared prefix
// evaluate.cc.
#include "bstune/sim/simulator.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <iterator>
#include <limits>
#include <stdexcept>
#include <string>

#include "integrators/closed_loop.h"
#include "metrics_body.h"
#include "record.h"
#include "sample_clock.h"
#include "sensor_noise.h"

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

namespace {

// The DESIGN trace columns that come from the controller, in their order in a row; e2 … e_r
// follow e0 (see Simulator::TraceColumns).
enum : int { kDiagD1Hat = 0, kDiagD2Hat, kDiagS1, kDiagS2, kDiagS2d, kDiagZ2, kDiagE0 };

// Copies the vectors a sampled run carries into the prefix's (to_prefix) or back. The prefix's
// have the sizes MakeWorkspace gave them; the loop's state may be longer (padding).
void CopyPrefixVectors(Simulator::Workspace* ws, bool to_prefix) {
  Simulator::Workspace::Prefix& p = ws->prefix;
  std::vector<double>* const loop[] = {&ws->state, &ws->latency_ring, &ws->y_sampled,
                                       &ws->meas_state};
  std::vector<double>* const kept[] = {&p.state, &p.latency_ring, &p.y_sampled, &p.meas_state};
  for (size_t i = 0; i < std::size(kept); ++i) {
    const std::vector<double>& from = to_prefix ? *loop[i] : *kept[i];
    std::vector<double>& to = to_prefix ? *kept[i] : *loop[i];
    std::copy_n(from.begin(), kept[i]->size(), to.begin());
  }
}

}  // namespace

void CheckPlantSteps(double plant_steps, const std::string& what) {
  if (!(plant_steps > kMaxPlantSteps)) return;
  char text[160];
  std::snprintf(text, sizeof text,
                "%.3g plant steps (controller samples x plant_substeps, over the runs) is above "
                "the limit of %.0e; give --no-limit to run it anyway",
                plant_steps, kMaxPlantSteps);
  throw ConfigError("", what, text);
}

Simulator::Simulator(Scenario scenario) : scenario_(std::move(scenario)) {
  scenario_.Validate();
  if (scenario_.timing.auto_substeps) {
    throw ConfigError("", "timing.plant_substeps",
                      "\"auto\" is chosen before the runs (ChooseSubsteps; simulate, tune and "
                      "bench do it)");
  }
  n_ = scenario_.model->n();
  r_ = scenario_.model->r();
  num_states_ = scenario_.plant->num_states();
  scenario_.metrics.u_min = scenario_.actuator.u_min;
  scenario_.metrics.u_max = scenario_.actuator.u_max;
  controller_ = MakeController(scenario_.controller);
  const double T = scenario_.timing.controller_period_s;
  num_samples_ = scenario_.timing.NumSamples();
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
    throw ConfigError("", "plant", "StateNames() must name every state or none");
  }
  num_extra_columns_ =
      scenario_.measurement ? static_cast<int>(scenario_.measurement->TraceColumns().size()) : 0;
  diagnostic_columns_ = {"d1_hat", "d2_hat", "s1", "s2", "s2d", "z2", "e0"};
  for (int i = 2; i <= r_; ++i) diagnostic_columns_.push_back("e" + std::to_string(i));
  for (const char* name : {"s2d_dot", "phi1", "phi2"}) diagnostic_columns_.emplace_back(name);
  num_fixed_diagnostics_ = static_cast<int>(diagnostic_columns_.size());
  // The scenario controller's other signals follow at the end of the trace (e1 is the true one).
  if (controller_) {
    for (std::string_view name : controller_->DiagnosticNames()) {
      if (name == "e1" || std::find(diagnostic_columns_.begin(), diagnostic_columns_.end(), name) !=
                              diagnostic_columns_.end()) {
        continue;
      }
      diagnostic_columns_.emplace_back(name);
    }
  }
}

std::vector<std::string> Simulator::TraceColumns() const {
  std::vector<std::string> c = {"t"};
  for (int i = 1; i <= n_; ++i) c.push_back("x" + std::to_string(i));
  const auto diag = [&](int i) { return diagnostic_columns_[static_cast<size_t>(i)]; };
  for (const char* name : {"y_d", "e1", "u", "d1"}) c.emplace_back(name);
  c.push_back(diag(kDiagD1Hat));
  c.emplace_back("d2");
  for (int i = kDiagD2Hat; i < num_fixed_diagnostics_; ++i) c.push_back(diag(i));
  c.emplace_back("u_applied");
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
  for (size_t i = static_cast<size_t>(num_fixed_diagnostics_); i < diagnostic_columns_.size();
       ++i) {
    c.push_back(diagnostic_columns_[i]);
  }
  return c;
}

Simulator::Workspace Simulator::MakeWorkspace(bool with_trace) const {
  Workspace ws;
  const bool continuous = scenario_.timing.mode == SimulationMode::kContinuous;
  const size_t total =
      static_cast<size_t>(num_states_ + (continuous ? kMaxContinuousControllerStates : 0));
  AssignPadded(&ws.state, total);
  if (continuous) {  // the integrator's scratch and the record's (with a trace: beside it)
    auto scratch = std::make_unique<sim_internal::ContinuousScratch>();
    sim_internal::ResizeContinuousScratch(scenario_.timing.integrator, total,
                                          scenario_.timing.adaptive() && with_trace,
                                          scenario_.w.size(), scratch.get());
    ws.continuous.Reset(std::move(scratch));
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
  if (scenario_.timing.mode == SimulationMode::kSampled) {
    ws.prefix.state.assign(static_cast<size_t>(num_states_), 0.0);
    ws.prefix.latency_ring.assign(ws.latency_ring.size(), 0.0);
    ws.prefix.y_sampled.assign(ws.y_sampled.size(), 0.0);
    ws.prefix.meas_state.assign(ws.meas_state.size(), 0.0);
  }
  ws.diagnostics.assign(diagnostic_columns_.size(), -1);
  ws.rk4.Resize(num_states_, static_cast<int>(scenario_.w.size()));
  std::vector<std::string> columns = TraceColumns();
  const double bytes = static_cast<double>(num_samples_) * columns.size() * sizeof(double);
  if (with_trace && bytes > 4.0 * (1 << 30)) {
    throw ConfigError("", "timing.duration_s",
                      "the trace would need " + std::to_string(bytes / (1 << 30)) +
                          " GiB; shorten the run or raise controller_period_s");
  }
  ws.trace.Reset(std::move(columns), with_trace ? num_samples_ : 0);
  return ws;
}

void Simulator::BindDiagnostics(const ControlLaw* law, Workspace* ws) const {
  for (size_t i = 0; i < diagnostic_columns_.size(); ++i) {
    ws->diagnostics[i] = law ? law->DiagnosticIndex(diagnostic_columns_[i]) : -1;
  }
}

void Simulator::Record(const Sample& s, bool record_trace, Workspace* ws,
                       MetricsAccumulator* metrics, TraceProgress* progress) const {
  const int* index = ws->diagnostics.data();
  auto diag = [&](int i) {
    return s.active && index[i] >= 0 ? s.out->diagnostics[static_cast<size_t>(index[i])] : kNaN;
  };
  if (record_trace) {
    if (double* row = ws->trace.AppendRow()) {
      int c = 0;
      row[c++] = s.t;
      for (int i = 0; i < n_; ++i) row[c++] = s.x_true[i];
      row[c++] = s.y_d[0];
      row[c++] = s.x_true[0] - s.y_d[0];
      row[c++] = s.u;
      row[c++] = s.d1;
      row[c++] = diag(kDiagD1Hat);
      row[c++] = s.d2;
      for (int i = kDiagD2Hat; i < num_fixed_diagnostics_; ++i) row[c++] = diag(i);
      row[c++] = s.u_applied;
      for (size_t i = 0; i < scenario_.w.size(); ++i) row[c++] = s.w[i];
      for (int i = 0; i < s.num_cw; ++i) row[c++] = s.cw[i];
      if (has_measured_columns_) {
        for (int i = 0; i < n_; ++i) row[c++] = s.y_meas[i];
      }
      for (int i = 0; i < s.num_extra; ++i) row[c++] = s.extra[i];
      for (int i = 0; i < num_plant_columns_; ++i) row[c++] = s.plant_x[i];
      for (int i = num_fixed_diagnostics_; i < static_cast<int>(diagnostic_columns_.size()); ++i) {
        row[c++] = diag(i);
      }
      if (progress) progress->rows.store(ws->trace.rows(), std::memory_order_release);
    }
  }
  MetricsSample m;
  m.t = s.t;
  m.e1 = s.x_true[0] - s.y_d[0];
  m.u = s.u;
  m.hold_s = s.hold_s;
  m.z2 = diag(kDiagZ2);
  m.d1 = s.d1;
  m.d1_hat = diag(kDiagD1Hat);
  m.d2 = s.d2;
  m.d2_hat = diag(kDiagD2Hat);
  if (n_ >= 3) m.x3 = s.x_true[2];
  if (n_ >= 4) m.x4 = s.x_true[3];
  m.speed = scenario_.plant->ForwardSpeed(s.plant_x);
  metrics->Add(m);
}

size_t Simulator::NormalsPerRun() const {
  if (const MeasurementModel* meas = scenario_.measurement.get()) {
    return meas->NormalsPerRun(num_samples_);
  }
  const size_t sensor_samples =
      static_cast<size_t>(num_samples_ + sensor_every_ - 1) / static_cast<size_t>(sensor_every_);
  return sensor_samples * static_cast<size_t>(n_);
}

std::unique_ptr<ControlLaw> Simulator::MakeController(const Gains& gains) const {
  ControllerSpec spec = scenario_.controller;
  spec.gains = gains;
  return MakeController(spec);
}

ControllerOptions ControllerOptionsOf(const Scenario& sc) {
  ControllerOptions co;
  co.period_s = sc.timing.controller_period_s;
  if (sc.actuator.controller_knows_limits) {
    co.u_min = sc.actuator.u_min;
    co.u_max = sc.actuator.u_max;
    co.rate_max = sc.actuator.rate_max;
  }
  co.speed_mps = sc.model_speed_mps;
  co.model_family = sc.model_family.get();
  co.d1_hat0 = sc.d1_hat0;
  co.d2_hat0 = sc.d2_hat0;
  return co;
}

ControllerOptions Simulator::ControllerOptionsFor() const { return ControllerOptionsOf(scenario_); }

std::unique_ptr<ControlLaw> Simulator::MakeController(const ControllerSpec& spec,
                                                      LqrDesignStore* lqr_designs) const {
  if (spec.kind == ControllerKind::kNone) return nullptr;
  ControllerOptions co = ControllerOptionsFor();
  co.lqr_designs = lqr_designs;
  // The period and the limits are the scenario's (validated with it); what remains to check is
  // the model (its own scope) and the controller block.
  if (NeedsAssumption2(spec.kind)) {
    if (auto e = scenario_.model->CheckAssumption2()) throw e->Within("model");
  }
  std::unique_ptr<ControlLaw> law;
  try {
    law = MakeControlLaw(*scenario_.model, spec, co);
  } catch (const ConfigError& e) {
    throw e.Within("controller");
  }
  if (scenario_.timing.mode == SimulationMode::kContinuous && !law->Continuous()) {
    throw ConfigError("", "timing.mode",
                      "the continuous mode needs a controller with a continuous-time form (the "
                      "proposed controller), not " +
                          spec.Name());
  }
  return law;
}

RunResult Simulator::Run(Workspace* ws, const RunOptions& options) const {
  const RunResult result = scenario_.timing.mode == SimulationMode::kContinuous
                               ? RunContinuous(ws, options)
                               : RunSampled(ws, options);
  if (TraceProgress* progress = options.trace_progress) {
    progress->rows.store(options.record_trace ? ws->trace.rows() : 0, std::memory_order_release);
    progress->done.store(true, std::memory_order_release);
  }
  return result;
}

namespace sim_internal {

// One sampled run (Simulator::RunSampled): its set-up, the prefix it resumes from or takes, and
// the steps of a sample — in the order of simulator.h's loop.
class SampledRun {
 public:
  SampledRun(const Simulator& sim, const ControlLaw* ctrl, Simulator::Workspace* ws,
             const RunOptions& options)
      : sim_(sim),
        sc_(sim.scenario_),
        plant_(*sc_.plant),
        ctrl_(ctrl),
        ws_(ws),
        options_(options),
        T_(sc_.timing.controller_period_s),
        substeps_(sc_.timing.plant_substeps),
        h_(T_ / substeps_),
        n_(sim.n_),
        ring_(sim.latency_steps_ + 1),
        meas_(sc_.measurement.get()),
        noisy_(options.noise && sim.has_noise_),
        amplification_(noisy_ && !options.u_clean.empty()),
        scales_(options.estimator.Over(sc_.controller.estimator)),
        key_{sim.NoiseSeed(options.seed),
             noisy_,
             amplification_,
             options.store_u,
             std::bit_cast<uint64_t>(scales_.q_scale),
             std::bit_cast<uint64_t>(scales_.r_scale)},
        // A prefix is shared only where x is the whole state (not a co-simulation FMU's).
        prefix_(options.reuse_prefix && !options.record_trace && ctrl && !plant_.HidesState()) {}

  RunResult Run();

 private:
  int Start(RunResult* result);
  // Ends the run as diverged: `reason`, or the plant's own account where it failed.
  void Diverged(const char* reason, RunResult* result) const;
  void TakePrefix(int k);
  void Sense(int k, double t);
  void Control(double t, bool active);
  void RecordSample(int k, double t, bool active, RunResult* result);
  void Advance(int k, double t);

  const Simulator& sim_;
  const Scenario& sc_;
  const Plant& plant_;
  const ControlLaw* ctrl_;
  Simulator::Workspace* ws_;
  const RunOptions& options_;
  const double T_;
  const int substeps_;
  const double h_;
  const int n_, ring_;
  const MeasurementModel* meas_;
  const bool noisy_, amplification_;
  const EstimatorScales scales_;
  const Simulator::Workspace::Prefix::Key key_;
  Simulator::Workspace::Carried carried_;
  const bool prefix_;                           // reuse or take the workspace's prefix
  std::unique_ptr<Plant::RunSession> session_;  // an FMU plant's, for this run
  ControlOutput out_;
  std::array<double, kMaxStates + 2> y_d_{};
};

// The run's start: from the workspace's prefix (its controller's start) when it holds this run's,
// else from t = 0. The first sample to run.
int SampledRun::Start(RunResult* result) {
  Simulator::Workspace* ws = ws_;
  Simulator::Workspace::Prefix& pre = ws->prefix;
  carried_.metrics = MetricsAccumulator(sc_.metrics);
  if (prefix_ && pre.valid && pre.key == key_) {
    CopyPrefixVectors(ws, /*to_prefix=*/false);
    ws->rng = pre.rng;
    carried_ = pre.carried;
    result->resumed = true;
    result->samples = pre.k;
    result->t_end = (pre.k - 1) * T_;
    return pre.k;
  }
  if (prefix_) pre.valid = false;  // this run takes it (TakePrefix)
  double* x = ws->state.data();
  ws->rng.Seed(key_.seed);
  for (int i = 0; i < sim_.num_states_; ++i) x[i] = sc_.x0[i];
  session_ = plant_.BeginRun(x);
  plant_.Output(0.0, x, ws->y_true.data());
  if (sim_.latency_steps_ > 0) {
    for (int j = 0; j < ring_; ++j) {
      for (int i = 0; i < n_; ++i) {
        ws->latency_ring[static_cast<size_t>(j) * n_ + i] = ws->y_true[i];
      }
    }
  }
  if (meas_) {
    meas_->Reset(ws->meas_state.data());
    meas_->SetEstimatorScales(ws->meas_state.data(), scales_);
  }
  return 0;
}

// Everything the loop carries into sample k, before any of it is touched.
void SampledRun::TakePrefix(int k) {
  if (k == 0) return;
  Simulator::Workspace::Prefix& pre = ws_->prefix;
  pre.key = key_;
  pre.k = k;
  CopyPrefixVectors(ws_, /*to_prefix=*/true);
  pre.rng = ws_->rng;
  pre.carried = carried_;
  pre.valid = true;
}

// 1. Sensors: the measurement model, or the plain sensors' latency, sample-and-hold and noise.
void SampledRun::Sense(int k, double t) {
  Simulator::Workspace* ws = ws_;
  if (meas_) {
    meas_->Sample(t, T_, ws->state.data(), ws->w.data(), carried_.u_given, noisy_, &ws->rng,
                  ws->meas_state.data(), ws->y_meas.data(), ws->cw.data(), ws->cw_dot.data(),
                  &carried_.tally);
    if (sim_.num_extra_columns_ > 0) {
      meas_->TraceValues(ws->meas_state.data(), ws->meas_columns.data());
    }
    return;
  }
  if (k % sim_.sensor_every_ == 0) {
    const double* source = ws->y_true.data();
    if (sim_.latency_steps_ > 0) {
      const long idx = std::max<long>(0, carried_.substep_index - sim_.latency_steps_);
      source = &ws->latency_ring[static_cast<size_t>(idx % ring_) * n_];
    }
    for (int i = 0; i < n_; ++i) ws->y_sampled[i] = source[i];
    if (noisy_) {
      AddSensorNoise(n_, sc_.sensors.noise_std.data(), &ws->rng, ws->y_sampled.data(),
                     &carried_.tally);
    }
  }
  for (int i = 0; i < n_; ++i) ws->y_meas[i] = ws->y_sampled[i];
}

// 2. The controller, or the open-loop input while it is not acting.
void SampledRun::Control(double t, bool active) {
  Simulator::Workspace* ws = ws_;
  if (!active) {
    out_.u = sc_.open_loop_u.empty() ? 0.0 : sc_.open_loop_u.Value(t);
    out_.finite = true;
    return;
  }
  ControlInput in;
  in.t = t;
  in.x = ws->y_meas.data();
  in.w = meas_ ? ws->cw.data() : ws->w.data();
  in.w_dot = meas_ ? ws->cw_dot.data() : ws->w_dot.data();
  in.y_d = y_d_.data();
  if (meas_) in.speed = meas_->MeasuredSpeed(ws->meas_state.data());
  ctrl_->Step(in, &ws->control, &out_);
}

// 3. The sample into the trace and the metrics, with the true state.
void SampledRun::RecordSample(int k, double t, bool active, RunResult* result) {
  Simulator::Workspace* ws = ws_;
  Simulator::Sample sample;
  sample.t = t;
  sample.x_true = ws->y_true.data();
  sample.y_d = y_d_.data();
  sample.u = out_.u;
  sample.u_applied = carried_.u_act;
  plant_.Disturbances(t, ws->state.data(), &sample.d1, &sample.d2);
  sample.w = ws->w.data();
  sample.cw = ws->cw.data();
  sample.num_cw = meas_ ? meas_->num_w() : 0;
  sample.y_meas = ws->y_meas.data();
  sample.extra = ws->meas_columns.data();
  sample.num_extra = sim_.num_extra_columns_;
  sample.plant_x = ws->state.data();
  sample.out = &out_;
  sample.active = active;
  sample.hold_s = k + 1 < sim_.num_samples_ ? T_ : 0.0;
  sim_.Record(sample, options_.record_trace, ws, &carried_.metrics, options_.trace_progress);
  result->samples = k + 1;
  result->t_end = t;
}

// 4. The actuator and the plant over the period: RK4 sub-steps, in one call unless the sensors'
//    latency needs every sub-step's output.
void SampledRun::Advance(int k, double t) {
  Simulator::Workspace* ws = ws_;
  double* x = ws->state.data();
  const int num_w = static_cast<int>(sc_.w.size());
  const SignalTable* table = sim_.signals_.get();
  Rk4Segment seg;
  seg.h = h_;
  seg.input.u_target = std::clamp(out_.u, sc_.actuator.u_min, sc_.actuator.u_max);
  seg.input.u_start = carried_.u_act;
  seg.input.lag_s = sc_.actuator.lag_s;
  seg.input.rate_max = sc_.actuator.rate_max;
  seg.w = num_w > 0 ? &sc_.w : nullptr;
  const double* stages =
      table && num_w > 0
          ? &table->w_stage[static_cast<size_t>(3 * num_w) * (static_cast<size_t>(k) * substeps_)]
          : nullptr;
  if (sim_.latency_steps_ == 0) {
    seg.t0 = t;
    seg.steps = substeps_;
    seg.w_table = stages;
    plant_.Integrate(seg, x, &ws->rk4);
    carried_.substep_index += substeps_;
  } else {
    seg.steps = 1;
    for (int j = 0; j < substeps_; ++j) {
      seg.t0 = t + j * h_;
      seg.tau0 = j * h_;
      seg.w_table = stages ? stages + 3 * num_w * j : nullptr;
      plant_.Integrate(seg, x, &ws->rk4);
      ++carried_.substep_index;
      plant_.Output(t + (j + 1) * h_, x,
                    &ws->latency_ring[static_cast<size_t>(carried_.substep_index % ring_) * n_]);
    }
  }
  carried_.u_act = seg.input.At(T_);
  carried_.u_given = seg.input.u_target;
}

void SampledRun::Diverged(const char* reason, RunResult* result) const {
  result->status = RunStatus::kDiverged;
  result->reason = reason;
  if (session_) result->plant_failure = session_->Failure();
  if (!result->plant_failure.empty()) result->reason = "the plant failed";
}

RunResult SampledRun::Run() {
  Simulator::Workspace* ws = ws_;
  RunResult result;
  const int k0 = Start(&result);
  bool take_prefix = prefix_ && !result.resumed;
  if (ctrl_) ctrl_->Reset(&ws->control);
  int k_first = k0;
  if (session_ && !session_->Failure().empty()) {  // the plant could not start
    Diverged("", &result);
    k_first = sim_.num_samples_;
  }
  for (int k = k_first; k < sim_.num_samples_; ++k) {
    const double t = SampleTime(k, T_);
    const bool active = ctrl_ && ControllerActive(t, sc_.controller_start_s, T_);
    if (take_prefix && active) {
      take_prefix = false;
      TakePrefix(k);
    }
    plant_.Output(t, ws->state.data(), ws->y_true.data());
    sim_.SampleSignals(k, t, ws, y_d_.data());  // the exogenous signals and the reference at t
    Sense(k, t);
    Control(t, active);
    if (!out_.finite || !std::isfinite(out_.u)) {
      Diverged("controller output not finite", &result);
      break;
    }
    if (options_.store_u) ws->u_samples[static_cast<size_t>(k)] = out_.u;
    if (amplification_ && k < static_cast<int>(options_.u_clean.size())) {
      AddInputDifference(out_.u, options_.u_clean[static_cast<size_t>(k)], &carried_.du_sq);
    }
    RecordSample(k, t, active, &result);
    if (k + 1 == sim_.num_samples_) break;
    Advance(k, t);
    // 5. Divergence.
    if (!AllFiniteWithin(ws->state.data(), sim_.num_states_, sc_.divergence.state_limit)) {
      Diverged("state not finite or beyond divergence.state_limit", &result);
      break;
    }
  }
  result.metrics = carried_.metrics.Finish();
  FinishNoiseMetrics(noisy_, carried_.tally.sum_sq, carried_.tally.count, amplification_,
                     carried_.du_sq, result.samples, &result.metrics);
  return result;
}

}  // namespace sim_internal

RunResult Simulator::RunSampled(Workspace* ws, const RunOptions& options) const {
  const ControlLaw* ctrl = options.controller ? options.controller : controller_.get();
  if (options.record_trace) ws->trace.Clear();
  BindDiagnostics(ctrl, ws);
  return sim_internal::SampledRun(*this, ctrl, ws, options).Run();
}

}  // namespace bstune

#include "bstune/sim/simulator.h"

#include <stdexcept>

#include <cstdio>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <iterator>
#include <limits>
#include <optional>
#include <string>

#include "bstune/sim/radau5.h"
#include "metrics_body.h"
#include "record_beside.h"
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

// An accepted step's samples as an adaptive integrator hands them to its record (in line, or
// beside it), one item a step that has any: kDenseHeader values (t, h, the first sample, their
// count, whether the last is the run's end at θ = 1, the degree d), then the dense output's
// coefficients c₀ … c_d, m values each: x(t + θh) = c₀ + θ (c₁ + θ (… + θ c_d)).
constexpr size_t kDenseHeader = 6;
size_t DenseItemSize(size_t m, int degree) {
  return kDenseHeader + static_cast<size_t>(degree + 1) * m;
}

// Builds and hands over those items for a run of `num_samples` samples T apart to t_final, in
// `item` (DenseItemSize(m, degree) doubles).
struct StepHandOver {
  int num_samples;
  double T, t_final;
  size_t m;
  double* item;

  // The step from (t, x) of length h that ends at t_new, with the samples from *next: those
  // with kT ≤ t_new (to 1e-15 of it). c₀ = x; fill(i, c) writes state i's c₁ … c_d (c[j m + i]).
  // Advances *next; false where the run stops (`samples`' answer).
  template <class Fill, class SamplesFn>
  bool Hand(int* next, double t, double h, double t_new, const double* x, int degree,
            const Fill& fill, const SamplesFn& samples) const {
    int count = 0;
    while (*next + count < num_samples && (*next + count) * T <= t_new * (1.0 + 1e-15)) ++count;
    if (count == 0) return true;
    item[0] = t;
    item[1] = h;
    item[2] = *next;
    item[3] = count;
    item[4] = *next + count == num_samples && t_new == t_final ? 1.0 : 0.0;
    item[5] = degree;
    double* c = item + kDenseHeader;
    for (size_t i = 0; i < m; ++i) {
      c[i] = x[i];
      fill(i, c);
    }
    *next += count;
    return samples(item, DenseItemSize(m, degree));
  }
};

// Sample k's state off a dense item (StepHandOver), the controller period T, into out.
void DenseSample(const double* item, size_t m, int k, double T, double* out) {
  const double t = item[0], h = item[1];
  const int first = static_cast<int>(item[2]), count = static_cast<int>(item[3]);
  const int degree = static_cast<int>(item[5]);
  const bool at_end = item[4] != 0.0 && k == first + count - 1;
  const double theta = at_end ? 1.0 : std::clamp((k * T - t) / h, 0.0, 1.0);
  const double* c = item + kDenseHeader;
  for (size_t i = 0; i < m; ++i) {
    double v = c[static_cast<size_t>(degree) * m + i];
    for (int d = degree - 1; d >= 1; --d) v = c[static_cast<size_t>(d) * m + i] + theta * v;
    out[i] = c[i] + theta * v;
  }
}

// The DESIGN trace columns that come from the controller, in their order in a row; e2 … e_r
// follow e0 (see Simulator::TraceColumns).
enum : int { kDiagD1Hat = 0, kDiagD2Hat, kDiagS1, kDiagS2, kDiagS2d, kDiagZ2, kDiagE0 };

bool AllFiniteWithin(const double* x, int size, double limit) {
  for (int i = 0; i < size; ++i) {
    if (!(std::abs(x[i]) <= limit)) return false;  // also catches NaN
  }
  return true;
}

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

// One controller sample as recorded: true values, what the controller measured, its output.
struct Simulator::Sample {
  double t = 0.0;
  const double* x_true = nullptr;  // model coordinates
  const double* y_d = nullptr;
  double u = 0.0;          // the command
  double u_applied = 0.0;  // the actuator's output
  double d1 = kNaN, d2 = kNaN;
  const double* w = nullptr;   // the plant's exogenous signals
  const double* cw = nullptr;  // the controller's measured w (sensor model only)
  int num_cw = 0;
  const double* y_meas = nullptr;
  const double* extra = nullptr;  // sensor model columns
  int num_extra = 0;
  const double* plant_x = nullptr;  // the plant's own states
  const ControlOutput* out = nullptr;
  bool active = false;  // the controller acted (else its columns are NaN)
  double hold_s = 0.0;
};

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
  const int total =
      num_states_ +
      (scenario_.timing.mode == SimulationMode::kContinuous ? kMaxContinuousControllerStates : 0);
  for (auto* v : {&ws.state, &ws.k1, &ws.k2, &ws.k3, &ws.k4, &ws.tmp}) {
    AssignPadded(v, static_cast<size_t>(total));
  }
  if (scenario_.timing.mode == SimulationMode::kContinuous) {
    const size_t m = static_cast<size_t>(total);
    if (scenario_.timing.integrator == ContinuousIntegrator::kDopri5) {
      AssignPadded(&ws.dopri5, 10 * m + DenseItemSize(m, 4));
    } else if (scenario_.timing.integrator == ContinuousIntegrator::kRadau5) {
      AssignPadded(&ws.radau5, 2 * m * m + 4 * 3 * m + 7 * m + DenseItemSize(m, 3));
      ws.radau5_complex.assign(m * m + m, 0.0);
      ws.radau5_pivots.assign(2 * m, 0);
    }
    if (scenario_.timing.adaptive() && with_trace) {  // RunOptions::record_beside
      AssignPadded(&ws.beside,
                   internal::RecordBeside::RingDoubles(DenseItemSize(m, 4), kRecordBesideSteps));
      AssignPadded(&ws.beside_w, std::max<size_t>(1, scenario_.w.size()));
      AssignPadded(&ws.beside_w_dot, std::max<size_t>(1, scenario_.w.size()));
    }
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

std::shared_ptr<const SignalTable> Simulator::MakeSignalTable() const {
  const Scenario& sc = scenario_;
  if (sc.timing.mode != SimulationMode::kSampled) return nullptr;
  auto table = std::make_shared<SignalTable>();
  SignalTable& tb = *table;
  tb.samples = num_samples_;
  tb.substeps = sc.timing.plant_substeps;
  tb.num_w = static_cast<int>(sc.w.size());
  tb.num_reference = r_ + 2;
  tb.per_substep = latency_steps_ > 0;
  const double per_sample =
      2.0 * tb.num_w + tb.num_reference + 3.0 * tb.num_w * static_cast<double>(tb.substeps);
  if (per_sample * tb.samples * sizeof(double) > static_cast<double>(kMaxSignalTableBytes)) {
    return nullptr;
  }
  const double T = sc.timing.controller_period_s;
  const double h = T / tb.substeps;
  tb.w_sample.resize(static_cast<size_t>(2 * tb.num_w) * tb.samples);
  tb.reference.resize(static_cast<size_t>(tb.num_reference) * tb.samples);
  tb.w_stage.resize(static_cast<size_t>(3 * tb.num_w) * tb.substeps * tb.samples);
  for (int k = 0; k < tb.samples; ++k) {
    const double t = sim_internal::SampleTime(k, T);
    for (int i = 0; i < tb.num_w; ++i) {
      double v[2];
      sc.w[static_cast<size_t>(i)].Evaluate(t, 1, v);
      tb.w_sample[static_cast<size_t>(2 * tb.num_w * k + i)] = v[0];
      tb.w_sample[static_cast<size_t>(2 * tb.num_w * k + tb.num_w + i)] = v[1];
    }
    sc.reference.Evaluate(t, r_ + 1, &tb.reference[static_cast<size_t>(tb.num_reference) * k]);
    // The stage times of the segments RunSampled integrates after sample k.
    for (int j = 0; j < tb.substeps && tb.num_w > 0; ++j) {
      Rk4Segment seg;
      seg.h = h;
      seg.t0 = tb.per_substep ? t + j * h : t;
      const int step = tb.per_substep ? 0 : j;
      double ts[3];
      Rk4StageTimes(seg, step, &ts[0], &ts[1], &ts[2]);
      double* out = tb.w_stage.data() +
                    static_cast<size_t>(3 * tb.num_w) * (static_cast<size_t>(k) * tb.substeps + j);
      for (int stage = 0; stage < 3; ++stage) {
        for (int i = 0; i < tb.num_w; ++i) {
          out[stage * tb.num_w + i] = sc.w[static_cast<size_t>(i)].Value(ts[stage]);
        }
      }
    }
  }
  return table;
}

namespace {

template <class T>
void AppendVector(std::string* key, const std::vector<T>& values) {
  AppendKeyBytes(key, values.size());
  for (const T& v : values) AppendKeyBytes(key, v);
}

void AppendSignal(std::string* key, const TimeSignal& signal) {
  // Every member of TimeTerm that its Evaluate and Value read (all of them).
  static_assert(sizeof(TimeTerm) == 8 + 9 * sizeof(double) + 2 * sizeof(std::vector<double>),
                "a new TimeTerm member: add it to the signal table's key");
  AppendKeyBytes(key, signal.terms().size());
  for (const TimeTerm& term : signal.terms()) {
    AppendKeyBytes(key, term.kind);
    for (double v : {term.value, term.amplitude, term.lambda, term.omega, term.phase, term.t0,
                     term.t1, term.f0, term.f1}) {
      AppendKeyBytes(key, v);
    }
    AppendVector(key, term.coefficients);
    AppendVector(key, term.table);
  }
}

}  // namespace

std::string Simulator::SignalTableKey() const {
  const Scenario& sc = scenario_;
  std::string key;
  AppendKeyBytes(&key, sc.timing.mode);
  AppendKeyBytes(&key, num_samples_);
  AppendKeyBytes(&key, sc.timing.controller_period_s);
  AppendKeyBytes(&key, sc.timing.plant_substeps);
  AppendKeyBytes(&key, r_);
  AppendKeyBytes(&key, latency_steps_ > 0);
  AppendSignal(&key, sc.reference);
  AppendKeyBytes(&key, sc.w.size());
  for (const TimeSignal& w : sc.w) AppendSignal(&key, w);
  return key;
}

void Simulator::SetSignalTable(std::shared_ptr<const SignalTable> table) {
  if (table &&
      (scenario_.timing.mode != SimulationMode::kSampled || table->samples != num_samples_ ||
       table->substeps != scenario_.timing.plant_substeps ||
       table->num_w != static_cast<int>(scenario_.w.size()) || table->num_reference != r_ + 2 ||
       table->per_substep != (latency_steps_ > 0))) {
    throw std::invalid_argument("SetSignalTable: a table of another shape");
  }
  signals_ = std::move(table);
}

void Simulator::SampleSignals(int k, double t, Workspace* ws, double* y_d) const {
  const SignalTable* table = signals_.get();
  if (!table) {
    EvaluateW(t, ws);
    EvaluateReference(t, y_d);
    return;
  }
  const int num_w = table->num_w;
  if (num_w > 0) {
    const double* v = table->w_sample.data() + static_cast<size_t>(2 * num_w) * k;
    for (int i = 0; i < num_w; ++i) {
      ws->w[i] = v[i];
      ws->w_dot[i] = v[num_w + i];
    }
  }
  const double* ref = table->reference.data() + static_cast<size_t>(table->num_reference) * k;
  for (int i = 0; i < table->num_reference; ++i) y_d[i] = ref[i];
}

void Simulator::EvaluateW(double t, Workspace* ws) const {
  EvaluateW(t, ws->w.data(), ws->w_dot.data());
}

void Simulator::EvaluateW(double t, double* w, double* w_dot) const {
  for (size_t i = 0; i < scenario_.w.size(); ++i) {
    double v[2];
    scenario_.w[i].Evaluate(t, 1, v);
    w[i] = v[0];
    w_dot[i] = v[1];
  }
}

void Simulator::EvaluateReference(double t, double* y) const {
  scenario_.reference.Evaluate(t, r_ + 1, y);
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

ControllerOptions Simulator::ControllerOptionsFor() const {
  ControllerOptions co;
  co.period_s = scenario_.timing.controller_period_s;
  if (scenario_.actuator.controller_knows_limits) {
    co.u_min = scenario_.actuator.u_min;
    co.u_max = scenario_.actuator.u_max;
    co.rate_max = scenario_.actuator.rate_max;
  }
  co.speed_mps = scenario_.model_speed_mps;
  co.model_family = scenario_.model_family.get();
  co.d1_hat0 = scenario_.d1_hat0;
  co.d2_hat0 = scenario_.d2_hat0;
  return co;
}

std::unique_ptr<ControlLaw> Simulator::MakeController(const ControllerSpec& spec,
                                                      LqrDesignCache* lqr_cache) const {
  if (spec.kind == ControllerKind::kNone) return nullptr;
  ControllerOptions co = ControllerOptionsFor();
  co.lqr_cache = lqr_cache;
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

// The tuner's lock-step kernel (src/tune/lockstep.cc) mirrors this loop for the linear plant,
// with plain sensors or a sensor model; a change here must be made there too
// (tests/lockstep_test.cc).
RunResult Simulator::RunSampled(Workspace* ws, const RunOptions& options) const {
  const Scenario& sc = scenario_;
  const Plant& plant = *sc.plant;
  const ControlLaw* ctrl = options.controller ? options.controller : controller_.get();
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
  const uint64_t seed = NoiseSeed(options.seed);
  const EstimatorScales scales = options.estimator.Over(sc.controller.estimator);
  if (options.record_trace) ws->trace.Clear();
  BindDiagnostics(ctrl, ws);

  // The prefix before the controller's start: resumed from, or taken by this run.
  Workspace::Prefix& pre = ws->prefix;
  const Workspace::Prefix::Key key{seed,
                                   noisy,
                                   amplification,
                                   options.store_u,
                                   std::bit_cast<uint64_t>(scales.q_scale),
                                   std::bit_cast<uint64_t>(scales.r_scale)};
  const bool reuse = options.reuse_prefix && !options.record_trace && ctrl;
  const bool resume = reuse && pre.valid && pre.key == key;
  bool take_prefix = reuse && !resume;
  if (take_prefix) pre.valid = false;

  double* x = ws->state.data();
  double* w = ws->w.data();
  const int ring = latency_steps_ + 1;
  const MeasurementModel* meas = sc.measurement.get();
  Workspace::Carried carried;
  carried.metrics = MetricsAccumulator(sc.metrics);
  RunResult result;
  int k0 = 0;
  if (resume) {
    k0 = pre.k;
    CopyPrefixVectors(ws, /*to_prefix=*/false);
    ws->rng = pre.rng;
    carried = pre.carried;
    result.resumed = true;
    result.samples = pre.k;
    result.t_end = (pre.k - 1) * T;
  } else {
    ws->rng.Seed(seed);
    for (int i = 0; i < N; ++i) x[i] = sc.x0[i];
    plant.Output(0.0, x, ws->y_true.data());
    if (latency_steps_ > 0) {
      for (int j = 0; j < ring; ++j) {
        for (int i = 0; i < n; ++i) {
          ws->latency_ring[static_cast<size_t>(j) * n + i] = ws->y_true[i];
        }
      }
    }
    if (meas) {
      meas->Reset(ws->meas_state.data());
      meas->SetEstimatorScales(ws->meas_state.data(), scales);
    }
  }
  double& u_act = carried.u_act;
  double& u_given = carried.u_given;
  double& du_sq = carried.du_sq;
  long& substep_index = carried.substep_index;
  MeasurementModel::NoiseTally& tally = carried.tally;
  MetricsAccumulator& metrics = carried.metrics;

  if (ctrl) ctrl->Reset(&ws->control);
  ControlOutput out;
  std::array<double, kMaxStates + 2> y_d{};
  const int num_cw = meas ? meas->num_w() : 0;
  const int num_extra = num_extra_columns_;

  const SignalTable* table = signals_.get();
  for (int k = k0; k < num_samples_; ++k) {
    const double t = sim_internal::SampleTime(k, T);
    const bool active = ctrl && sim_internal::ControllerActive(t, sc.controller_start_s, T);
    if (take_prefix && active) {
      // Everything the loop carries into sample k, before any of it is touched.
      take_prefix = false;
      if (k > 0) {
        pre.key = key;
        pre.k = k;
        CopyPrefixVectors(ws, /*to_prefix=*/true);
        pre.rng = ws->rng;
        pre.carried = carried;
        pre.valid = true;
      }
    }
    plant.Output(t, x, ws->y_true.data());
    SampleSignals(k, t, ws, y_d.data());  // the exogenous signals and the reference at t
    // 1. Sensors.
    if (meas) {
      meas->Sample(t, T, x, w, u_given, noisy, &ws->rng, ws->meas_state.data(), ws->y_meas.data(),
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
          sim_internal::AddSensorNoise(n, sc.sensors.noise_std.data(), &ws->rng,
                                       ws->y_sampled.data(), &tally);
        }
      }
      for (int i = 0; i < n; ++i) ws->y_meas[i] = ws->y_sampled[i];
    }

    // 2. Controller (or the open-loop input while it is not acting).
    if (active) {
      ControlInput in;
      in.t = t;
      in.x = ws->y_meas.data();
      in.w = meas ? ws->cw.data() : w;
      in.w_dot = meas ? ws->cw_dot.data() : ws->w_dot.data();
      in.y_d = y_d.data();
      if (meas) in.speed = meas->MeasuredSpeed(ws->meas_state.data());
      ctrl->Step(in, &ws->control, &out);
    } else {
      out.u = sc.open_loop_u.empty() ? 0.0 : sc.open_loop_u.Value(t);
      out.finite = true;
    }
    if (!out.finite || !std::isfinite(out.u)) {
      result.status = RunStatus::kDiverged;
      result.reason = "controller output not finite";
      break;
    }
    const double u_cmd = out.u;
    if (options.store_u) ws->u_samples[static_cast<size_t>(k)] = u_cmd;
    if (amplification && k < static_cast<int>(options.u_clean.size())) {
      sim_internal::AddInputDifference(u_cmd, options.u_clean[static_cast<size_t>(k)], &du_sq);
    }

    // 3. Record.
    Sample sample;
    sample.t = t;
    sample.x_true = ws->y_true.data();
    sample.y_d = y_d.data();
    sample.u = u_cmd;
    sample.u_applied = u_act;
    plant.Disturbances(t, x, &sample.d1, &sample.d2);
    sample.w = w;
    sample.cw = ws->cw.data();
    sample.num_cw = num_cw;
    sample.y_meas = ws->y_meas.data();
    sample.extra = ws->meas_columns.data();
    sample.num_extra = num_extra;
    sample.plant_x = x;
    sample.out = &out;
    sample.active = active;
    sample.hold_s = k + 1 < num_samples_ ? T : 0.0;
    Record(sample, options.record_trace, ws, &metrics, options.trace_progress);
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
    seg.input.rate_max = sc.actuator.rate_max;
    seg.w = num_w > 0 ? &sc.w : nullptr;
    const double* stages =
        table && num_w > 0
            ? &table->w_stage[static_cast<size_t>(3 * num_w) * (static_cast<size_t>(k) * substeps)]
            : nullptr;
    if (latency_steps_ == 0) {
      seg.t0 = t;
      seg.steps = substeps;
      seg.w_table = stages;
      plant.Integrate(seg, x, &ws->rk4);
      substep_index += substeps;
    } else {
      seg.steps = 1;
      for (int j = 0; j < substeps; ++j) {
        seg.t0 = t + j * h;
        seg.tau0 = j * h;
        seg.w_table = stages ? stages + 3 * num_w * j : nullptr;
        plant.Integrate(seg, x, &ws->rk4);
        ++substep_index;
        plant.Output(t + (j + 1) * h, x,
                     &ws->latency_ring[static_cast<size_t>(substep_index % ring) * n]);
      }
    }
    u_act = seg.input.At(T);
    u_given = seg.input.u_target;

    // 5. Divergence.
    if (!AllFiniteWithin(x, N, limit)) {
      result.status = RunStatus::kDiverged;
      result.reason = "state not finite or beyond divergence.state_limit";
      break;
    }
  }
  result.metrics = metrics.Finish();
  sim_internal::FinishNoiseMetrics(noisy, tally.sum_sq, tally.count, amplification, du_sq,
                                   result.samples, &result.metrics);
  return result;
}

RunResult Simulator::RunContinuous(Workspace* ws, const RunOptions& options) const {
  const Scenario& sc = scenario_;
  const Plant& plant = *sc.plant;
  // The continuous mode needs a law with a continuous-time form (MakeController checks it).
  const ControlLaw* law = options.controller ? options.controller : controller_.get();
  const ContinuousControlLaw* ctrl = law ? law->Continuous() : nullptr;
  RunResult result;
  if (!ctrl) {
    result.status = RunStatus::kDiverged;
    result.reason = "the controller has no continuous-time form";
    return result;
  }
  const double T = sc.timing.controller_period_s;
  const int substeps = sc.timing.plant_substeps;
  const double h = T / substeps;
  const int N = num_states_;
  const int M = N + ctrl->num_states();
  const double limit = sc.divergence.state_limit;
  if (options.record_trace) ws->trace.Clear();
  BindDiagnostics(law, ws);

  double* s = ws->state.data();
  for (int i = 0; i < N; ++i) s[i] = sc.x0[i];
  // What the controller is given at (t, state), and what it gives: the integrator's, and the
  // record's own when the record runs beside the integration. On cache lines of their own (as
  // the record's result and metrics are below): each side writes its own as the other runs.
  struct alignas(64) Probe {
    // The reference at the last times asked: an implicit step evaluates the loop at its three
    // stage times in every Newton iteration, and its Jacobian at one time (the same values).
    struct Reference {
      uint64_t t_bits = ~uint64_t{0};  // a NaN's: no time
      std::array<double, kMaxStates + 2> y_d{};
    };
    std::array<Reference, 4> reference;
    int next = 0;
    const double* y_d = nullptr;  // at the last time asked
    std::array<double, kMaxStates> y{};
    ControlOutput out;
    double* w = nullptr;
    double* w_dot = nullptr;
  };
  Probe probe;
  probe.w = ws->w.data();
  probe.w_dot = ws->w_dot.data();
  // The record beside the integration reads its own copies of these closures and of what they
  // hold, not the integrator's stack.
  auto make_input = [this, &plant](double t, const double* state, Probe* p) {
    plant.Output(t, state, p->y.data());
    EvaluateW(t, p->w, p->w_dot);
    const uint64_t bits = std::bit_cast<uint64_t>(t);
    Probe::Reference* at = nullptr;
    for (Probe::Reference& r : p->reference) {
      if (r.t_bits == bits) at = &r;
    }
    if (!at) {
      at = &p->reference[static_cast<size_t>(p->next)];
      p->next = (p->next + 1) % static_cast<int>(p->reference.size());
      at->t_bits = bits;
      EvaluateReference(t, at->y_d.data());
    }
    p->y_d = at->y_d.data();
    ControlInput in;
    in.t = t;
    in.x = p->y.data();
    in.w = p->w;
    in.w_dot = p->w_dot;
    in.y_d = p->y_d;
    return in;
  };
  // Closed-loop right-hand side over [plant; controller]. A coupled plant whose model the
  // controller has just evaluated at this (x, w, t) (its outputs are its states) takes the
  // model's values from the controller's output: the same bits, evaluated once.
  const auto* coupled = dynamic_cast<const CoupledTruthPlant*>(&plant);
  auto rhs = [&](double t, const double* state, double* d) {
    const ControlInput in = make_input(t, state, &probe);
    ControlOutput& out = probe.out;
    ctrl->Derivatives(in, state + N, &out, d + N);
    const double u = std::clamp(out.u, sc.actuator.u_min, sc.actuator.u_max);
    if (coupled && out.model == &coupled->model()) {
      coupled->DerivativeGiven(t, state, u, out.model_f_r, out.model_f_n, out.model_g, out.model_s2,
                               d);
    } else {
      plant.Derivative(t, state, u, probe.w, d);
    }
  };

  ctrl->InitialState(make_input(0.0, s, &probe), s + N);
  struct alignas(64) AlignedMetrics {
    MetricsAccumulator m;
  } recorded{MetricsAccumulator(sc.metrics)};
  MetricsAccumulator& metrics = recorded.m;
  // Sample k for the record, at (t, state), with `p`'s buffers, into `res`: the controller's
  // algebraic outputs. With `d`, the whole right-hand side, which lands there (and counts);
  // without it, the controller's part alone (the adaptive integrators read the later samples off
  // their dense output and need no derivative there). False when the controller's output is not
  // finite.
  auto record_with = [this, T, N, &plant, ctrl, ws, &metrics, &options, make_input, rhs](
                         Probe* p, RunResult* res, int k, const double* state, double* d) {
    const Scenario& sc = scenario_;
    const double t = k * T;
    if (d) {
      rhs(t, state, d);
      ++res->rhs_evaluations;
    } else {
      std::array<double, kMaxContinuousControllerStates> z_dot_unused;
      ctrl->Derivatives(make_input(t, state, p), state + N, &p->out, z_dot_unused.data());
    }
    const ControlOutput& out = p->out;
    if (!out.finite) {
      res->status = RunStatus::kDiverged;
      res->reason = "controller output not finite";
      return false;
    }
    if (options.store_u) ws->u_samples[static_cast<size_t>(k)] = out.u;
    Sample sample;  // as RunSampled's
    sample.t = t;
    sample.x_true = p->y.data();
    sample.y_d = p->y_d;
    sample.u = out.u;
    sample.u_applied = std::clamp(out.u, sc.actuator.u_min, sc.actuator.u_max);
    plant.Disturbances(t, state, &sample.d1, &sample.d2);
    sample.w = p->w;
    sample.y_meas = p->y.data();
    sample.plant_x = state;
    sample.out = &out;
    sample.active = true;
    sample.hold_s = k + 1 < num_samples_ ? T : 0.0;
    Record(sample, options.record_trace, ws, &metrics, options.trace_progress);
    res->samples = k + 1;
    res->t_end = t;
    return true;
  };
  auto record = [&](int k, const double* state, double* d) {
    return record_with(&probe, &result, k, state, d);
  };
  if (sc.timing.adaptive()) {
    // The samples of an accepted step (a dense item), their states in `x` (checked), with `p`'s
    // buffers into `res`; false where the run stops.
    auto record_step = [record_with, M, T, limit](Probe* p, RunResult* res, double* x,
                                                  const double* item) {
      const int first = static_cast<int>(item[2]), count = static_cast<int>(item[3]);
      for (int k = first; k < first + count; ++k) {
        DenseSample(item, static_cast<size_t>(M), k, T, x);
        if (!AllFiniteWithin(x, M, limit)) {
          res->status = RunStatus::kDiverged;
          res->reason = "state not finite or beyond divergence.state_limit";
          return false;
        }
        if (!record_with(p, res, k, x, nullptr)) return false;
      }
      return true;
    };
    // The record beside the integration: from sample 1 (sample 0 gives the integrator f(0, x₀)),
    // a step at a time, with its own buffers (the RK4 scratch k4 for its states, which an
    // adaptive run does not use) and result, merged below.
    Probe beside_probe;
    beside_probe.w = ws->beside_w.data();
    beside_probe.w_dot = ws->beside_w_dot.data();
    struct alignas(64) AlignedResult {
      RunResult r;
    } beside_aligned;
    RunResult& beside_result = beside_aligned.r;
    const size_t item_size = DenseItemSize(static_cast<size_t>(M), 4);
    std::optional<internal::RecordBeside> pipe;  // where the workspace has room for its ring
    if (options.record_beside && num_samples_ >= kMinSamplesRecordedBeside &&
        num_samples_ <= internal::RecordBeside::kMaxItems &&
        ws->beside.size() >= internal::RecordBeside::RingDoubles(item_size, kRecordBesideSteps)) {
      pipe.emplace(item_size, kRecordBesideSteps, ws->beside.data());
    }
    const bool beside = pipe && pipe->Start([record_step, p = &beside_probe, res = &beside_result,
                                             x = ws->k4.data()](int, const double* item) {
      return record_step(p, res, x, item);
    });
    int handed = 0;
    auto samples = [&](const double* item, size_t n) {
      if (beside) return pipe->Push(++handed, item, n, result.rhs_evaluations);
      return record_step(&probe, &result, ws->tmp.data(), item);
    };
    if (sc.timing.integrator == ContinuousIntegrator::kDopri5) {
      RunDopri5(M, limit, rhs, record, samples, ws, &result);
    } else {
      RunRadau5(M, limit, rhs, record, samples, ws, &result);
    }
    if (beside) {
      long rhs_at_refusal = 0;
      if (pipe->Finish(&rhs_at_refusal) >= 0) {
        // As the record in line: the run stops at the refused sample.
        result.status = beside_result.status;
        result.reason = beside_result.reason;
        result.rhs_evaluations = rhs_at_refusal;
      }
      if (beside_result.samples > 0) {
        result.samples = beside_result.samples;
        result.t_end = beside_result.t_end;
      }
    }
    result.metrics = metrics.Finish();
    return result;
  }
  for (int k = 0; k < num_samples_; ++k) {
    const double t = k * T;
    if (!record(k, s, ws->k1.data())) break;
    if (k + 1 == num_samples_) break;

    for (int j = 0; j < substeps; ++j) {
      const double ts = t + j * h;
      // Stage 0 of the first sub-step was evaluated for the record (k1 holds it).
      Rk4Step(
          M, h, s, ws->k1.data(), ws->k2.data(), ws->k3.data(), ws->k4.data(), ws->tmp.data(),
          [&](int stage, const double* x, double* dx) {
            rhs(stage == 0 ? ts : (stage == 3 ? ts + h : ts + 0.5 * h), x, dx);
          },
          /*k1_ready=*/j == 0);
      result.rhs_evaluations += j == 0 ? 3 : 4;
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

namespace {

// Hairer's first step (Solving ODEs I, II.4) for a method whose error estimate has order
// `order`, from x₀ and f₀ = f(0, x₀) with one more right-hand side (into f1).
template <class Rhs, class Norm>
double FirstStep(size_t m, const double* x, const double* f0, double t_final, int order,
                 const Rhs& rhs, const Norm& rms_scaled, double* stage, double* f1,
                 double* scratch) {
  const double d0 = rms_scaled(x, x, x);
  const double d1 = rms_scaled(f0, x, x);
  double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
  h0 = std::min(h0, t_final);
  for (size_t i = 0; i < m; ++i) stage[i] = x[i] + h0 * f0[i];
  rhs(h0, stage, f1);
  for (size_t i = 0; i < m; ++i) scratch[i] = (f1[i] - f0[i]) / h0;
  const double d2 = rms_scaled(scratch, x, x);
  const double h1 = std::max(d1, d2) <= 1e-15
                        ? std::max(1e-6, h0 * 1e-3)
                        : std::pow(0.01 / std::max(d1, d2), 1.0 / (order + 1));
  return std::min(100 * h0, h1);
}

// Why an adaptive integrator stops before its step attempt number `attempts` of step length h at
// t, or null. Its bounds: at most 100 attempts per controller period on average from the start up
// to sample `next` of a run of `num_samples` (the first 100 periods' 10 000 as a floor), so a
// tolerance that cannot be met stops the run where it starts to fail, not after the whole run's
// budget; and no step below 1e-12 s (1e-12 of t beyond 1 s). `over_budget` is the integrator's
// own reason for the first (it says what to take instead).
const char* AdaptiveStepRefusal(double attempts, int num_samples, int next, double h, double t,
                                const char* over_budget) {
  if (attempts > 100.0 * std::min(num_samples, std::max(next, 100))) return over_budget;
  if (!(h >= 1e-12 * std::max(1.0, std::abs(t)))) {
    return "the adaptive step fell below 1e-12 s (1e-12 of t beyond 1 s): timing.rtol and atol "
           "cannot be met here";
  }
  return nullptr;
}

double IntegerPower(double x, int n) {
  double p = 1.0;
  for (int i = 0; i < n; ++i) p *= x;
  return p;
}

}  // namespace

// The Dormand–Prince 5(4) pair with its free 4th-order dense output (Hairer, Nørsett & Wanner,
// Solving ODEs I, II.5 and II.6; the coefficients SciPy's RK45 uses), FSAL, the error of a step
// held to RMS(err_i / (atol + rtol max(|x_i|, |x_i,new|))) ≤ 1, the first step chosen as
// Hairer's, the next as 0.9 err^(−1/5) × h within [0.2, 10] × h. The record samples k T are read
// off the dense output; a step may span many of them. Bounded: at most 100 steps (accepted and
// rejected) per controller period on average, and a step no shorter than 1e-12 of the time.
template <class Rhs, class RecordFn, class SamplesFn>
void Simulator::RunDopri5(int M, double limit, const Rhs& rhs, const RecordFn& record,
                          const SamplesFn& samples, Workspace* ws, RunResult* result) const {
  static constexpr double kC[7] = {0.0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1.0, 1.0};
  static constexpr double kA[7][6] = {
      {},
      {1.0 / 5},
      {3.0 / 40, 9.0 / 40},
      {44.0 / 45, -56.0 / 15, 32.0 / 9},
      {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
      {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
      {35.0 / 384, 0.0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
  // The 5th-order solution minus the embedded 4th-order one.
  static constexpr double kE[7] = {71.0 / 57600,      0.0,        -71.0 / 16695, 71.0 / 1920,
                                   -17253.0 / 339200, 22.0 / 525, -1.0 / 40};
  // Dense output: x(t0 + θh) = x0 + h Σ_i k_i Σ_j P[i][j] θ^(j+1).
  static constexpr double kP[7][4] = {
      {1.0, -8048581381.0 / 2820520608, 8663915743.0 / 2820520608, -12715105075.0 / 11282082432},
      {0.0, 0.0, 0.0, 0.0},
      {0.0, 131558114200.0 / 32700410799, -68118460800.0 / 10900136933,
       87487479700.0 / 32700410799},
      {0.0, -1754552775.0 / 470086768, 14199869525.0 / 1410260304, -10690763975.0 / 1880347072},
      {0.0, 127303824393.0 / 49829197408, -318862633887.0 / 49829197408,
       701980252875.0 / 199316789632},
      {0.0, -282668133.0 / 205662961, 2019193451.0 / 616988883, -1453857185.0 / 822651844},
      {0.0, 40617522.0 / 29380423, -110615467.0 / 29380423, 69997945.0 / 29380423}};
  const TimingConfig& tm = scenario_.timing;
  const double T = tm.controller_period_s;
  const double t_final = (num_samples_ - 1) * T;
  const size_t m = static_cast<size_t>(M);
  double* x = ws->state.data();
  double* K[7];
  for (size_t i = 0; i < 7; ++i) K[i] = ws->dopri5.data() + i * m;
  double* x_new = ws->dopri5.data() + 7 * m;
  double* stage = ws->dopri5.data() + 8 * m;
  double* scratch = ws->dopri5.data() + 9 * m;
  const StepHandOver hand{num_samples_, T, t_final, m, ws->dopri5.data() + 10 * m};
  auto rms_scaled = [&](const double* v, const double* a, const double* b) {
    double sum = 0.0;
    for (size_t i = 0; i < m; ++i) {
      const double scale = tm.atol + tm.rtol * std::max(std::abs(a[i]), std::abs(b[i]));
      sum += (v[i] / scale) * (v[i] / scale);
    }
    return std::sqrt(sum / static_cast<double>(m));
  };
  auto diverged = [&](const char* why) {
    result->status = RunStatus::kDiverged;
    result->reason = why;
  };

  // Sample 0 gives f(0, x₀) (K[0]); then Hairer's first step.
  if (!record(0, x, K[0])) return;
  if (num_samples_ == 1) return;
  double h = FirstStep(m, x, K[0], t_final, 4, rhs, rms_scaled, stage, K[1], scratch);
  ++result->rhs_evaluations;
  double steps = 0.0;
  double t = 0.0;
  int next = 1;  // the next sample to record
  bool rejected = false;
  while (next < num_samples_) {
    if (const char* why = AdaptiveStepRefusal(
            ++steps, num_samples_, next, h, t,
            "the adaptive integrator needed more than 100 steps per controller period: loosen "
            "timing.rtol and atol, or take \"rk4\"")) {
      return diverged(why);
    }
    h = std::min(h, t_final - t);
    for (int st = 1; st < 7; ++st) {
      for (size_t i = 0; i < m; ++i) {
        double sum = 0.0;
        for (int j = 0; j < st; ++j) sum += kA[st][j] * K[j][i];
        (st == 6 ? x_new : stage)[i] = x[i] + h * sum;
      }
      rhs(t + kC[st] * h, st == 6 ? x_new : stage, K[st]);
      ++result->rhs_evaluations;
    }
    for (size_t i = 0; i < m; ++i) {
      double e = 0.0;
      for (int j = 0; j < 7; ++j) e += kE[j] * K[j][i];
      scratch[i] = h * e;
    }
    const double err = rms_scaled(scratch, x, x_new);
    if (!std::isfinite(err) || err > 1.0) {
      const double factor = std::isfinite(err) ? std::max(0.2, 0.9 * std::pow(err, -1.0 / 5)) : 0.2;
      h *= rejected ? std::min(factor, 0.5) : factor;
      rejected = true;
      continue;
    }
    // Accepted: the samples inside (t, t + h], off the dense output as a quartic in θ, then
    // advance.
    const double t_new = t + h;
    const auto quartic = [&](size_t i, double* c) {
      for (int d = 0; d < 4; ++d) {
        double sum = 0.0;
        for (int j = 0; j < 7; ++j) sum += K[j][i] * kP[j][d];
        c[static_cast<size_t>(d + 1) * m + i] = h * sum;
      }
    };
    if (!hand.Hand(&next, t, h, t_new, x, 4, quartic, samples)) return;
    for (size_t i = 0; i < m; ++i) x[i] = x_new[i];
    std::swap(K[0], K[6]);  // FSAL: f(t + h, x_new)
    t = t_new;
    if (!AllFiniteWithin(x, M, limit)) {
      return diverged("state not finite or beyond divergence.state_limit");
    }
    const double factor = err == 0.0 ? 10.0 : std::min(10.0, 0.9 * std::pow(err, -1.0 / 5));
    h *= rejected ? std::min(1.0, factor) : factor;
    rejected = false;
  }
}

// The Radau IIA method of order 5 with the simplified Newton iterations, error estimate and step
// control of Hairer & Wanner's RADAU5 (Solving ODEs II, IV.8), as SciPy's Radau has them: the
// Newton matrices (γ/h I − J) and ((α − iβ)/h I − J) factored once per step size and Jacobian;
// the Jacobian by forward differences, formed again when Newton converges slowly; the stages
// started from the previous step's collocation polynomial; the error held to
// RMS(err_i / (atol + rtol max(|x_i|, |x_i,new|))) ≤ 1; Gustafsson's predictive step control.
// The record samples are read off the collocation polynomial. Bounded as RunDopri5: at most 100
// step attempts per controller period on average, at most 6 Newton iterations per attempt, and a
// step no shorter than 1e-12 of the time.
template <class Rhs, class RecordFn, class SamplesFn>
void Simulator::RunRadau5(int M, double limit, const Rhs& rhs, const RecordFn& record,
                          const SamplesFn& samples, Workspace* ws, RunResult* result) const {
  using Complex = std::complex<double>;
  static constexpr int kNewtonMaxIterations = 6;
  const radau5::Tableau& tb = radau5::GetTableau();
  const TimingConfig& tm = scenario_.timing;
  const double T = tm.controller_period_s;
  const double t_final = (num_samples_ - 1) * T;
  const size_t m = static_cast<size_t>(M);
  const double newton_tol = std::max(10 * std::numeric_limits<double>::epsilon() / tm.rtol,
                                     std::min(0.03, std::sqrt(tm.rtol)));
  double* x = ws->state.data();
  double* jac = ws->radau5.data();  // row-major, ∂f_i/∂x_j at jac[i m + j]
  double* lu_real = jac + m * m;
  double* Z = lu_real + m * m;  // stage increments z_i = X_i − x, stage-major (3 × m)
  double* W = Z + 3 * m;        // T⁻¹ Z
  double* F = W + 3 * m;        // f at the stages
  double* Z_prev = F + 3 * m;   // the previous step's stages
  double* x_new = Z_prev + 3 * m;
  double* f0 = x_new + m;  // f(t, x)
  double* scale = f0 + m;  // the error norm's weights, 1 / (atol + rtol |x_i|)
  double* err = scale + m;
  double* stage = err + m;
  double* col = stage + m;
  double* scratch = col + m;
  const StepHandOver hand{num_samples_, T, t_final, m, scratch + m};
  Complex* lu_complex = ws->radau5_complex.data();
  Complex* dw_complex = lu_complex + m * m;
  int* piv_real = ws->radau5_pivots.data();
  int* piv_complex = piv_real + m;
  auto rms = [&](const double* v) {
    double sum = 0.0;
    for (size_t i = 0; i < m; ++i) sum += (v[i] * scale[i]) * (v[i] * scale[i]);
    return std::sqrt(sum / static_cast<double>(m));
  };
  auto rms_scaled = [&](const double* v, const double* a, const double* b) {
    for (size_t i = 0; i < m; ++i)
      scale[i] = 1.0 / (tm.atol + tm.rtol * std::max(std::abs(a[i]), std::abs(b[i])));
    return rms(v);
  };
  auto f = [&](double t, const double* state, double* d) {
    rhs(t, state, d);
    ++result->rhs_evaluations;
  };
  auto diverged = [&](const char* why) {
    result->status = RunStatus::kDiverged;
    result->reason = why;
  };
  // Forward differences about (t, x) with f(t, x) = fx, Hairer's increments.
  auto jacobian = [&](double t, const double* fx) {
    for (size_t i = 0; i < m; ++i) stage[i] = x[i];
    for (size_t j = 0; j < m; ++j) {
      const double delta =
          std::sqrt(std::numeric_limits<double>::epsilon() * std::max(1e-5, std::abs(x[j])));
      stage[j] = x[j] + delta;
      f(t, stage, col);
      stage[j] = x[j];
      for (size_t i = 0; i < m; ++i) jac[i * m + j] = (col[i] - fx[i]) / delta;
    }
  };
  auto factor = [&](double h) {
    const Complex mu_complex(tb.alpha / h, -tb.beta / h);
    for (size_t i = 0; i < m; ++i) {
      for (size_t j = 0; j < m; ++j) {
        const double d = i == j ? 1.0 : 0.0;
        lu_real[i * m + j] = tb.gamma / h * d - jac[i * m + j];
        lu_complex[i * m + j] = mu_complex * d - jac[i * m + j];
      }
    }
    return radau5::LuFactor(M, lu_real, piv_real) && radau5::LuFactor(M, lu_complex, piv_complex);
  };
  auto solve_real = [&](double* b) { radau5::LuSolve(M, lu_real, piv_real, b); };
  auto solve_complex = [&](Complex* b) { radau5::LuSolve(M, lu_complex, piv_complex, b); };
  // The simplified Newton iterations on the collocation system at (t, x) with step h, from the
  // stages in Z: whether they converged, in how many iterations, at what rate (−1: unknown).
  struct Newton {
    bool converged = false;
    int iterations = 0;
    double rate = -1.0;
  };
  auto solve_collocation = [&](double t, double h) {
    Newton nw;
    for (int s = 0; s < 3; ++s) {
      for (size_t i = 0; i < m; ++i) {
        double w = 0.0;
        for (int k = 0; k < 3; ++k) w += tb.ti[s][k] * Z[k * m + i];
        W[s * m + i] = w;
      }
    }
    double dw_norm_old = -1.0;
    for (int k = 0; k < kNewtonMaxIterations; ++k) {
      nw.iterations = k + 1;
      bool finite = true;
      for (int s = 0; s < 3; ++s) {
        for (size_t i = 0; i < m; ++i) stage[i] = x[i] + Z[s * m + i];
        f(t + tb.c[s] * h, stage, F + s * m);
        for (size_t i = 0; i < m; ++i) finite = finite && std::isfinite(F[s * m + i]);
      }
      if (!finite) return nw;
      // Right-hand sides of the transformed Newton equations (T⁻¹ F − Λ W / h).
      for (size_t i = 0; i < m; ++i) {
        double g[3];
        for (int s = 0; s < 3; ++s) {
          g[s] = tb.ti[s][0] * F[i] + tb.ti[s][1] * F[m + i] + tb.ti[s][2] * F[2 * m + i];
        }
        col[i] = g[0] - tb.gamma / h * W[i];
        dw_complex[i] = Complex(g[1], g[2]) -
                        Complex(tb.alpha / h, -tb.beta / h) * Complex(W[m + i], W[2 * m + i]);
      }
      solve_real(col);
      solve_complex(dw_complex);
      double sum = 0.0;
      for (size_t i = 0; i < m; ++i) {
        const double d[3] = {col[i], dw_complex[i].real(), dw_complex[i].imag()};
        for (int s = 0; s < 3; ++s) sum += (d[s] * scale[i]) * (d[s] * scale[i]);
      }
      const double dw_norm = std::sqrt(sum / static_cast<double>(3 * m));
      if (!std::isfinite(dw_norm)) return nw;
      if (dw_norm_old >= 0.0) nw.rate = dw_norm / dw_norm_old;
      if (nw.rate >= 0.0 && (nw.rate >= 1.0 || IntegerPower(nw.rate, kNewtonMaxIterations - k) /
                                                       (1.0 - nw.rate) * dw_norm >
                                                   newton_tol)) {
        return nw;
      }
      for (size_t i = 0; i < m; ++i) {
        W[i] += col[i];
        W[m + i] += dw_complex[i].real();
        W[2 * m + i] += dw_complex[i].imag();
      }
      for (int s = 0; s < 3; ++s) {
        for (size_t i = 0; i < m; ++i) {
          Z[s * m + i] = tb.t[s][0] * W[i] + tb.t[s][1] * W[m + i] + tb.t[s][2] * W[2 * m + i];
        }
      }
      if (dw_norm == 0.0 || (nw.rate >= 0.0 && nw.rate / (1.0 - nw.rate) * dw_norm < newton_tol)) {
        nw.converged = true;
        return nw;
      }
      dw_norm_old = dw_norm;
    }
    return nw;
  };
  // The step controller's safety factor, lower the more Newton iterations the step took.
  auto safety = [](const Newton& nw) {
    return 0.9 * (2 * kNewtonMaxIterations + 1) / (2 * kNewtonMaxIterations + nw.iterations);
  };
  // Gustafsson's predictive controller (IV.8 (8.25)).
  auto predict = [](double h, double h_old, double e, double e_old) {
    const double multiplier = (h_old > 0.0 && e_old >= 0.0 && e > 0.0)
                                  ? h / h_old * std::sqrt(std::sqrt(e_old / e))
                                  : 1.0;
    return e == 0.0 ? 10.0 : std::min(1.0, multiplier) / std::sqrt(std::sqrt(e));
  };
  // The previous step's collocation polynomial at θ less its end, z₃,prev: a stage's increment
  // from x extrapolated (the previous step went from x − z₃,prev to x).
  auto extrapolate = [&](double theta, double* out) {
    double q[3];
    for (int i = 0; i < 3; ++i) {
      q[i] = theta * (tb.p[i][0] + theta * (tb.p[i][1] + theta * tb.p[i][2]));
    }
    for (size_t j = 0; j < m; ++j) {
      out[j] =
          q[0] * Z_prev[j] + q[1] * Z_prev[m + j] + q[2] * Z_prev[2 * m + j] - Z_prev[2 * m + j];
    }
  };

  // Sample 0 gives f(0, x₀); then Hairer's first step for an order-3 error estimate.
  if (!record(0, x, f0)) return;
  if (num_samples_ == 1) return;
  double h = FirstStep(m, x, f0, t_final, 3, rhs, rms_scaled, stage, col, scratch);
  ++result->rhs_evaluations;
  jacobian(0.0, f0);
  bool current_jac = true;
  bool factored = false;
  bool have_prev = false;  // Z_prev holds the previous step's stages
  double h_prev = 0.0;     // its length
  double h_old = -1.0, err_old = -1.0;
  double attempts = 0.0;
  double t = 0.0;
  int next = 1;
  while (next < num_samples_) {
    bool rejected = false;
    Newton nw;
    double err_norm = 0.0;
    double t_new = t;
    for (;;) {
      if (const char* why = AdaptiveStepRefusal(
              ++attempts, num_samples_, next, h, t,
              "the adaptive integrator needed more than 100 steps per controller period: loosen "
              "timing.rtol and atol, or take \"dopri5\" (an implicit step cannot follow a loop "
              "that slides on sgn z2)")) {
        return diverged(why);
      }
      t_new = t + h;
      if (t_new >= t_final) t_new = t_final;
      const double h_step = t_new - t;
      if (h_step != h) factored = false;
      h = h_step;
      // The stages start from the previous step's polynomial, extrapolated:
      // z_s = p_prev(θ_s) − z₃,prev.
      if (have_prev) {
        for (int s = 0; s < 3; ++s) extrapolate(1.0 + tb.c[s] * h / h_prev, Z + s * m);
      } else {
        std::fill(Z, Z + 3 * m, 0.0);
      }
      for (size_t i = 0; i < m; ++i) scale[i] = 1.0 / (tm.atol + tm.rtol * std::abs(x[i]));
      for (;;) {
        if (!factored) factored = factor(h);
        nw = factored ? solve_collocation(t, h) : Newton{};
        if (nw.converged || current_jac) break;
        jacobian(t, f0);
        current_jac = true;
        factored = false;
      }
      if (!nw.converged) {
        h *= 0.5;
        factored = false;
        continue;
      }
      for (size_t i = 0; i < m; ++i) {
        x_new[i] = x[i] + Z[2 * m + i];
        err[i] = f0[i] + (tb.e[0] * Z[i] + tb.e[1] * Z[m + i] + tb.e[2] * Z[2 * m + i]) / h;
        col[i] = err[i];  // kept for a second estimate
      }
      solve_real(err);
      err_norm = rms_scaled(err, x, x_new);
      if (rejected && !(err_norm <= 1.0)) {
        // Hairer's second estimate after a rejection: err = (γ/h − J)⁻¹ (f(t, x + err) + …).
        for (size_t i = 0; i < m; ++i) stage[i] = x[i] + err[i];
        f(t, stage, scratch);
        for (size_t i = 0; i < m; ++i) err[i] = scratch[i] + col[i] - f0[i];
        solve_real(err);
        err_norm = rms(err);
      }
      if (err_norm <= 1.0) break;
      const double shrink = std::isfinite(err_norm)
                                ? std::max(0.2, safety(nw) * predict(h, h_old, err_norm, err_old))
                                : 0.2;
      h *= shrink;
      factored = false;
      rejected = true;
    }
    // Accepted: the samples inside (t, t_new] off the collocation polynomial, a cubic in θ,
    // then advance.
    const auto cubic = [&](size_t i, double* c) {
      for (int d = 0; d < 3; ++d) {
        c[static_cast<size_t>(d + 1) * m + i] =
            tb.p[0][d] * Z[i] + tb.p[1][d] * Z[m + i] + tb.p[2][d] * Z[2 * m + i];
      }
    };
    if (!hand.Hand(&next, t, h, t_new, x, 3, cubic, samples)) return;
    if (!AllFiniteWithin(x_new, M, limit)) {
      return diverged("state not finite or beyond divergence.state_limit");
    }
    const bool recompute_jac = nw.iterations > 2 && nw.rate > 1e-3;
    double grow = std::min(10.0, safety(nw) * predict(h, h_old, err_norm, err_old));
    if (rejected) grow = std::min(grow, 1.0);  // RADAU5: no longer a step after a rejected one
    if (!recompute_jac && grow < 1.2) {
      grow = 1.0;
    } else {
      factored = false;
    }
    std::copy(Z, Z + 3 * m, Z_prev);
    have_prev = true;
    h_prev = h;
    for (size_t i = 0; i < m; ++i) x[i] = x_new[i];
    t = t_new;
    if (next >= num_samples_) break;
    f(t, x, f0);
    if (recompute_jac) {
      jacobian(t, f0);
      current_jac = true;
    } else {
      current_jac = false;
    }
    h_old = h;
    err_old = err_norm;
    h *= grow;
  }
}

RunResult Simulator::Evaluate(Workspace* ws, bool record_trace, uint64_t seed,
                              const ControlLaw* controller, const EstimatorScales& estimator,
                              PrefixShare* share, TraceProgress* trace_progress,
                              bool record_beside) const {
  // A run from the shared prefix of its kind when there is one; else from t = 0, leaving its own.
  auto run = [&](RunOptions o) {
    if (!share || o.record_trace) return Run(ws, o);
    o.reuse_prefix = true;
    const bool adopted = share->Get(o.noise, &ws->prefix);
    if (!adopted) ws->prefix.valid = false;
    const RunResult result = Run(ws, o);
    if (!result.resumed && ws->prefix.valid) share->Put(o.noise, ws->prefix);
    share->Count(result.resumed);
    return result;
  };
  RunOptions noisy;
  noisy.record_trace = record_trace;
  noisy.trace_progress = trace_progress;
  noisy.record_beside = record_beside;
  noisy.seed = seed;
  noisy.controller = controller;
  noisy.estimator = estimator;
  if (!has_noise_) return run(noisy);
  RunOptions clean;
  clean.record_trace = false;
  clean.noise = false;
  clean.store_u = true;
  clean.controller = controller;
  clean.estimator = estimator;
  const RunResult clean_result = run(clean);
  noisy.u_clean =
      std::span<const double>(ws->u_samples.data(), static_cast<size_t>(clean_result.samples));
  return run(noisy);
}

bool PrefixShare::Get(bool noisy, Simulator::Workspace::Prefix* into) const {
  const std::lock_guard<std::mutex> lock(mutex_);
  const std::optional<Simulator::Workspace::Prefix>& kept = kept_[noisy ? 1 : 0];
  if (!kept || kept->state.size() != into->state.size() ||
      kept->latency_ring.size() != into->latency_ring.size() ||
      kept->y_sampled.size() != into->y_sampled.size() ||
      kept->meas_state.size() != into->meas_state.size()) {
    return false;
  }
  *into = *kept;
  return true;
}

long PrefixShare::resumed() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return resumed_;
}

long PrefixShare::runs() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return runs_;
}

void PrefixShare::Count(bool resumed) {
  const std::lock_guard<std::mutex> lock(mutex_);
  ++runs_;
  if (resumed) ++resumed_;
}

void PrefixShare::Put(bool noisy, const Simulator::Workspace::Prefix& prefix) {
  const std::lock_guard<std::mutex> lock(mutex_);
  std::optional<Simulator::Workspace::Prefix>& kept = kept_[noisy ? 1 : 0];
  if (!kept) kept = prefix;
}

}  // namespace bstune

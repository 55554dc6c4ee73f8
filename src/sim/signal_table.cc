// The time-only signals of a run (Simulator's SignalTable, SignalTableKey, SampleSignals): a
// sampled run's w, ẇ and reference at its samples and w at its RK4 stages, tabled once per distinct
// set of signals and timing, or evaluated as the run goes.
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "bstune/sim/simulator.h"
#include "sample_clock.h"

namespace bstune {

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

}  // namespace bstune

// A scenario's evaluation (Simulator::Evaluate: its noisy run and, for the noise amplification,
// its clean run first) and the prefix that the runs of scenarios differing only in their
// controller share (PrefixShare).
#include <mutex>
#include <optional>

#include "bstune/sim/simulator.h"

namespace bstune {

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

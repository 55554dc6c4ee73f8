// The bench's runs (bench.h): the sweep's tasks, their runs over threads and ranks with the
// prefixes of a case and seed shared, the nominal runs, and the headline metrics.
#include "bstune/bench/bench.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <stdexcept>
#include <tuple>

#include "bstune/sim/parallel.h"
#include "bstune/vehicle/truth_plant.h"

namespace bstune {

const std::vector<BenchMetric>& BenchMetrics() {
  static const std::vector<BenchMetric> metrics = {
      {"e1_max", "m", [](const BenchRow& r) { return r.metrics.e1_max_abs; }},
      {"e1_rms", "m", [](const BenchRow& r) { return r.metrics.e1_rms; }},
      {"e3_max", "rad", [](const BenchRow& r) { return r.metrics.x3_max_abs; }},
      {"e4_rms", "rad/s", [](const BenchRow& r) { return r.metrics.x4_rms; }},
      {"F_peak", "N", [](const BenchRow& r) { return r.metrics.u_max_abs; }},
      {"F_rms", "N", [](const BenchRow& r) { return r.metrics.u_rms; }},
      {"F_int_sq", "N^2 s", [](const BenchRow& r) { return r.metrics.u_integral_sq; }},
      {"F_total_variation", "N", [](const BenchRow& r) { return r.metrics.u_total_variation; }},
      {"F_tv_per_s", "N/s", [](const BenchRow& r) { return r.metrics.u_total_variation_per_s; }},
      {"F_at_limit", "1", [](const BenchRow& r) { return r.metrics.u_saturated_fraction; }},
      {"noise_amplification", "1", [](const BenchRow& r) { return r.metrics.noise_amplification; }},
      {"speed_lost", "m/s", [](const BenchRow& r) { return r.metrics.speed_lost; }},
      {"time_beyond_0.5m", "s", [](const BenchRow& r) { return r.metrics.time_beyond_offset_s; }},
      {"diverged", "1",
       [](const BenchRow& r) { return r.status == RunStatus::kDiverged ? 1.0 : 0.0; }},
  };
  return metrics;
}

// Mean and maximum of a metric over rows (non-finite values left out).
BenchAggregate AggregateRows(const std::vector<const BenchRow*>& rows, const BenchMetric& m) {
  double sum = 0, worst = -std::numeric_limits<double>::infinity();
  int n = 0;
  for (const BenchRow* r : rows) {
    const double v = m.get(*r);
    if (!std::isfinite(v)) continue;
    sum += v;
    worst = std::max(worst, v);
    ++n;
  }
  BenchAggregate a;
  if (n > 0) {
    a.mean = sum / n;
    a.worst = worst;
  }
  return a;
}

BenchAggregate AggregateMetric(const BenchResult& result, const std::string& controller,
                               const std::string& metric) {
  std::vector<const BenchRow*> rows;
  for (const BenchRow& r : result.rows) {
    if (r.controller == controller) rows.push_back(&r);
  }
  for (const BenchMetric& m : BenchMetrics()) {
    if (metric == m.name) return AggregateRows(rows, m);
  }
  throw std::invalid_argument("no bench metric \"" + metric + "\"");
}

std::vector<BenchTask> BenchTasks(const std::vector<BenchEntry>& entries) {
  std::vector<BenchTask> tasks;
  for (size_t e = 0; e < entries.size(); ++e) {
    const ScenarioSet& set = entries[e].set;
    for (size_t k = 0; k < set.cases.size(); ++k) {
      const bool noisy = set.cases[k].simulator->scenario().HasNoise();
      if (set.seeds.empty() || !noisy) {
        tasks.push_back({e, k, 0});
      } else {
        for (uint64_t s : set.seeds) tasks.push_back({e, k, s});
      }
    }
  }
  return tasks;
}

std::vector<BenchRow> BenchRows(const std::vector<BenchEntry>& entries,
                                const std::vector<BenchTask>& tasks) {
  std::vector<BenchRow> rows(tasks.size());
  for (size_t i = 0; i < tasks.size(); ++i) {
    const BenchTask& t = tasks[i];
    const ScenarioCase& c = entries[t.entry].set.cases[t.case_index];
    BenchRow& row = rows[i];
    row.controller = entries[t.entry].name;
    row.case_label = c.label;
    row.axis_values = c.axis_values;
    const Scenario& scenario = c.simulator->scenario();
    row.maneuver = scenario.name;
    if (const auto* car = dynamic_cast<const VehicleTruthPlant*>(scenario.plant.get())) {
      row.vehicle = car->vehicle().name;
    }
    row.seed = c.simulator->NoiseSeed(t.seed);
  }
  return rows;
}

double BenchPlantSteps(const std::vector<BenchEntry>& entries,
                       const std::vector<BenchTask>& tasks) {
  double steps = 0.0;
  for (const BenchTask& t : tasks) {
    steps += entries[t.entry].set.cases[t.case_index].simulator->plant_steps();
  }
  return steps;
}

BenchRunCounts RunBenchTasks(const std::vector<BenchEntry>& entries,
                             const std::vector<BenchTask>& tasks, const std::vector<char>& done,
                             const BenchRunOptions& options) {
  Team& team = options.team ? *options.team : SoloTeam();
  // The runs of one case and seed share what comes before their controller's start among the
  // entries of a class (the sweep's own case, sub-steps and length too).
  std::map<std::tuple<int, size_t, uint64_t, int, int>, PrefixShare> shares;
  std::vector<PrefixShare*> share_of(tasks.size(), nullptr);
  if (options.share_prefixes) {
    for (size_t i = 0; i < tasks.size(); ++i) {
      const BenchTask& t = tasks[i];
      const Simulator& sim = *entries[t.entry].set.cases[t.case_index].simulator;
      share_of[i] = &shares[{entries[t.entry].share_class, t.case_index, t.seed,
                             sim.scenario().timing.plant_substeps, sim.num_samples()}];
    }
  }
  std::vector<int> todo;
  for (size_t i = 0; i < tasks.size(); ++i) {
    if (!done[i]) todo.push_back(static_cast<int>(i));
  }
  // Each run where a thread of some rank is free; its bytes reach the leader.
  team.Map(
      static_cast<int>(todo.size()), ResolveThreads(options.threads),
      [&](int k, int /*worker*/, std::string* out) {
        const size_t i = static_cast<size_t>(todo[static_cast<size_t>(k)]);
        const BenchTask& t = tasks[i];
        const ScenarioCase& c = entries[t.entry].set.cases[t.case_index];
        Simulator::Workspace ws = c.simulator->MakeWorkspace(false);
        const RunResult r = c.simulator->Evaluate(&ws, false, t.seed, nullptr, {}, share_of[i]);
        BenchRow row;
        row.status = r.status;
        row.t_end = r.t_end;
        row.metrics = r.metrics;
        *out = options.encode(i, row);
      },
      [&](int /*k*/, std::string_view bytes) { options.on_result(bytes); });
  BenchRunCounts counts;
  for (const auto& [key, share] : shares) {
    counts.prefixes_shared += share.resumed();
    counts.runs_made += share.runs();
  }
  return counts;
}

BenchNominal RunBenchNominal(const std::string& controller, const Simulator& sim,
                             const std::optional<Gains>& gains, double limit_cycle_after_s,
                             Trace* trace) {
  Simulator::Workspace ws = sim.MakeWorkspace(true);
  // A gains file replaces the scenario's gains here as in the sweep's set.
  const std::unique_ptr<ControlLaw> law = gains ? sim.MakeController(*gains) : nullptr;
  const RunResult run = sim.Evaluate(&ws, true, 0, law.get());
  BenchNominal n;
  n.controller = controller;
  n.cycle = MeasureLimitCycle(ws.trace.ColumnValues("t"), ws.trace.ColumnValues("u"),
                              limit_cycle_after_s);
  n.u_rms = run.metrics.u_rms;
  n.u_tv_per_s = run.metrics.u_total_variation_per_s;
  n.u_at_limit = run.metrics.u_saturated_fraction;
  *trace = std::move(ws.trace);
  return n;
}

}  // namespace bstune

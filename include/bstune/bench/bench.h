// The bench's domain: every controller on every case and seed of a sweep (one ScenarioSet per
// controller), in parallel and deterministically over threads and ranks, the runs of one case
// and seed sharing what comes before their controller's start (PrefixShare); the results, the
// headline metrics and their aggregates. BENCH.json and the bench's files: io/bench_io.h.
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "bstune/control/gains.h"
#include "bstune/sim/metrics.h"
#include "bstune/sim/scenario_set.h"
#include "bstune/sim/simulator.h"
#include "bstune/sim/team.h"
#include "bstune/sim/trace.h"

namespace bstune {

/// One run: a controller on one case of the sweep with one seed.
struct BenchRow {
  std::string controller;
  std::string case_label;
  std::vector<std::string> axis_values;
  /// The case's scenario name (metrics.csv's `maneuver` where no sweep axis is named so) and its
  /// car: VEHICLE.json's name on the truth vehicle, empty on another plant (`vehicle`, the same).
  std::string maneuver, vehicle;
  uint64_t seed = 0;
  RunStatus status = RunStatus::kCompleted;
  double t_end = 0.0;
  Metrics metrics;
};

/// The headline metrics of a run, in metrics.csv order: name, unit, value.
struct BenchMetric {
  const char* name;
  const char* unit;
  double (*get)(const BenchRow&);
};
const std::vector<BenchMetric>& BenchMetrics();

/// A controller's nominal run (the job's nominal patch, noise-free as shipped): its limit cycle
/// after the transient (BenchJob::limit_cycle_after_s) and its brake activity over the window.
struct BenchNominal {
  std::string controller;
  LimitCycle cycle;
  double u_rms = std::numeric_limits<double>::quiet_NaN();
  double u_tv_per_s = std::numeric_limits<double>::quiet_NaN();
  double u_at_limit = std::numeric_limits<double>::quiet_NaN();
};

/// One controller against the reference on one metric, over the pairs of a maneuver (or the whole
/// sweep): paired.h computes and judges them.
struct PairedStat {
  std::string controller, reference, maneuver, metric;
  int n = 0;                          ///< pairs where both runs gave a finite value
  double mean_diff, ci_low, ci_high;  ///< mean of controller − reference, its 95 % CI
  double median_diff;
  double win_rate;    ///< share of pairs where the controller is lower (a tie counts a half)
  double p_wilcoxon;  ///< two-sided, normal approximation with ties and continuity corrected
};

struct BenchResult {
  std::vector<BenchRow> rows;            ///< controller-major, then case, then seed
  std::vector<BenchNominal> nominal;     ///< one per controller that ran
  std::vector<std::string> controllers;  ///< those that ran
  std::vector<std::string> notes;        ///< skipped controllers
  std::vector<std::string> files;        ///< written, metrics.csv and report.md first
  double time_s = 0.0;
  int resumed = 0;  ///< runs taken from the journal of a killed run (not run again)
  /// Runs (clean and noisy) this rank started at their controller's start from a prefix another
  /// controller's run left (BenchOptions::share_prefixes), of all the runs it made.
  long prefixes_shared = 0, runs_made = 0;
  /// The estimator every controller ran behind where the vehicle's sensors measure the plant:
  /// "kalman" or "kinematic"; empty without the vehicle's sensors.
  std::string estimator;
  /// Against the job's reference, over the whole sweep and per maneuver (BenchPaired; the
  /// leader's): what paired.csv holds.
  std::vector<PairedStat> paired;
};

/// Mean and maximum of a BenchMetrics() metric (by name) over a controller's runs, non-finite
/// values left out (NaN when none): what report.md, the CLI and the pipeline report show.
struct BenchAggregate {
  double mean = std::numeric_limits<double>::quiet_NaN();
  double worst = std::numeric_limits<double>::quiet_NaN();
};
/// The same over any rows (a controller's at one value of an axis).
BenchAggregate AggregateRows(const std::vector<const BenchRow*>& rows, const BenchMetric& metric);
BenchAggregate AggregateMetric(const BenchResult& result, const std::string& controller,
                               const std::string& metric);

/// One controller of a sweep, ready to run: its scenario set, the gains that replace its
/// scenarios' (a tuned proposed controller's), and its class: the controllers whose scenarios
/// differ in their controller block alone share a class, and their runs of one case and seed
/// share their prefixes.
struct BenchEntry {
  std::string name;
  ScenarioSet set;
  std::optional<Gains> gains;
  int share_class = 0;
};

/// One run of the sweep: an entry, a case of its set and a seed (0: the scenario's).
struct BenchTask {
  size_t entry = 0;
  size_t case_index = 0;
  uint64_t seed = 0;
};
/// Every run of the sweep, entry-major, then case, then seed (a case without noise once): the
/// rows' order.
std::vector<BenchTask> BenchTasks(const std::vector<BenchEntry>& entries);
/// The rows of the tasks, with their controller, case and seed (their results to come).
std::vector<BenchRow> BenchRows(const std::vector<BenchEntry>& entries,
                                const std::vector<BenchTask>& tasks);
/// The plant steps of the tasks (the work bound's unit, CheckPlantSteps).
double BenchPlantSteps(const std::vector<BenchEntry>& entries, const std::vector<BenchTask>& tasks);

/// How RunBenchTasks runs and hands its results over.
struct BenchRunOptions {
  int threads = 0;             ///< per rank; 0 = all cores
  bool share_prefixes = true;  ///< PrefixShare among a case and seed's runs of one class
  Team* team = nullptr;        ///< the ranks (null: this process)
  /// A run's result as the bytes that reach the leader (the journal's line, io/bench_io.h).
  std::function<std::string(size_t index, const BenchRow& row)> encode;
  /// On the leader, each result's bytes as they arrive (any order).
  std::function<void(std::string_view bytes)> on_result;
};
/// Counts of RunBenchTasks' runs: those that started at their controller's start from another's
/// prefix, of all this rank made.
struct BenchRunCounts {
  long prefixes_shared = 0, runs_made = 0;
};
/// Runs the tasks whose `done` is 0 where a thread of some rank is free (each in its own
/// workspace: the results are those of any thread and rank count).
BenchRunCounts RunBenchTasks(const std::vector<BenchEntry>& entries,
                             const std::vector<BenchTask>& tasks, const std::vector<char>& done,
                             const BenchRunOptions& options);

/// A controller's nominal run on `sim` (with `gains` replacing the scenario's): its limit cycle
/// after `limit_cycle_after_s`, its brake activity, and its trace into *trace.
BenchNominal RunBenchNominal(const std::string& controller, const Simulator& sim,
                             const std::optional<Gains>& gains, double limit_cycle_after_s,
                             Trace* trace);

}  // namespace bstune

// `bstune bench`: the proposed controller against the baselines on one scenario swept over
// plant, road, sensor and seed variations — BENCH.json in, metrics.csv, report.md and plots out.
// The format is documented in the README ("bstune bench").
#pragma once

#include <filesystem>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "bstune/io/tune_io.h"
#include "bstune/sim/simulator.h"

namespace bstune {

struct BenchController {
  std::string name;
  /// A merge patch for the scenario's "controller" block (type, params, gains), as JSON text.
  std::string controller_patch;
  /// A GAINS.json whose gains replace the controller's (e.g. from `bstune tune`); "" = none.
  std::string gains_path;
  /// Skip this controller (with a note) when gains_path does not exist, instead of failing.
  bool optional = false;
};

struct BenchJob {
  std::string path;
  std::string name;
  std::string description;
  std::string scenario_path;
  std::string scenario_text;  ///< the scenario after the job's "patch"
  /// A merge patch making the scenario the nominal point of the Fig. 8-style plot ("{}" = none).
  std::string nominal_patch = "{}";
  std::vector<BenchController> controllers;
  ScenarioSetSpec sweep;
  std::vector<std::string> axis_names;
};

/// Reads BENCH.json; throws ConfigError naming the file and the field.
BenchJob LoadBenchJob(const std::string& path);
BenchJob ParseBenchJob(const std::string& text, const std::string& origin);

/// One run: a controller on one case of the sweep with one seed.
struct BenchRow {
  std::string controller;
  std::string case_label;
  std::vector<std::string> axis_values;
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

struct BenchOptions {
  int threads = 0;  ///< 0 = all cores
  bool plots = true;
  /// Replaces a controller's gains_path by name (the pipeline passes its freshly tuned gains).
  std::vector<std::pair<std::string, std::string>> gains_override;
  std::function<void(const std::string&)> message;
};

struct BenchResult {
  std::vector<BenchRow> rows;            ///< controller-major, then case, then seed
  std::vector<std::string> controllers;  ///< those that ran
  std::vector<std::string> notes;        ///< skipped controllers
  std::vector<std::string> files;        ///< written, metrics.csv and report.md first
  double time_s = 0.0;
};

/// Runs every controller on every case and seed of the sweep (in parallel, deterministic), and
/// writes DIR/metrics.csv, DIR/report.md and the plots (each atomically).
BenchResult RunBench(const BenchJob& job, const std::filesystem::path& dir,
                     const BenchOptions& options);

/// Mean and maximum of a BenchMetrics() metric (by name) over a controller's runs, non-finite
/// values left out (NaN when none): what report.md, the CLI and the pipeline report show.
struct BenchAggregate {
  double mean = std::numeric_limits<double>::quiet_NaN();
  double worst = std::numeric_limits<double>::quiet_NaN();
};
BenchAggregate AggregateMetric(const BenchResult& result, const std::string& controller,
                               const std::string& metric);

/// metrics.csv: controller, case, the axes, seed, status, t_end, then BenchMetrics().
std::string BenchMetricsCsv(const BenchJob& job, const BenchResult& result);
/// report.md: per controller mean and worst over the sweep, per axis value, and the plots.
std::string BenchReportMarkdown(const BenchJob& job, const BenchResult& result);

}  // namespace bstune

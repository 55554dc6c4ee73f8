// JOB.json (what `bstune tune` reads) and the tuner's outputs: GAINS.json with the cost
// breakdown and what is needed to repeat the run, the history CSV, and the plots. The formats
// are documented in the README ("bstune tune", "JOB.json").
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "bstune/tune/tune.h"

namespace bstune {

/// How to build a scenario set: the nominal scenario's JSON, patched per case.
struct ScenarioSetSpec {
  struct Axis {
    std::string name;
    /// One merge patch (RFC 7386) per value, as JSON text, applied at the root of the scenario.
    std::vector<std::string> patches;
    std::vector<std::string> labels;
    bool model_uncertainty = false;  ///< values made from a MODEL.json's covariance
  };
  std::vector<Axis> axes;  ///< cases = the Cartesian product of the axes' values
  std::vector<uint64_t> seeds;
  /// Instead of every case running every seed: case c runs with the noise seed first_seed + c
  /// (first_seed = seeds[0], or 1), so a large set sees many noise realisations at the cost of one.
  bool seed_per_case = false;
};

struct ParetoSpec {
  bool enabled = false;
  /// The term traded against tracking: "noise" or "effort".
  std::string between = "noise";
  /// Weights of that term (tracking keeps its weight) to tune for, in order.
  std::vector<double> weights;
  int evaluations_per_point = 200;
};

struct TuneJob {
  std::string path;
  std::string name;
  std::string description;
  std::string scenario_path;
  std::string scenario_text;  ///< the nominal scenario after the job's "patch"
  /// The controller tuned: the scenario's (proposed or baseline), its gains from "start".
  ControllerSpec start;
  /// Further controllers to report the cost of (e.g. the paper's gains), by name.
  std::vector<std::pair<std::string, ControllerSpec>> compare;
  /// Every tunable gain of the controller; those the job does not free are fixed at the start.
  std::vector<TuneVariable> variables;
  /// The ṡ₂d sources to tune, the start's first: each is tuned on its own (tau free only with
  /// `difference`, L only with `levant`) and the lowest cost wins.
  std::vector<S2dSourceKind> sources;
  ScenarioSetSpec set_spec;
  ScenarioSetSpec validation_spec;
  bool has_validation = false;
  ScenarioSet set;         ///< built from set_spec
  ScenarioSet validation;  ///< built from validation_spec (no cases without one)
  CostOptions cost;
  TuneOptions algorithm;  ///< without stop flag and progress callback
  ParetoSpec pareto;
  std::vector<std::string> warnings;
};

/// Reads JOB.json (paths in it are relative to its directory). Throws ConfigError naming the file
/// and field.
TuneJob LoadTuneJob(const std::string& path);
TuneJob ParseTuneJob(const std::string& text, const std::string& origin);

/// Builds the scenario set of a spec (one Simulator per case). Throws ConfigError naming the job,
/// the case and the field.
ScenarioSet BuildScenarioSet(const TuneJob& job, const ScenarioSetSpec& spec);
/// The same over any scenario's JSON text (paths in it relative to `scenario_path`); `job_path`
/// names the source in errors; `gains`, if given, replace every case's gains.
ScenarioSet BuildScenarioSet(const std::string& scenario_text, const std::string& scenario_path,
                             const std::string& job_path, const ScenarioSetSpec& spec,
                             const Gains* gains = nullptr);

/// The nominal scenario of the job (its scenario file after the job's patch).
Scenario NominalScenario(const TuneJob& job);

/// A named cost evaluation for the outputs.
struct NamedCost {
  std::string name;
  ControllerSpec spec;
  CostBreakdown cost;
};

struct TuneReport {
  const TuneJob* job = nullptr;
  const TuneSummary* summary = nullptr;
  const CostEvaluator* evaluator = nullptr;  ///< labels and normalisers
  int threads = 1;
  std::vector<NamedCost> compare;     ///< on the tuning set: start, the job's compare, tuned
  std::vector<NamedCost> per_source;  ///< the best of each ṡ₂d source tuned
  std::vector<NamedCost> validation;  ///< on the validation set (empty if not run)
  std::vector<std::string> validation_labels;
  std::vector<std::string> files;  ///< the other outputs written (history, plots)
};

/// GAINS.json: {"gains": …, "controller": {"type", "params"} …, "job", "seed", "algorithm", "cost"
/// (breakdown per term and scenario), "compare", "validation", "versions", …}; `bstune simulate
/// --gains` reads it.
std::string TuneResultJson(const TuneReport& report);

/// The history as CSV: evaluation, phase, elapsed_s, cost and its terms, the free variables.
std::string TuneHistoryCsv(const TuneSummary& summary);

/// The library versions (bstune, NLopt, Ceres, Eigen) as "name version" pairs.
std::vector<std::pair<std::string, std::string>> LibraryVersions();

/// Draws STEM_convergence.png (cost and best so far against the evaluation) from the history.
/// Returns the files written (the PNG and its CSV). Throws std::runtime_error if gnuplot fails.
std::vector<std::string> PlotConvergence(const std::filesystem::path& dir, const std::string& stem,
                                         const TuneSummary& summary);

/// Simulates the nominal scenario with each gains set and draws STEM_before_after.png (e₁, u, z₂
/// against time); writes STEM_before_after.csv with the traces. Returns the files written.
std::vector<std::string> PlotBeforeAfter(
    const std::filesystem::path& dir, const std::string& stem, const Scenario& nominal,
    const std::vector<std::pair<std::string, ControllerSpec>>& gains);

/// One point of a Pareto front: the tuned gains for one weight of the traded term.
struct ParetoPoint {
  double weight = 0.0;
  ControllerSpec spec;
  CostBreakdown cost;
};

/// STEM_pareto.csv (the tuned point per weight, and the non-dominated evaluated points) and
/// STEM_pareto.png (all evaluations, the front, and the marked reference gains).
std::vector<std::string> WritePareto(const std::filesystem::path& dir, const std::string& stem,
                                     const std::string& between,
                                     const std::vector<ParetoPoint>& points,
                                     const std::vector<TuneHistoryRow>& evaluated,
                                     const std::vector<NamedCost>& marked);

/// What `bstune tune` does beyond the optimisation itself.
struct TuneRunOptions {
  int threads = 0;           ///< 0 = all cores
  uint64_t seed = 0;         ///< replaces algorithm.seed when nonzero
  int max_evaluations = -1;  ///< caps global + local evaluations when >= 0 (split as in the job)
  double max_time_s = -1.0;  ///< replaces algorithm.max_time_s when >= 0
  bool validate = false;     ///< evaluate on the job's validation set afterwards
  bool pareto = false;       ///< run the job's Pareto sweep afterwards
  bool plots = true;
  const std::atomic<bool>* stop = nullptr;
  std::function<void(const TuneProgress&)> progress;
  std::function<void(const std::string&)> message;  ///< stage lines ("tuning 21 runs …")
};

struct TuneRunResult {
  TuneSummary summary;  ///< of the winning ṡ₂d source (history: every source's evaluations)
  /// The best of each ṡ₂d source tuned, in the job's order.
  std::vector<NamedCost> per_source;
  std::vector<NamedCost> compare;     ///< start, the job's compare gains, tuned (tuning set)
  std::vector<NamedCost> validation;  ///< the same on the validation set
  std::vector<ParetoPoint> pareto;
  std::vector<std::string> files;  ///< every file written, GAINS.json first
  std::vector<std::string> warnings;
  bool interrupted = false;
};

/// The files RunTuneJob writes beside GAINS.json (history, and with plots the figures and their
/// data), each checked before the first evaluation.
std::vector<std::string> TuneOutputFiles(const std::filesystem::path& gains_path,
                                         const TuneRunOptions& options);

/// Runs a job end to end: normalise at the start, tune, compare, optionally validate and sweep
/// the Pareto front, and write GAINS.json (atomically; also when interrupted, with the best
/// gains so far), STEM_history.csv and the plots beside it. Every output location is checked
/// before the first evaluation (ConfigError naming the path).
TuneRunResult RunTuneJob(const TuneJob& job, const std::filesystem::path& gains_path,
                         const TuneRunOptions& options);

}  // namespace bstune

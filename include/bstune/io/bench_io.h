// BENCH.json (what `bstune bench` reads: the proposed controller against the baselines on one
// scenario swept over plant, road, sensor and seed variations) and its outputs: metrics.csv,
// report.md, the journal and the plots; the runs themselves are bench/bench.h's. The formats are
// documented in docs/bench.md.
#pragma once

#include <filesystem>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "bstune/bench/bench.h"
#include "bstune/bench/paired.h"
#include "bstune/io/scenario_set_io.h"
#include "bstune/sim/simulator.h"
#include "bstune/sim/trace.h"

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
  /// The nominal run's limit cycle is measured on t ≥ this [s] (after the transient).
  double limit_cycle_after_s = 8.0;
  std::vector<BenchController> controllers;
  /// The controller the others are compared with in paired.csv ("reference"; default: the last
  /// controller, the tuned proposed one in the shipped jobs).
  std::string reference;
  ScenarioSetSpec sweep;
  std::vector<std::string> axis_names;
};

/// Reads BENCH.json; throws ConfigError naming the file and the field.
BenchJob LoadBenchJob(const std::string& path);
BenchJob ParseBenchJob(const std::string& text, const std::string& origin);

/// One controller of the job, ready to run: its scenario (the job's, with the controller block
/// patched, and with a tuned baseline's controller block from its GAINS.json) and the gains that
/// replace the scenario's (from a tuned proposed controller's GAINS.json).
struct BenchControllerRun {
  std::string scenario_text;
  std::optional<Gains> gains;
};
/// A controller's scenario text without its controller block: two controllers with equal ones
/// run one scenario but for the controller (RunBench shares their runs' prefixes).
std::string ScenarioWithoutController(const std::string& scenario_text);
/// Resolves a controller with the GAINS.json at `gains_path` (its own or an override; "" =
/// none). A missing file is a ConfigError naming the field, or std::nullopt for an optional
/// controller (skipped).
std::optional<BenchControllerRun> ResolveBenchController(const BenchJob& job,
                                                         const BenchController& controller,
                                                         const std::string& gains_path);
/// A controller's scenario with the job's nominal patch (the nominal plot's run).
std::string BenchNominalScenario(const BenchJob& job, const std::string& scenario_text);

/// bench's journal, DIR/metrics.journal.csv: every run's full result as it completes (round-trip
/// digits, any order), so that `bench --resume` skips the runs already done. Its first line names
/// the sweep (a fingerprint of every run's scenario, gains, case and seed, the files they read,
/// and bstune's version) and its size; each row ends in a check of its cells from the
/// fingerprint, so that an edited row or another sweep's is refused.
std::string BenchJournalHeader(uint64_t fingerprint, size_t runs);
std::string BenchJournalLine(size_t index, const BenchRow& row, uint64_t fingerprint);
struct BenchJournalEntry {
  size_t index = 0;
  RunStatus status = RunStatus::kCompleted;
  double t_end = 0.0;
  Metrics metrics;
  std::string line;  ///< as written, with its '\n'
};
/// The largest journal `--resume` reads (about 300 B a run).
inline constexpr size_t kMaxBenchJournalBytes = size_t{1} << 30;
/// Reads a journal back: its complete lines (a partial last line, from a killed run, is dropped).
/// Throws ConfigError naming the file and line if it is another sweep's or malformed.
std::vector<BenchJournalEntry> ReadBenchJournal(const std::string& path, uint64_t fingerprint,
                                                size_t runs);
/// The same from its text (`origin` names it in errors).
std::vector<BenchJournalEntry> ParseBenchJournal(const std::string& text, const std::string& origin,
                                                 uint64_t fingerprint, size_t runs);
/// One line of a journal (BenchJournalLine's, with or without its '\n'); `where` names it in
/// errors. Also how a run's result reaches the leader of an MPI job.
BenchJournalEntry ParseBenchJournalLine(std::string_view line, const std::string& where,
                                        size_t runs, uint64_t fingerprint);
/// A replay (`tune --resume`, `bench --resume`) simulates again the first of the rows it took and
/// about one in kReplayCheckEvery more, chosen by the job's fingerprint (`salt`): row `index` is
/// checked when ReplayChecked is true. Each must give its row bit for bit.
inline constexpr uint64_t kReplayCheckEvery = 50;
bool ReplayChecked(uint64_t salt, size_t index);
/// A config's JSON text as it decides a result, for a fingerprint: without its descriptions and
/// without the paths it names ("scenario", "file", "vehicle": FingerprintReferencedFiles covers
/// what they hold), so that a job moved to another directory is the same job.
std::string ConfigForFingerprint(const std::string& json_text);
/// Continues `hash` with the bytes of every file a config's JSON text names by a "file" or a
/// "vehicle" key (a model, a vehicle; resolved from `origin`'s directory): what a scenario reads
/// besides its own text, as JSON without its `time_s`, `elapsed_s` and `log` (the time a fit took
/// and where its logs lay decide no cost). A file that cannot be read adds its name only.
uint64_t FingerprintReferencedFiles(const std::string& json_text, const std::string& origin,
                                    uint64_t hash);

/// metrics.csv: controller, case, the axes, seed, status, t_end, then BenchMetrics().
std::string BenchMetricsCsv(const BenchJob& job, const BenchResult& result);
/// report.md: per controller mean and worst over the sweep, per axis value, and the plots.
std::string BenchReportMarkdown(const BenchJob& job, const BenchResult& result);
/// paired.csv of PairedStatistics (every controller against the job's reference; the maneuver is
/// the job's name), one row per controller and metric: controller, reference, maneuver, metric,
/// n, mean_diff, ci_low, ci_high, median_diff, win_rate, p_wilcoxon, verdict.
std::string BenchPairedCsv(const std::vector<PairedStat>& stats);
/// report.md's section of them: the headline metrics' mean differences with their CIs, win
/// rates, p-values and verdicts, and one sentence per controller that says only what the CI
/// supports.
std::string BenchPairedMarkdown(const std::vector<PairedStat>& stats);

/// The bench's figures: nominal.png and nominal_input.png (e₁ and F_bs of the nominal run as small
/// multiples, one panel per controller on one scale; nominal.csv their data), paired.png (the
/// forest plot of `paired`: each controller's mean difference from the reference with its 95 % CI,
/// per headline metric; forest.csv) and distribution.png (the spread of the headline metrics per
/// controller; distribution.csv). Returns the files written.
std::vector<std::string> PlotBench(const std::filesystem::path& dir, const BenchJob& job,
                                   const BenchResult& result,
                                   const std::vector<std::pair<std::string, Trace>>& nominal,
                                   const std::vector<PairedStat>& paired);

}  // namespace bstune

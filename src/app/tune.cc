// `bstune tune` as a library call: the job's whole run and its outputs.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <optional>

#include "bstune/app/tune.h"
#include "bstune/format.h"
#include "bstune/io/atomic_file.h"

namespace bstune {

namespace {

std::string Percent(double better, double worse) {
  if (!(worse > 0.0) || !std::isfinite(better) || !std::isfinite(worse)) {
    return std::string(kMissingNumber);
  }
  const double change = 100.0 * (1.0 - better / worse);
  return FormatNumber(std::abs(change), "%.1f %%") + (change >= 0.0 ? " lower" : " higher");
}

// The nominal scenario run with each named controller, for the before-and-after plot
// (infeasible gains have no trace).
std::vector<std::pair<std::string, Trace>> NominalTraces(
    const Scenario& nominal, const std::vector<std::pair<std::string, ControllerSpec>>& specs) {
  const Simulator sim(nominal);
  std::vector<std::pair<std::string, Trace>> traces;
  for (const auto& [name, spec] : specs) {
    Simulator::Workspace ws = sim.MakeWorkspace(true);
    std::unique_ptr<ControlLaw> ctrl;
    try {
      ctrl = sim.MakeController(spec);
    } catch (const ConfigError&) {
      continue;
    }
    sim.Evaluate(&ws, true, 0, ctrl.get(), spec.estimator);
    traces.emplace_back(name, ws.trace);
  }
  return traces;
}

// STEM_history.csv as the run goes: every row appended as it is evaluated. When resuming, the
// rows replayed from the history are already there; the file is rewritten (atomically, with the
// rows so far) at the first row that is new, then grows again.
class HistoryJournal {
 public:
  HistoryJournal(std::filesystem::path path, std::string header,
                 std::vector<TuneHistoryRecord> existing)
      : path_(std::move(path)), header_(std::move(header)), existing_(std::move(existing)) {
    if (existing_.empty()) file_ = JournalFile(path_, header_);
  }

  void Add(std::string line) {
    if (file_.is_open()) {
      file_.Append(line);
      return;
    }
    // Still replaying: the lines so far are kept until the first that the file does not hold.
    written_.push_back(std::move(line));
    const size_t k = written_.size();
    if (k <= existing_.size() && existing_[k - 1].line == written_.back()) return;
    std::string head = header_;
    for (const std::string& l : written_) head += l;
    file_ = JournalFile(path_, head);
    existing_.clear();
    written_.clear();
  }

 private:
  std::filesystem::path path_;
  std::string header_;
  std::vector<TuneHistoryRecord> existing_;
  std::vector<std::string> written_;
  JournalFile file_;
};

// The variables a source searches: the job's free ones, with tau only for `difference` and L
// only for `levant`.
std::vector<TuneVariable> VariablesFor(const TuneJob& job, S2dSourceKind kind) {
  std::vector<TuneVariable> variables = job.variables;
  for (TuneVariable& v : variables) {
    if ((v.name == "tau" && kind != S2dSourceKind::kDifference) ||
        (v.name == "L" && kind != S2dSourceKind::kLevant)) {
      v.fixed = true;
    }
  }
  return variables;
}

}  // namespace

std::vector<std::string> TuneOutputFiles(const std::filesystem::path& gains_path,
                                         const TuneRunOptions& run) {
  const std::filesystem::path dir = gains_path.has_parent_path() ? gains_path.parent_path() : ".";
  const std::string stem = gains_path.stem().string();
  std::vector<std::string> files = {(dir / (stem + "_history.csv")).string()};
  if (run.plots) {
    for (const char* suffix : {"_convergence.csv", "_convergence.png", "_before_after.csv",
                               "_before_after.png", "_pareto.csv", "_pareto.png"}) {
      files.push_back((dir / (stem + suffix)).string());
    }
  }
  return files;
}

TuneRunSummary RunTuneJob(const TuneJob& job, const std::filesystem::path& gains_path,
                          const TuneRunOptions& run) {
  TuneRunSummary result;
  Team& team = run.team ? *run.team : SoloTeam();
  const bool leader = team.leader();  // the only rank that prints and writes
  auto message = [&](const std::string& m) {
    if (run.message && leader) run.message(m);
  };
  // Ctrl-C (or a scheduler's SIGTERM) as the leader saw it, on every rank.
  auto stopped = [&] { return team.Agree(run.stop && run.stop->load()); };
  // Every output location, before the first evaluation.
  if (leader) {
    CheckOutputFile(gains_path);
    for (const std::string& file : TuneOutputFiles(gains_path, run)) CheckOutputFile(file);
  }
  TuneOptions options = job.algorithm;
  if (run.seed != 0) options.seed = run.seed;
  if (run.max_time_s >= 0.0) options.max_time_s = run.max_time_s;
  if (run.max_evaluations < -1) {
    throw ConfigError("", "--max-evals",
                      "must be >= 0 (" + std::to_string(run.max_evaluations) + ")");
  }
  if (!(run.max_time_s >= 0.0) && run.max_time_s != -1.0) {
    throw ConfigError("", "--max-time", "must be >= 0 s");
  }
  if (run.max_evaluations >= 0) {
    const int total = std::max(1, options.global_evaluations + options.local_evaluations);
    const int g = static_cast<int>(std::llround(static_cast<double>(run.max_evaluations) *
                                                options.global_evaluations / total));
    options.global_evaluations = g;
    options.local_evaluations = std::max(0, run.max_evaluations - g);
  }
  options.stop = run.stop;
  if (leader) options.progress = run.progress;
  std::string error;
  if (!options.IsValid(&error)) throw ConfigError(job.path, "algorithm", error);
  if (!run.no_limit) {
    try {
      CheckPlantSteps(job.set.plant_steps(), "set");
      if (job.has_validation) CheckPlantSteps(job.validation.plant_steps(), "validation");
    } catch (const ConfigError& e) {
      throw ConfigError(job.path, e.field(), "one evaluation: " + e.message());
    }
  }

  CostEvaluator evaluator(job.set, job.cost, run.threads, &team);
  message("tuning " + job.name + ": " + std::to_string(job.set.cases.size()) + " case(s) x " +
          std::to_string(std::max<size_t>(1, job.set.seeds.size())) +
          " seed(s) = " + std::to_string(job.set.runs()) + " run(s) per evaluation on " +
          (team.size() > 1 ? std::to_string(team.size()) + " ranks x " : std::string()) +
          std::to_string(evaluator.threads()) + " thread(s); " + ToString(options.global) + " (" +
          std::to_string(options.global_evaluations) + ") then " + ToString(options.local) + " (" +
          std::to_string(options.local_evaluations) + ")");
  result.warnings = job.warnings;
  if (const auto& sub = job.set.substeps) {
    message(SubstepsSummary(*sub));
    if (!sub->held) result.warnings.push_back(SubstepsWarning(*sub));
  }
  const std::string controller_why = LockstepUnsupported(job.start);
  if (team.size() > 1) {
    message("evaluation: one run at a time (the ranks share the runs)");
  } else if (evaluator.lockstep_batches() > 0 && !controller_why.empty()) {
    // The set could run in lock-step, the controller cannot (a gain schedule, `levant`).
    message("evaluation: one run at a time (the controller: " + controller_why + ")");
  } else if (evaluator.lockstep_batches() > 0) {
    message("evaluation: lock-step, " + std::to_string(evaluator.lockstep_batches()) +
            " batch(es) of up to " + std::to_string(kLockstepLanes) + " runs (" +
            LockstepDefaultInstructionSet() + "; the same bits as one run at a time)");
  } else {
    message("evaluation: one run at a time (" + evaluator.why_not_lockstep() + ")");
  }
  // Normalise at the start, or at the job's named compare gains (a shared cost across jobs).
  ControllerSpec normaliser = job.start;
  for (const auto& [name, spec] : job.compare) {
    if (name == job.cost.normalise_with) normaliser = spec;
  }
  for (const std::string& w : evaluator.Normalise(normaliser, job.compare)) {
    result.warnings.push_back(w);
  }

  // The history's columns: every variable some source searches, in the job's order of sources.
  std::vector<std::string> free_names;
  std::vector<ParamRef> free_refs;
  for (S2dSourceKind kind : job.sources) {
    for (const TuneVariable& v : VariablesFor(job, kind)) {
      if (v.fixed || std::find(free_names.begin(), free_names.end(), v.name) != free_names.end()) {
        continue;
      }
      free_names.push_back(v.name);
      free_refs.push_back(v.ref);
    }
  }
  const std::filesystem::path history_path =
      (gains_path.has_parent_path() ? gains_path.parent_path() : std::filesystem::path(".")) /
      (gains_path.stem().string() + "_history.csv");
  const std::string history_name = history_path.string();
  EvaluationCache cache(free_refs, history_name);
  std::vector<TuneHistoryRecord> recorded;
  if (run.resume) {
    // The leader reads the history, every rank parses the same text (the leader rewrites the
    // file once the run goes on).
    if (const std::optional<std::string> text =
            ReadJournalOnLeader(team, history_path, kMaxHistoryBytes)) {
      recorded = ParseTuneHistory(*text, history_name, free_names);
      for (const TuneHistoryRecord& r : recorded) {
        // The phase names the source after the first ("levant:global").
        S2dSourceKind kind = job.sources.front();
        if (const size_t colon = r.phase.find(':'); colon != std::string::npos) {
          const auto parsed = S2dSourceFromString(r.phase.substr(0, colon));
          if (!parsed) {
            throw ConfigError(history_name, "phase", "\"" + r.phase + "\" names no ṡ₂d source");
          }
          kind = *parsed;
        }
        cache.Add(kind, r.values, {r.cost, r.elapsed_s});
      }
      message("resuming from " + history_name + ": " + std::to_string(recorded.size()) +
              " evaluation(s) recorded, replayed without simulating");
      options.cache = &cache;
    } else {
      message("nothing to resume (no " + history_name + "): starting afresh");
    }
  }
  std::optional<HistoryJournal> journal;
  if (leader) journal.emplace(history_path, TuneHistoryHeader(free_names), std::move(recorded));

  // One tuning per ṡ₂d source (the start's first); the lowest cost wins.
  TuneOptions as_run = options;  // for GAINS.json
  as_run.cache = nullptr;
  // A wall-clock budget holds for the whole run, over every source.
  TuneSummary& s = result.summary;
  const auto t0 = std::chrono::steady_clock::now();
  const double max_time_s = options.max_time_s;
  for (size_t i = 0; i < job.sources.size(); ++i) {
    const S2dSourceKind kind = job.sources[i];
    if (i > 0 && (stopped() || s.termination == Termination::kError ||
                  s.termination == Termination::kTime)) {
      break;
    }
    if (max_time_s > 0.0) {
      const double used =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      if (i > 0 && team.Agree(used >= max_time_s)) {
        s.termination = Termination::kTime;
        break;
      }
      options.max_time_s = std::max(1e-3, max_time_s - used);
    }
    ControllerSpec start = job.start;
    start.gains.s2d.kind = kind;
    const std::vector<TuneVariable> variables = VariablesFor(job, kind);
    // A row of this source as the merged history holds it: after the first source, numbered on
    // from the sources before, its phase named ("levant:global"), best only if better than them.
    auto merged = [&, i, kind](TuneHistoryRow row) {
      if (i == 0) return row;
      row.evaluation += s.evaluations;
      row.phase = std::string(ToString(kind)) + ":" + row.phase;
      row.best_so_far = row.best_so_far && row.cost.total < s.best_cost.total;
      return row;
    };
    // Every row to the journal as it is evaluated, as the merged history below will hold it.
    options.record = [&journal, &free_names, merged](const TuneHistoryRow& r) {
      if (journal) journal->Add(TuneHistoryLine(merged(r), free_names));
    };
    if (job.sources.size() > 1) {
      message(std::string("  s2d source ") + ToString(kind) + " (" + std::to_string(i + 1) + "/" +
              std::to_string(job.sources.size()) + ")");
    }
    TuneSummary one;
    Tune(options, variables, start, &evaluator, &one);
    result.per_source.push_back(
        {job.sources.size() > 1 || job.start.kind == ControllerKind::kBackstepping
             ? ToString(kind)
             : job.start.Name(),
         one.best, one.best_cost});
    if (i == 0) {
      s = std::move(one);
      continue;
    }
    // Merge: the history continues the numbering; the start stays the job's start.
    for (TuneHistoryRow& row : one.history) s.history.push_back(merged(std::move(row)));
    s.evaluations += one.evaluations;
    s.replayed += one.replayed;
    s.time_in_seconds += one.time_in_seconds;
    for (const std::string& w : one.warnings) s.warnings.push_back(w);
    if (one.termination != Termination::kBudget && one.termination != Termination::kConverged) {
      s.termination = one.termination;
      s.error = one.error;
    }
    if (one.best_cost.total < s.best_cost.total) {
      s.best = one.best;
      s.best_cost = one.best_cost;
    }
  }
  s.free_names = free_names;  // every source's, in the history's column order
  for (const std::string& w : s.warnings) result.warnings.push_back(w);
  result.interrupted = s.termination == Termination::kInterrupted;
  result.replayed = s.replayed;
  if (run.resume && options.cache) {
    message("resumed: " + std::to_string(s.replayed) + " of " + std::to_string(s.evaluations) +
            " evaluation(s) replayed from " + history_name);
  }
  message(s.BriefReport());

  // The start, the job's reference gains and the tuned gains on the tuning set.
  result.compare.push_back({"start", s.start, s.start_cost});
  for (const auto& [name, g] : job.compare) {
    if (stopped()) break;
    result.compare.push_back({name, g, evaluator.Evaluate(g)});
  }
  result.compare.push_back({"tuned", s.best, s.best_cost});
  for (size_t i = 1; i + 1 < result.compare.size(); ++i) {
    message("  tuned vs " + result.compare[i].name + ": cost " +
            std::to_string(result.compare[i].cost.total) + " -> " +
            std::to_string(s.best_cost.total) + " (" +
            Percent(s.best_cost.total, result.compare[i].cost.total) + ")");
  }

  // Pareto sweep: a local tuning per weight of the traded term, warm-started from the previous.
  if (run.pareto && job.pareto.enabled && !result.interrupted) {
    TuneOptions po = options;
    po.global = Algorithm::kNone;
    po.local_evaluations = job.pareto.evaluations_per_point;
    po.max_time_s = 0.0;
    po.progress = nullptr;
    po.record = nullptr;  // the Pareto points are not in the history
    po.cache = nullptr;   // other weights: another cost
    ControllerSpec from = s.best;
    std::vector<TuneHistoryRow> evaluated = s.history;
    for (double w : job.pareto.weights) {
      if (stopped()) break;
      CostOptions* co = evaluator.mutable_options();
      const double saved = job.pareto.between == "noise" ? co->w_noise : co->w_effort;
      (job.pareto.between == "noise" ? co->w_noise : co->w_effort) = w;
      TuneSummary ps;
      Tune(po, job.variables, from, &evaluator, &ps);
      (job.pareto.between == "noise" ? co->w_noise : co->w_effort) = saved;
      result.pareto.push_back({w, ps.best, ps.best_cost});
      from = ps.best;
      evaluated.insert(evaluated.end(), ps.history.begin(), ps.history.end());
      message(
          "  pareto: " + job.pareto.between + " weight " + std::to_string(w) + ": tracking " +
          std::to_string(ps.best_cost.tracking) + ", " + job.pareto.between + " " +
          std::to_string(job.pareto.between == "noise" ? ps.best_cost.noise : ps.best_cost.effort));
    }
    if (run.plots && leader) {
      const std::vector<NamedCost> marked(result.compare.begin(), result.compare.end());
      try {
        for (const std::string& f :
             WritePareto(gains_path.has_parent_path() ? gains_path.parent_path() : ".",
                         gains_path.stem().string(), job.pareto.between, result.pareto, evaluated,
                         marked)) {
          result.files.push_back(f);
        }
      } catch (const std::exception& e) {
        result.warnings.push_back(std::string("pareto plot skipped: ") + e.what());
      }
    }
  }

  // Validation on cases and seeds the tuning did not see, normalised as the tuning set.
  std::vector<std::string> validation_labels;
  if (run.validate && job.has_validation && !stopped()) {
    CostEvaluator v(job.validation, job.cost, run.threads, &team);
    v.SetScales(evaluator.tracking_scale(), evaluator.effort_scale(), evaluator.noise_scale(),
                evaluator.chatter_scale());
    for (const NamedCost& c : result.compare) {
      result.validation.push_back({c.name, c.spec, v.Evaluate(c.spec)});
    }
    for (const ScenarioCase& c : job.validation.cases) validation_labels.push_back(c.label);
    const double tuned = result.validation.back().cost.total;
    for (size_t i = 0; i + 1 < result.validation.size(); ++i) {
      message("  validation (" + std::to_string(job.validation.runs()) +
              " runs): " + result.validation[i].name + " " +
              std::to_string(result.validation[i].cost.total) + " -> tuned " +
              std::to_string(tuned) + " (" + Percent(tuned, result.validation[i].cost.total) + ")");
    }
  }

  const std::filesystem::path dir = gains_path.has_parent_path() ? gains_path.parent_path() : ".";
  const std::string stem = gains_path.stem().string();
  if (!leader) return result;  // the leader writes
  std::vector<std::string> files;
  WriteFileAtomic(history_path, TuneHistoryCsv(s));
  files.push_back(stem + "_history.csv");
  if (run.plots) {
    try {
      for (const std::string& f : PlotConvergence(dir, stem, s)) files.push_back(f);
      std::vector<std::pair<std::string, ControllerSpec>> shown;
      for (const NamedCost& c : result.compare) shown.emplace_back(c.name, c.spec);
      const Scenario nominal = NominalScenario(job);
      for (const std::string& f :
           PlotBeforeAfter(dir, stem, nominal.name, NominalTraces(nominal, shown))) {
        files.push_back(f);
      }
    } catch (const std::exception& e) {
      result.warnings.push_back(std::string("plots skipped: ") + e.what());
    }
  }
  files.insert(files.end(), result.files.begin(), result.files.end());
  TuneReport report;
  report.job = &job;
  report.summary = &s;
  report.evaluator = &evaluator;
  report.algorithm = &as_run;
  report.threads = evaluator.threads();
  report.ranks = team.size();
  report.compare = result.compare;
  report.per_source = result.per_source;
  report.validation = result.validation;
  report.validation_labels = validation_labels;
  report.files = files;
  s.warnings = result.warnings;
  WriteFileAtomic(gains_path, TuneResultJson(report));
  result.files = {gains_path.string()};
  for (const std::string& f : files) result.files.push_back((dir / f).string());
  return result;
}

}  // namespace bstune

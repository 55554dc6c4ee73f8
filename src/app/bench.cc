#include "bstune/app/bench.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <map>
#include <mutex>
#include <tuple>

#include "bstune/io/atomic_file.h"
#include "bstune/io/scenario_io.h"
#include "bstune/sim/parallel.h"
#include "bstune/sim/team.h"
#include "bstune/vehicle/sensors.h"
#include "bstune/version.h"

namespace bstune {

BenchResult RunBench(const BenchJob& job, const std::filesystem::path& dir,
                     const BenchOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  Team& team = options.team ? *options.team : SoloTeam();
  const bool leader = team.leader();  // the only rank that prints and writes
  // Every output location, before the first run.
  if (leader) {
    CheckOutputDirectory(dir);
    for (const char* file : {"metrics.csv", "report.md", "nominal.csv", "nominal.png",
                             "distribution.csv", "distribution.png", "metrics.journal.csv"}) {
      CheckOutputFile(dir / file);
    }
  }
  BenchResult result;
  auto message = [&](const std::string& m) {
    if (options.message && leader) options.message(m);
  };
  // One scenario set per controller.
  struct Task {
    size_t set;
    size_t case_index;
    uint64_t seed;
  };
  std::vector<ScenarioSet> sets;
  std::vector<std::string> texts;
  std::vector<std::optional<Gains>> gains_of;  // a proposed controller's gains file, per set
  std::vector<Task> tasks;
  // The sweep's fingerprint, for the journal: every run's scenario, gains, case and seed.
  uint64_t fingerprint = Fnv1a(kVersion);
  for (const BenchController& c : job.controllers) {
    std::string gains_path = c.gains_path;
    for (const auto& [name, path] : options.gains_override) {
      if (name == c.name) gains_path = path;
    }
    const std::optional<BenchControllerRun> resolved = ResolveBenchController(job, c, gains_path);
    if (!resolved) {
      result.notes.push_back(c.name + ": skipped, " + gains_path +
                             " does not exist (run `bstune tune` first)");
      message("  " + result.notes.back());
      continue;
    }
    const std::string& text = resolved->scenario_text;
    sets.push_back(BuildScenarioSet(text, job.scenario_path, job.path + " (" + c.name + ")",
                                    job.sweep, resolved->gains ? &*resolved->gains : nullptr));
    texts.push_back(text);
    gains_of.push_back(resolved->gains);
    fingerprint = Fnv1a(c.name + "\n" + text + "\n", fingerprint);
    if (resolved->gains) fingerprint = Fnv1a(GainsToJson(*resolved->gains, -1), fingerprint);
    result.controllers.push_back(c.name);
    const ScenarioSet& set = sets.back();
    if (set.substeps) {
      const SubstepsChoice& sub = *set.substeps;
      result.notes.push_back(c.name + ": " + SubstepsSummary(sub) +
                             (sub.held ? std::string() : "; " + SubstepsWarning(sub)));
      message("  " + result.notes.back());
    }
    for (size_t k = 0; k < set.cases.size(); ++k) {
      const bool noisy = set.cases[k].simulator->scenario().HasNoise();
      if (set.seeds.empty() || !noisy) {
        tasks.push_back({sets.size() - 1, k, 0});
      } else {
        for (uint64_t s : set.seeds) tasks.push_back({sets.size() - 1, k, s});
      }
    }
  }
  if (!options.no_limit) {
    double steps = 0.0;
    for (const Task& t : tasks) steps += sets[t.set].cases[t.case_index].simulator->plant_steps();
    try {
      CheckPlantSteps(steps, "sweep");
    } catch (const ConfigError& e) {
      throw ConfigError(job.path, e.field(), "the whole sweep: " + e.message());
    }
  }
  message("bench " + job.name + ": " + std::to_string(result.controllers.size()) +
          " controllers x " + std::to_string(sets.empty() ? 0 : sets.front().cases.size()) +
          " cases = " + std::to_string(tasks.size()) + " runs");
  result.rows.resize(tasks.size());
  for (size_t i = 0; i < tasks.size(); ++i) {
    const Task& t = tasks[i];
    const ScenarioCase& c = sets[t.set].cases[t.case_index];
    fingerprint = Fnv1a(c.label + "\n" + std::to_string(t.seed) + "\n", fingerprint);
    BenchRow& row = result.rows[i];
    row.controller = result.controllers[t.set];
    row.case_label = c.label;
    row.axis_values = c.axis_values;
    row.seed = c.simulator->NoiseSeed(t.seed);
  }

  // A run's row from its journal line (a resumed journal's, or a rank's result).
  auto take = [&](const BenchJournalEntry& e) {
    BenchRow& row = result.rows[e.index];
    row.status = e.status;
    row.t_end = e.t_end;
    row.metrics = e.metrics;
  };
  // The journal: every run as it completes. With --resume, the runs it holds are not run again.
  const std::filesystem::path journal_path = dir / "metrics.journal.csv";
  std::vector<char> done_before(tasks.size(), 0);
  std::string head = BenchJournalHeader(fingerprint, tasks.size());
  if (options.resume) {
    // The leader reads the journal, every rank parses the same text (the leader rewrites it).
    if (const std::optional<std::string> text =
            ReadJournalOnLeader(team, journal_path, kMaxBenchJournalBytes)) {
      for (const BenchJournalEntry& e :
           ParseBenchJournal(*text, journal_path.string(), fingerprint, tasks.size())) {
        take(e);
        if (!done_before[e.index]) head += e.line;
        done_before[e.index] = 1;
      }
      result.resumed = static_cast<int>(std::count(done_before.begin(), done_before.end(), 1));
      message("  resuming from " + journal_path.string() + ": " + std::to_string(result.resumed) +
              " of " + std::to_string(tasks.size()) + " runs done before");
    } else {
      message("  nothing to resume (no " + journal_path.string() + "): starting afresh");
    }
  }
  // The runs of one case and seed share what comes before their controller's start (PrefixShare)
  // among the controllers whose scenarios differ in their controller block alone (the sweep's
  // own case, sub-steps and length too).
  std::vector<int> scenario_class(sets.size());
  {
    std::vector<std::string> seen;
    for (size_t i = 0; i < sets.size(); ++i) {
      const std::string rest = ScenarioWithoutController(texts[i]);
      const auto it = std::find(seen.begin(), seen.end(), rest);
      scenario_class[i] = static_cast<int>(it - seen.begin());
      if (it == seen.end()) seen.push_back(rest);
    }
  }
  std::map<std::tuple<int, size_t, uint64_t, int, int>, PrefixShare> shares;
  std::vector<PrefixShare*> share_of(tasks.size(), nullptr);
  if (options.share_prefixes) {
    for (size_t i = 0; i < tasks.size(); ++i) {
      const Task& t = tasks[i];
      const Simulator& sim = *sets[t.set].cases[t.case_index].simulator;
      share_of[i] = &shares[{scenario_class[t.set], t.case_index, t.seed,
                             sim.scenario().timing.plant_substeps, sim.num_samples()}];
    }
  }
  std::vector<int> todo;
  for (size_t i = 0; i < tasks.size(); ++i) {
    if (!done_before[i]) todo.push_back(static_cast<int>(i));
  }
  JournalFile journal;
  if (leader) journal = JournalFile(journal_path, head);
  // Each run where a thread of some rank is free; its journal line (round-trip digits) is what
  // reaches the leader, which reads its row back from it and appends it to the journal.
  int done = 0;
  team.Map(
      static_cast<int>(todo.size()), ResolveThreads(options.threads),
      [&](int k, int /*worker*/, std::string* out) {
        const size_t i = static_cast<size_t>(todo[static_cast<size_t>(k)]);
        const Task& t = tasks[i];
        const ScenarioCase& c = sets[t.set].cases[t.case_index];
        Simulator::Workspace ws = c.simulator->MakeWorkspace(false);
        const RunResult r = c.simulator->Evaluate(&ws, false, t.seed, nullptr, {}, share_of[i]);
        BenchRow row;
        row.status = r.status;
        row.t_end = r.t_end;
        row.metrics = r.metrics;
        *out = BenchJournalLine(i, row);
      },
      [&](int /*k*/, std::string_view line) {
        take(ParseBenchJournalLine(line, "a run's result", tasks.size()));
        journal.Append(std::string(line));
        ++done;
      });
  for (const auto& [key, share] : shares) {
    result.prefixes_shared += share.resumed();
    result.runs_made += share.runs();
  }
  if (!leader) return result;  // the leader writes
  message("  " + std::to_string(done) + " runs done" +
          (result.resumed > 0 ? " (" + std::to_string(result.resumed) + " from the journal)"
                              : std::string()));
  if (result.runs_made > 0) {
    message("  " + std::to_string(result.prefixes_shared) + " of " +
            std::to_string(result.runs_made) +
            " clean and noisy runs started at the controller's start from another controller's "
            "run of the case");
  }

  WriteFileAtomic(dir / "metrics.csv", BenchMetricsCsv(job, result));
  result.files = {"metrics.csv", "report.md"};
  // The nominal runs (one per controller, with their traces): the limit cycle, and the plots.
  std::vector<std::pair<std::string, Trace>> nominal;
  for (size_t i = 0; i < texts.size(); ++i) {
    const Simulator sim(ParseScenario(BenchNominalScenario(job, texts[i]), job.scenario_path));
    if (i == 0) {  // the sweep's patch, so every controller's
      if (const auto* s = dynamic_cast<const VehicleSensors*>(sim.scenario().measurement.get())) {
        result.estimator = s->kalman() ? "kalman" : "kinematic";
      }
    }
    Simulator::Workspace ws = sim.MakeWorkspace(true);
    // A gains file replaces the scenario's gains here as in the sweep's set.
    const std::unique_ptr<ControlLaw> law =
        gains_of[i] ? sim.MakeController(*gains_of[i]) : nullptr;
    const RunResult run = sim.Evaluate(&ws, true, 0, law.get());
    BenchNominal n;
    n.controller = result.controllers[i];
    n.cycle = MeasureLimitCycle(ws.trace.ColumnValues("t"), ws.trace.ColumnValues("u"),
                                job.limit_cycle_after_s);
    n.u_rms = run.metrics.u_rms;
    n.u_tv_per_s = run.metrics.u_total_variation_per_s;
    n.u_at_limit = run.metrics.u_saturated_fraction;
    result.nominal.push_back(n);
    nominal.emplace_back(result.controllers[i], std::move(ws.trace));
  }
  if (options.plots) {
    try {
      for (const std::string& f : PlotBench(dir, job, result, nominal)) result.files.push_back(f);
    } catch (const std::exception& e) {
      result.notes.push_back(std::string("plots skipped: ") + e.what());
    }
  }
  result.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  WriteFileAtomic(dir / "report.md", BenchReportMarkdown(job, result));
  // Complete: the journal has served.
  journal.Close();
  std::error_code ec;
  std::filesystem::remove(journal_path, ec);
  return result;
}

}  // namespace bstune

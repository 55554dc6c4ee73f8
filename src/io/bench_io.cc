// BENCH.json, metrics.csv, report.md.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iterator>
#include <limits>
#include <stdexcept>

#include "bstune/format.h"
#include "bstune/io/atomic_file.h"
#include "bstune/io/bench_io.h"
#include "bstune/io/scenario_io.h"
#include "controller_io.h"
#include "journal_csv.h"
#include "json_config.h"
#include "set_spec.h"

namespace bstune {

using io::Json;
using io::Node;

BenchJob ParseBenchJob(const std::string& text, const std::string& origin) {
  const Json json = io::ParseJson(text, origin);
  const Node root(json, origin, "");
  root.RejectUnknownKeys({"name", "scenario", "patch", "nominal", "limit_cycle_after_s",
                          "controllers", "reference", "sweep"});
  BenchJob job;
  job.path = origin;
  job.name = root.String("name", std::filesystem::path(origin).stem().string());
  job.description = root.String("description", "");
  job.scenario_text = PatchedScenarioText(root, &job.scenario_path);
  if (root.Has("nominal")) job.nominal_patch = MergePatch(root, "nominal").dump();
  job.limit_cycle_after_s = root.Number("limit_cycle_after_s", job.limit_cycle_after_s);
  if (!std::isfinite(job.limit_cycle_after_s) || job.limit_cycle_after_s < 0.0) {
    root.Fail("limit_cycle_after_s", "must be finite and >= 0");
  }
  const size_t count = root.ArraySize("controllers");
  if (count == 0) root.Fail("controllers", "needs at least one controller");
  for (size_t i = 0; i < count; ++i) {
    const Node c = root.Element("controllers", i);
    c.RejectUnknownKeys({"name", "controller", "gains", "optional"});
    BenchController bc;
    bc.name = c.String("name");
    if (const std::string problem = io::NameProblem(bc.name); !problem.empty()) {
      c.Fail("name", problem);
    }
    for (const BenchController& other : job.controllers) {
      if (other.name == bc.name) c.Fail("name", "\"" + bc.name + "\" is used twice");
    }
    bc.controller_patch = c.Has("controller") ? c.Object("controller").json().dump() : "{}";
    if (c.Has("gains")) bc.gains_path = io::ResolvePath(origin, c.String("gains"));
    bc.optional = c.Bool("optional", false);
    job.controllers.push_back(std::move(bc));
  }
  job.reference = root.String("reference", job.controllers.back().name);
  if (std::none_of(job.controllers.begin(), job.controllers.end(),
                   [&](const BenchController& c) { return c.name == job.reference; })) {
    root.Fail("reference", "\"" + job.reference + "\" is not a controller of the job");
  }
  if (root.Has("sweep")) job.sweep = ParseSetSpec(root.Object("sweep"), origin);
  for (size_t a = 0; a < job.sweep.axes.size(); ++a) {
    // An axis is a column of metrics.csv: no second column of its name.
    const std::string& name = job.sweep.axes[a].name;
    // (`maneuver` and `vehicle` are columns always: an axis of that name gives their values.)
    std::vector<std::string> taken = {"controller", "case", "seed", "status", "t_end"};
    for (const BenchMetric& m : BenchMetrics()) taken.emplace_back(m.name);
    taken.insert(taken.end(), job.axis_names.begin(), job.axis_names.end());
    if (std::find(taken.begin(), taken.end(), name) != taken.end()) {
      root.Fail("sweep.axes[" + std::to_string(a) + "].name",
                "\"" + name + "\" is already a column of metrics.csv");
    }
    job.axis_names.push_back(name);
  }
  return job;
}

BenchJob LoadBenchJob(const std::string& path) {
  return ParseBenchJob(io::ReadConfigText(path), path);
}

namespace {

// The scenario text of one controller: the nominal scenario with its controller block patched.
std::string ControllerScenario(const BenchJob& job, const BenchController& c) {
  Json scenario = Json::parse(job.scenario_text);
  // Any controller type keeps the scenario's gains (a baseline ignores them).
  scenario["controller"].merge_patch(Json::parse(c.controller_patch));
  return scenario.dump();
}

std::string Cell(double v) { return FormatNumber(v); }

}  // namespace

std::string ScenarioWithoutController(const std::string& scenario_text) {
  Json j = Json::parse(scenario_text);
  j.erase("controller");
  return j.dump();
}

std::optional<BenchControllerRun> ResolveBenchController(const BenchJob& job,
                                                         const BenchController& c,
                                                         const std::string& gains_path) {
  BenchController patched = c;
  BenchControllerRun run;
  Json file;
  if (!gains_path.empty()) {
    if (!std::filesystem::exists(gains_path)) {
      if (c.optional) return std::nullopt;
      throw ConfigError(job.path, "controllers." + c.name + ".gains",
                        gains_path + " does not exist");
    }
    // A tuned baseline (GAINS.json from a job that tuned one) carries its whole controller
    // block; the proposed controller's carries gains.
    file = io::LoadJsonFile(gains_path);
    const std::optional<ControllerKind> kind =
        file.contains("controller") && file["controller"].contains("type") &&
                file["controller"]["type"].is_string()
            ? ControllerKindFromString(file["controller"]["type"].get<std::string>())
            : std::nullopt;
    if (kind && !IsBackstepping(*kind) && *kind != ControllerKind::kNone) {
      Json patch = Json::parse(c.controller_patch);
      patch.merge_patch(file["controller"]);
      patched.controller_patch = patch.dump();
    } else {
      run.gains = LoadGains(gains_path);
    }
  }
  run.scenario_text = ControllerScenario(job, patched);
  if (file.is_object() && file.contains("estimator")) {
    // The scales the gains were tuned with go to the scenario's Kalman estimator.
    const Node root(file, gains_path, "");
    const EstimatorScales scales = io::ParseEstimatorScales(root.Object("estimator"));
    Json scenario = Json::parse(run.scenario_text);
    if (!scenario.contains("estimator") || !scenario["estimator"].is_object() ||
        scenario["estimator"].value("type", "kinematic") != "kalman") {
      root.Fail("estimator",
                "the gains were tuned with the Kalman estimator's scales, and the bench's "
                "scenario has no Kalman estimator (\"estimator\": {\"type\": \"kalman\"})");
    }
    scenario["estimator"].merge_patch(io::EstimatorScalesJson(scales));
    run.scenario_text = scenario.dump();
  }
  return run;
}

std::string BenchNominalScenario(const BenchJob& job, const std::string& scenario_text) {
  Json nominal = Json::parse(scenario_text);
  nominal.merge_patch(Json::parse(job.nominal_patch));
  return nominal.dump();
}

namespace {

// The journal's columns before the metrics.
constexpr const char* kJournalRunColumns[] = {"index", "status", "t_end", "samples"};
constexpr size_t kJournalFixed = std::size(kJournalRunColumns);

std::string JournalColumns() {
  std::string o;
  for (const char* c : kJournalRunColumns) o += (o.empty() ? "" : ",") + std::string(c);
  for (const MetricsField& f : kMetricsFields) o += std::string(",") + f.name;
  return o + ",check\n";
}

}  // namespace

bool ReplayChecked(uint64_t salt, size_t index) {
  uint64_t z = salt + 0x9e3779b97f4a7c15ull * (index + 1);  // SplitMix64's finaliser
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return (z ^ (z >> 31)) % kReplayCheckEvery == 0;
}

namespace {

// `j` without `keys` in any object, at any depth: what a fingerprint leaves out.
void EraseKeys(Json* j, std::initializer_list<const char*> keys, int depth = 0) {
  if (depth > static_cast<int>(io::kMaxJsonDepth) || !(j->is_object() || j->is_array())) return;
  if (j->is_object()) {
    for (const char* key : keys) j->erase(key);
  }
  for (Json& e : *j) EraseKeys(&e, keys, depth + 1);
}

void HashReferencedFiles(const Json& j, const std::string& origin, uint64_t* hash, int depth) {
  if (depth > static_cast<int>(io::kMaxJsonDepth)) return;
  if (j.is_array()) {
    for (const Json& e : j) HashReferencedFiles(e, origin, hash, depth + 1);
    return;
  }
  if (!j.is_object()) return;
  for (const auto& [key, value] : j.items()) {
    if (key == "scenarios" && value.is_array()) {  // a scenarios axis: each file
      for (const Json& e : value) HashReferencedFiles(Json{{"file", e}}, origin, hash, depth + 1);
    } else if ((key == "file" || key == "vehicle") && value.is_string()) {
      const std::string path = io::ResolvePath(origin, value.get<std::string>());
      *hash = Fnv1a(key + "\n", *hash);
      try {
        Json file = Json::parse(ReadFile(path, io::kMaxJsonBytes), nullptr,
                                /*allow_exceptions=*/false, /*ignore_comments=*/true);
        // (When and where it was made decides no cost: the time a fit took, MODEL.json's
        // ceres.time_s, and the paths of its logs, fit_percent[].log.)
        EraseKeys(&file, {"time_s", "elapsed_s", "log"});
        *hash = Fnv1a(file.dump(), *hash);
      } catch (const std::exception&) {
        *hash = Fnv1a(path, *hash);
      }
    } else {
      HashReferencedFiles(value, origin, hash, depth + 1);
    }
  }
}

}  // namespace

std::string ConfigForFingerprint(const std::string& json_text) {
  Json j = Json::parse(json_text, nullptr, /*allow_exceptions=*/false, /*ignore_comments=*/true);
  EraseKeys(&j, {"description", "scenario", "file", "vehicle"});
  return j.dump();
}

uint64_t FingerprintReferencedFiles(const std::string& json_text, const std::string& origin,
                                    uint64_t hash) {
  const Json j = Json::parse(json_text, nullptr, /*allow_exceptions=*/false,
                             /*ignore_comments=*/true);
  HashReferencedFiles(j, origin, &hash, 0);
  return hash;
}

std::string BenchJournalHeader(uint64_t fingerprint, size_t runs) {
  char head[96];
  std::snprintf(head, sizeof head, "# bstune bench journal: sweep %016llx, %zu runs\n",
                static_cast<unsigned long long>(fingerprint), runs);
  return head + JournalColumns();
}

std::string BenchJournalLine(size_t index, const BenchRow& row, uint64_t fingerprint) {
  std::string o = std::to_string(index) + "," + ToString(row.status) + "," +
                  RoundTripNumber(row.t_end) + "," + std::to_string(row.metrics.samples);
  for (const MetricsField& f : kMetricsFields) o += "," + RoundTripNumber(row.metrics.*f.field);
  return io::WithRowCheck(std::move(o), fingerprint);
}

std::vector<BenchJournalEntry> ReadBenchJournal(const std::string& path, uint64_t fingerprint,
                                                size_t runs) {
  return ParseBenchJournal(io::ReadInputFile(path, kMaxBenchJournalBytes), path, fingerprint, runs);
}

BenchJournalEntry ParseBenchJournalLine(std::string_view line, const std::string& where,
                                        size_t runs, uint64_t fingerprint) {
  auto column_name = [](size_t c) -> std::string {
    return c < kJournalFixed                               ? std::string(kJournalRunColumns[c])
           : c < kJournalFixed + std::size(kMetricsFields) ? kMetricsFields[c - kJournalFixed].name
                                                           : "check";
  };
  if (!line.empty() && line.back() == '\n') line.remove_suffix(1);
  const io::JournalRow row(where, line, kJournalFixed + std::size(kMetricsFields) + 1, column_name,
                           fingerprint);
  BenchJournalEntry e;
  e.index = static_cast<size_t>(row.Integer(0, 0, static_cast<long long>(runs) - 1));
  if (row.cell(1) == ToString(RunStatus::kCompleted)) {
    e.status = RunStatus::kCompleted;
  } else if (row.cell(1) == ToString(RunStatus::kDiverged)) {
    e.status = RunStatus::kDiverged;
  } else {
    row.Fail(1, "not a run status");
  }
  e.t_end = row.Number(2);
  e.metrics.samples = static_cast<int>(row.Integer(3, 0, std::numeric_limits<int>::max()));
  for (size_t k = 0; k < std::size(kMetricsFields); ++k) {
    e.metrics.*kMetricsFields[k].field = row.Number(kJournalFixed + k);
  }
  e.line = std::string(line) + "\n";
  return e;
}

std::vector<BenchJournalEntry> ParseBenchJournal(const std::string& text, const std::string& path,
                                                 uint64_t fingerprint, size_t runs) {
  const std::string header = BenchJournalHeader(fingerprint, runs);
  std::vector<BenchJournalEntry> entries;
  io::ForEachJournalLine(text, path, header,
                         "the journal of another sweep or version (this one's begins \"" +
                             header.substr(0, header.find('\n')) +
                             "\"); run without --resume to start afresh",
                         [&](int line_no, std::string_view line) {
                           entries.push_back(ParseBenchJournalLine(
                               line, path + ":" + std::to_string(line_no), runs, fingerprint));
                         });
  return entries;
}

std::string BenchMetricsCsv(const BenchJob& job, const BenchResult& result) {
  // `maneuver` and `vehicle` are always columns: a sweep axis of that name, or else the case's
  // scenario name and its car.
  const auto axis = [&](const char* name) {
    const auto at = std::find(job.axis_names.begin(), job.axis_names.end(), name);
    return at == job.axis_names.end() ? job.axis_names.size()
                                      : static_cast<size_t>(at - job.axis_names.begin());
  };
  const size_t maneuver = axis("maneuver"), vehicle = axis("vehicle");
  std::ostringstream o;
  o << "controller,case,maneuver,vehicle";
  for (size_t a = 0; a < job.axis_names.size(); ++a) {
    if (a != maneuver && a != vehicle) o << "," << job.axis_names[a];
  }
  o << ",seed,status,t_end";
  for (const BenchMetric& m : BenchMetrics()) o << "," << m.name;
  o << "\n";
  for (const BenchRow& r : result.rows) {
    auto value = [&](size_t a, const std::string& otherwise) {
      return a < r.axis_values.size() ? r.axis_values[a] : otherwise;
    };
    o << CsvText(r.controller) << "," << CsvText(r.case_label, /*quote=*/true) << ","
      << CsvText(value(maneuver, r.maneuver)) << "," << CsvText(value(vehicle, r.vehicle));
    for (size_t a = 0; a < r.axis_values.size(); ++a) {
      if (a != maneuver && a != vehicle) o << "," << CsvText(r.axis_values[a]);
    }
    o << "," << r.seed << "," << ToString(r.status) << "," << CsvNumber(r.t_end);
    for (const BenchMetric& m : BenchMetrics()) o << "," << CsvNumber(m.get(r));
    o << "\n";
  }
  return o.str();
}

std::string BenchReportMarkdown(const BenchJob& job, const BenchResult& result) {
  std::ostringstream r;
  r << "# " << job.name << "\n\n";
  if (!job.description.empty()) r << job.description << "\n\n";
  r << "Scenario `" << job.scenario_path << "`, " << result.rows.size() << " runs ("
    << result.controllers.size() << " controllers";
  for (const std::string& a : job.axis_names) r << " × " << a;
  r << " × seeds) in " << Cell(result.time_s) << " s. Every number below is recomputed from "
    << "`metrics.csv` (one row per controller and run).\n\n";
  if (!result.estimator.empty()) {
    r << "Every controller runs behind the "
      << (result.estimator == "kalman" ? "Kalman filter" : "kinematic observer")
      << " (`estimator.type`: `" << result.estimator << "`).\n\n";
  }
  for (const std::string& n : result.notes) r << "- " << n << "\n";
  if (!result.notes.empty()) r << "\n";
  auto rows_of = [&](const std::string& controller, int axis, const std::string& value) {
    std::vector<const BenchRow*> rows;
    for (const BenchRow& row : result.rows) {
      if (row.controller != controller) continue;
      if (axis >= 0 && row.axis_values[static_cast<size_t>(axis)] != value) continue;
      rows.push_back(&row);
    }
    return rows;
  };
  for (const char* kind : {"mean", "worst"}) {
    r << "## " << (kind[0] == 'm' ? "Mean" : "Worst case (maximum)") << " over the sweep\n\n"
      << "| controller |";
    for (const BenchMetric& m : BenchMetrics()) r << " " << m.name << " [" << m.unit << "] |";
    r << "\n|---|";
    for (size_t i = 0; i < BenchMetrics().size(); ++i) r << "---|";
    r << "\n";
    for (const std::string& c : result.controllers) {
      r << "| " << c << " |";
      const auto rows = rows_of(c, -1, "");
      for (const BenchMetric& m : BenchMetrics()) {
        const BenchAggregate a = AggregateRows(rows, m);
        r << " " << Cell(kind[0] == 'm' ? a.mean : a.worst) << " |";
      }
      r << "\n";
    }
    r << "\n";
  }
  if (!result.nominal.empty()) {
    r << "## Nominal run (the nominal patch): brake activity and the limit cycle after "
      << Cell(job.limit_cycle_after_s) << " s\n\n"
      << "| controller | RMS F_bs [N] | TV(F_bs) per s [N/s] | share at a limit | limit cycle "
         "amplitude [N] | frequency [Hz] |\n|---|---|---|---|---|---|\n";
    for (const BenchNominal& n : result.nominal) {
      r << "| " << n.controller << " | " << Cell(n.u_rms) << " | " << Cell(n.u_tv_per_s) << " | "
        << Cell(n.u_at_limit) << " | " << Cell(n.cycle.amplitude) << " | "
        << Cell(n.cycle.frequency_hz) << " |\n";
    }
    r << "\n";
  }
  for (size_t a = 0; a < job.axis_names.size(); ++a) {
    std::vector<std::string> values;
    for (const BenchRow& row : result.rows) {
      if (std::find(values.begin(), values.end(), row.axis_values[a]) == values.end()) {
        values.push_back(row.axis_values[a]);
      }
    }
    r << "## Per " << job.axis_names[a] << ": mean e1_max [m] / mean F_rms [N]\n\n| "
      << job.axis_names[a] << " |";
    for (const std::string& c : result.controllers) r << " " << c << " |";
    r << "\n|---|";
    for (size_t i = 0; i < result.controllers.size(); ++i) r << "---|";
    r << "\n";
    for (const std::string& v : values) {
      r << "| " << v << " |";
      for (const std::string& c : result.controllers) {
        const auto rows = rows_of(c, static_cast<int>(a), v);
        r << " " << Cell(AggregateRows(rows, BenchMetrics()[0]).mean) << " / "
          << Cell(AggregateRows(rows, BenchMetrics()[4]).mean) << " |";
      }
      r << "\n";
    }
    r << "\n";
  }
  for (const std::string& f : result.files) {
    if (f.size() > 4 && f.substr(f.size() - 4) == ".png") r << "![" << f << "](" << f << ")\n\n";
  }
  return r.str();
}

}  // namespace bstune

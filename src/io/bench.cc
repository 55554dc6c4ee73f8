// `bstune bench`: BENCH.json, the sweep of every controller, metrics.csv, report.md, plots.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <sstream>
#include <stdexcept>

#include "bstune/io/atomic_file.h"
#include "bstune/io/bench_io.h"
#include "bstune/io/output.h"
#include "bstune/io/scenario_io.h"
#include "bstune/tune/parallel.h"
#include "json_config.h"
#include "set_spec.h"

namespace bstune {

using io::Json;
using io::Node;

BenchJob ParseBenchJob(const std::string& text, const std::string& origin) {
  const Json json = io::ParseJson(text, origin);
  const Node root(json, origin, "");
  root.RejectUnknownKeys({"name", "scenario", "patch", "nominal", "controllers", "sweep"});
  BenchJob job;
  job.path = origin;
  job.name = root.String("name", std::filesystem::path(origin).stem().string());
  job.description = root.String("description", "");
  job.scenario_text = PatchedScenarioText(root, &job.scenario_path);
  if (root.Has("nominal")) job.nominal_patch = MergePatch(root, "nominal").dump();
  const size_t count = root.ArraySize("controllers");
  if (count == 0) root.Fail("controllers", "needs at least one controller");
  for (size_t i = 0; i < count; ++i) {
    const Node c = root.Element("controllers", i);
    c.RejectUnknownKeys({"name", "controller", "gains", "optional"});
    BenchController bc;
    bc.name = c.String("name");
    for (const BenchController& other : job.controllers) {
      if (other.name == bc.name) c.Fail("name", "\"" + bc.name + "\" is used twice");
    }
    bc.controller_patch = c.Has("controller") ? c.Object("controller").json().dump() : "{}";
    if (c.Has("gains")) bc.gains_path = io::ResolvePath(origin, c.String("gains"));
    bc.optional = c.Bool("optional", false);
    job.controllers.push_back(std::move(bc));
  }
  if (root.Has("sweep")) job.sweep = ParseSetSpec(root.Object("sweep"), origin);
  for (const ScenarioSetSpec::Axis& a : job.sweep.axes) job.axis_names.push_back(a.name);
  return job;
}

BenchJob LoadBenchJob(const std::string& path) {
  return ParseBenchJob(io::ReadConfigText(path), path);
}

const std::vector<BenchMetric>& BenchMetrics() {
  static const std::vector<BenchMetric> metrics = {
      {"e1_max", "m", [](const BenchRow& r) { return r.metrics.e1_max_abs; }},
      {"e1_rms", "m", [](const BenchRow& r) { return r.metrics.e1_rms; }},
      {"e3_max", "rad", [](const BenchRow& r) { return r.metrics.x3_max_abs; }},
      {"F_peak", "N", [](const BenchRow& r) { return r.metrics.u_max_abs; }},
      {"F_rms", "N", [](const BenchRow& r) { return r.metrics.u_rms; }},
      {"F_int_sq", "N^2 s", [](const BenchRow& r) { return r.metrics.u_integral_sq; }},
      {"F_total_variation", "N", [](const BenchRow& r) { return r.metrics.u_total_variation; }},
      {"noise_amplification", "1", [](const BenchRow& r) { return r.metrics.noise_amplification; }},
      {"speed_lost", "m/s", [](const BenchRow& r) { return r.metrics.speed_lost; }},
      {"time_beyond_0.5m", "s", [](const BenchRow& r) { return r.metrics.time_beyond_offset_s; }},
      {"diverged", "1",
       [](const BenchRow& r) { return r.status == RunStatus::kDiverged ? 1.0 : 0.0; }},
  };
  return metrics;
}

namespace {

std::string Num(double v) {
  if (!std::isfinite(v)) return "";
  char b[40];
  std::snprintf(b, sizeof b, "%.10g", v);
  return b;
}

std::string Cell(double v) {
  if (!std::isfinite(v)) return "—";
  char b[40];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

// The scenario text of one controller: the nominal scenario with its controller block patched.
std::string ControllerScenario(const BenchJob& job, const BenchController& c) {
  Json scenario = Json::parse(job.scenario_text);
  // Any controller type keeps the scenario's gains (a baseline ignores them).
  scenario["controller"].merge_patch(Json::parse(c.controller_patch));
  return scenario.dump();
}

// Mean and maximum of a metric over rows (non-finite values left out).
BenchAggregate MeanAndWorst(const std::vector<const BenchRow*>& rows, const BenchMetric& m) {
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

std::vector<std::string> PlotBench(const std::filesystem::path& dir, const BenchJob& job,
                                   const BenchResult& result,
                                   const std::vector<std::pair<std::string, Trace>>& nominal) {
  std::vector<std::string> files;
  // e₁ and F_bs of every controller on the nominal scenario (Fig. 8 style).
  if (!nominal.empty()) {
    std::ostringstream csv;
    csv << "t";
    for (const auto& [name, tr] : nominal) csv << ",e1_" << name << ",u_" << name;
    csv << "\n";
    int rows = nominal.front().second.rows();
    for (const auto& [name, tr] : nominal) rows = std::min(rows, tr.rows());
    const int step = std::max(1, rows / 4000);
    for (int k = 0; k < rows; k += step) {
      csv << Num(nominal.front().second(k, 0));
      for (const auto& [name, tr] : nominal) {
        csv << "," << Num(tr(k, tr.Column("e1"))) << "," << Num(tr(k, tr.Column("u")));
      }
      csv << "\n";
    }
    WriteFileAtomic(dir / "nominal.csv", csv.str());
    files.push_back("nominal.csv");
    std::ostringstream gp;
    gp << "set datafile separator ','\nset terminal pngcairo size 1000,750 enhanced font "
          "'DejaVu Sans,10'\nset grid\nset key outside right top\nset output 'nominal.png.tmp'\n"
          "set multiplot layout 2,1 title "
       << GnuplotQuote(job.name + " — every controller on the nominal scenario") << " noenhanced\n"
       << "set ylabel 'e_1 [m]'\nplot ";
    for (size_t i = 0; i < nominal.size(); ++i) {
      gp << (i ? ", " : "") << "'nominal.csv' every ::1 using 1:" << 2 + 2 * i
         << " with lines lw 2 dt " << 1 + i / 8 << " title " << GnuplotQuote(nominal[i].first)
         << " noenhanced";
    }
    gp << "\nset xlabel 'time [s]'\nset ylabel 'F_{bs} [N]'\nplot ";
    for (size_t i = 0; i < nominal.size(); ++i) {
      gp << (i ? ", " : "") << "'nominal.csv' every ::1 using 1:" << 3 + 2 * i
         << " with lines lw 1 dt " << 1 + i / 8 << " title " << GnuplotQuote(nominal[i].first)
         << " noenhanced";
    }
    gp << "\nunset multiplot\n";
    RunGnuplot(dir, gp.str(), {"nominal.png"});
    files.push_back("nominal.png");
  }
  // The distribution of the headline metrics per controller across the sweep: min, quartiles,
  // median and max.
  const std::vector<std::string> headline = {"e1_max", "F_rms", "noise_amplification",
                                             "speed_lost"};
  std::ostringstream csv;
  csv << "controller_index,controller,metric,min,q1,median,q3,max\n";
  std::map<std::string, int> rows_of_metric;    // panels only for metrics with data
  std::map<std::string, bool> positive_metric;  // log scale only when every value is > 0
  for (size_t ci = 0; ci < result.controllers.size(); ++ci) {
    for (const BenchMetric& m : BenchMetrics()) {
      if (std::find(headline.begin(), headline.end(), m.name) == headline.end()) continue;
      std::vector<double> v;
      for (const BenchRow& r : result.rows) {
        if (r.controller == result.controllers[ci] && std::isfinite(m.get(r))) {
          v.push_back(m.get(r));
        }
      }
      if (v.empty()) continue;
      std::sort(v.begin(), v.end());
      ++rows_of_metric[m.name];
      if (!positive_metric.count(m.name)) positive_metric[m.name] = true;
      if (!(v.front() > 0.0)) positive_metric[m.name] = false;
      auto q = [&](double p) { return v[static_cast<size_t>(std::lround(p * (v.size() - 1)))]; };
      csv << ci << "," << result.controllers[ci] << "," << m.name << "," << Num(v.front()) << ","
          << Num(q(0.25)) << "," << Num(q(0.5)) << "," << Num(q(0.75)) << "," << Num(v.back())
          << "\n";
    }
  }
  WriteFileAtomic(dir / "distribution.csv", csv.str());
  files.push_back("distribution.csv");
  std::ostringstream gp;
  gp << "set datafile separator ','\nset terminal pngcairo size 1000,900 enhanced font "
        "'DejaVu Sans,10'\nset grid y\nset output 'distribution.png.tmp'\nset boxwidth 0.5\n"
        "set style fill solid 0.3\nunset key\nset xtics rotate by -30 noenhanced (";
  for (size_t ci = 0; ci < result.controllers.size(); ++ci) {
    gp << (ci ? ", " : "") << GnuplotQuote(result.controllers[ci]) << " " << ci;
  }
  gp << ")\nset xrange [-0.5:" << result.controllers.size() - 0.5 << "]\n"
     << "set multiplot layout 2,2 title "
     << GnuplotQuote(job.name + " — spread over the sweep (min, quartiles, median, max)")
     << " noenhanced\n";
  for (const std::string& m : headline) {
    if (!rows_of_metric.count(m)) {
      gp << "set title '" << m << ": no data' noenhanced\nunset logscale y\nplot 0 notitle\n";
      continue;
    }
    const bool log = (m == "noise_amplification" || m == "e1_max") && positive_metric[m];
    gp << (log ? "set logscale y\n" : "unset logscale y\n") << "set title '" << m
       << "' noenhanced\n"
       << "plot 'distribution.csv' every ::1 using (strcol(3) eq '" << m
       << "' ? $1 : 1/0):5:4:8:7 with candlesticks whiskerbars lw 2, '' every ::1 using "
          "(strcol(3) eq '"
       << m << "' ? $1 : 1/0):6:6:6:6 with candlesticks lw 3\n";
  }
  gp << "unset multiplot\n";
  RunGnuplot(dir, gp.str(), {"distribution.png"});
  files.push_back("distribution.png");
  return files;
}

}  // namespace

BenchResult RunBench(const BenchJob& job, const std::filesystem::path& dir,
                     const BenchOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  // Every output location, before the first run.
  CheckOutputDirectory(dir);
  for (const char* file : {"metrics.csv", "report.md", "nominal.csv", "nominal.png",
                           "distribution.csv", "distribution.png"}) {
    CheckOutputFile(dir / file);
  }
  BenchResult result;
  auto message = [&](const std::string& m) {
    if (options.message) options.message(m);
  };
  // One scenario set per controller.
  struct Task {
    size_t set;
    size_t case_index;
    uint64_t seed;
  };
  std::vector<ScenarioSet> sets;
  std::vector<std::string> texts;
  std::vector<Task> tasks;
  for (const BenchController& c : job.controllers) {
    std::string gains_path = c.gains_path;
    for (const auto& [name, path] : options.gains_override) {
      if (name == c.name) gains_path = path;
    }
    Gains gains;
    bool has_gains = !gains_path.empty();
    BenchController patched = c;
    if (has_gains) {
      if (!std::filesystem::exists(gains_path)) {
        if (c.optional) {
          result.notes.push_back(c.name + ": skipped, " + gains_path +
                                 " does not exist (run `bstune tune` first)");
          message("  " + result.notes.back());
          continue;
        }
        throw ConfigError(job.path + ": controllers." + c.name + ".gains: " + gains_path +
                          " does not exist");
      }
      // A tuned baseline (GAINS.json from a job that tuned one) carries its whole controller
      // block; the proposed controller's carries gains.
      const Json file = io::LoadJsonFile(gains_path);
      if (file.contains("controller") && file["controller"].value("type", "") != "" &&
          file["controller"]["type"] != "backstepping_dob_sta") {
        Json patch = Json::parse(c.controller_patch);
        patch.merge_patch(file["controller"]);
        patched.controller_patch = patch.dump();
        has_gains = false;
      } else {
        gains = LoadGains(gains_path);
      }
    }
    const std::string text = ControllerScenario(job, patched);
    sets.push_back(BuildScenarioSet(text, job.scenario_path, job.path + " (" + c.name + ")",
                                    job.sweep, has_gains ? &gains : nullptr));
    texts.push_back(text);
    result.controllers.push_back(c.name);
    const ScenarioSet& set = sets.back();
    for (size_t k = 0; k < set.cases.size(); ++k) {
      const bool noisy = set.cases[k].simulator->scenario().HasNoise();
      if (set.seeds.empty() || !noisy) {
        tasks.push_back({sets.size() - 1, k, 0});
      } else {
        for (uint64_t s : set.seeds) tasks.push_back({sets.size() - 1, k, s});
      }
    }
  }
  message("bench " + job.name + ": " + std::to_string(result.controllers.size()) +
          " controllers x " + std::to_string(sets.empty() ? 0 : sets.front().cases.size()) +
          " cases = " + std::to_string(tasks.size()) + " runs");
  result.rows.resize(tasks.size());
  ParallelFor pool(options.threads);
  std::atomic<int> done{0};
  pool.Run(static_cast<int>(tasks.size()), [&](int i, int /*worker*/) {
    const Task& t = tasks[static_cast<size_t>(i)];
    const TuneCase& c = sets[t.set].cases[t.case_index];
    Simulator::Workspace ws = c.simulator->MakeWorkspace(false);
    const RunResult r = c.simulator->Evaluate(&ws, false, t.seed);
    BenchRow& row = result.rows[static_cast<size_t>(i)];
    row.controller = result.controllers[t.set];
    row.case_label = c.label;
    row.axis_values = c.axis_values;
    row.seed = t.seed != 0 ? t.seed : c.simulator->scenario().sensors.seed;
    row.status = r.status;
    row.t_end = r.t_end;
    row.metrics = r.metrics;
    ++done;
  });
  message("  " + std::to_string(done.load()) + " runs done");

  std::filesystem::create_directories(dir);
  WriteFileAtomic(dir / "metrics.csv", BenchMetricsCsv(job, result));
  result.files = {"metrics.csv", "report.md"};
  if (options.plots) {
    std::vector<std::pair<std::string, Trace>> nominal;
    for (size_t i = 0; i < texts.size(); ++i) {
      Json nominal_json = Json::parse(texts[i]);
      nominal_json.merge_patch(Json::parse(job.nominal_patch));
      const Simulator sim(ParseScenario(nominal_json.dump(), job.scenario_path));
      Simulator::Workspace ws = sim.MakeWorkspace(true);
      sim.Evaluate(&ws, true);
      nominal.emplace_back(result.controllers[i], ws.trace);
    }
    try {
      for (const std::string& f : PlotBench(dir, job, result, nominal)) result.files.push_back(f);
    } catch (const std::exception& e) {
      result.notes.push_back(std::string("plots skipped: ") + e.what());
    }
  }
  result.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  WriteFileAtomic(dir / "report.md", BenchReportMarkdown(job, result));
  return result;
}

BenchAggregate AggregateMetric(const BenchResult& result, const std::string& controller,
                               const std::string& metric) {
  std::vector<const BenchRow*> rows;
  for (const BenchRow& r : result.rows) {
    if (r.controller == controller) rows.push_back(&r);
  }
  for (const BenchMetric& m : BenchMetrics()) {
    if (metric == m.name) return MeanAndWorst(rows, m);
  }
  throw std::invalid_argument("no bench metric \"" + metric + "\"");
}

std::string BenchMetricsCsv(const BenchJob& job, const BenchResult& result) {
  std::ostringstream o;
  o << "controller,case";
  for (const std::string& a : job.axis_names) o << "," << a;
  o << ",seed,status,t_end";
  for (const BenchMetric& m : BenchMetrics()) o << "," << m.name;
  o << "\n";
  for (const BenchRow& r : result.rows) {
    o << r.controller << ",\"" << r.case_label << "\"";
    for (const std::string& v : r.axis_values) o << "," << v;
    o << "," << r.seed << "," << ToString(r.status) << "," << Num(r.t_end);
    for (const BenchMetric& m : BenchMetrics()) o << "," << Num(m.get(r));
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
        const BenchAggregate a = MeanAndWorst(rows, m);
        r << " " << Cell(kind[0] == 'm' ? a.mean : a.worst) << " |";
      }
      r << "\n";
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
        r << " " << Cell(MeanAndWorst(rows, BenchMetrics()[0]).mean) << " / "
          << Cell(MeanAndWorst(rows, BenchMetrics()[4]).mean) << " |";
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

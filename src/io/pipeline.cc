// `bstune pipeline`: logs → identify → tune → bench, and one report.
#include "bstune/io/pipeline.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "bstune/identify/identify.h"
#include "bstune/identify/model_io.h"
#include "bstune/io/atomic_file.h"
#include "bstune/io/bench_io.h"
#include "bstune/io/output.h"
#include "bstune/io/scenario_io.h"
#include "bstune/io/tune_io.h"
#include "json_config.h"

namespace bstune {

using io::Json;

namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::string Fixed(double v, const char* f = "%.3g") {
  if (!std::isfinite(v)) return "—";
  char b[48];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

}  // namespace

PipelineResult RunPipeline(const std::filesystem::path& dir, const PipelineOptions& o) {
  namespace fs = std::filesystem;
  const auto t0 = Clock::now();
  auto message = [&](const std::string& m) {
    if (o.message) o.message(m);
  };
  const fs::path tuning = fs::absolute(o.tuning_dir);
  if (!fs::exists(tuning / "lane_keeping_tune.json")) {
    throw ConfigError(tuning.string() +
                      ": not bstune's tuning directory (no lane_keeping_tune.json); pass "
                      "--tuning DIR");
  }
  CheckOutputDirectory(dir);
  CheckOutputFile(dir / "report.md");
  for (const char* stage : {"logs", "model", "tune", "bench"}) CheckOutputDirectory(dir / stage);
  const fs::path out = fs::absolute(dir);
  std::ostringstream report;
  report << "# bstune pipeline\n\nThe whole workflow on the shipped defaults"
         << (o.quick ? " (shortened with `--quick`)" : "")
         << ": identification logs from the truth vehicle, the lateral model identified from "
            "them, gains tuned on that model, and the tuned controller benchmarked against the "
            "baselines on the truth vehicle.\n\n";

  // 1. Identification logs of the truth vehicle.
  auto stage = Clock::now();
  message("[1/4] logs: driving the truth vehicle through the identification maneuvers");
  std::vector<std::string> log_paths;
  for (const char* speed : {"60", "80", "120"}) {
    const fs::path maneuver_path =
        tuning / "maneuvers" / ("ident_" + std::string(speed) + "kph.json");
    Maneuver m = LoadManeuver(maneuver_path.string());
    const Simulator sim(m.scenario);
    Simulator::Workspace ws = sim.MakeWorkspace();
    const RunResult r = sim.Run(&ws, RunOptions{});
    if (r.status != RunStatus::kCompleted) {
      throw std::runtime_error("pipeline, logs: " + maneuver_path.string() + ": " + r.reason);
    }
    const fs::path log = out / "logs" / ("ident_" + std::string(speed) + "kph.csv");
    WriteFileAtomic(log, ManeuverLogCsv(m, ws.trace));
    log_paths.push_back(log.string());
    message("      " + log.string());
  }
  const double t_logs = Since(stage);
  report << "## 1. Logs (" << Fixed(t_logs) << " s)\n\n";
  for (const std::string& p : log_paths) {
    report << "- [" << fs::path(p).filename().string() << "](logs/"
           << fs::path(p).filename().string() << ")\n";
  }

  // 2. Grey-box identification: 60 and 120 km/h to estimate, 80 km/h to validate.
  stage = Clock::now();
  message("[2/4] identify: grey-box, C_f, C_r, I_z from the 60 and 120 km/h logs");
  IdentifyOptions io;
  io.mode = IdentifyMode::kGreyBox;
  io.vehicle = LoadVehicle((tuning / "vehicles" / "c_class_sedan.json").string());
  io.brake_lag_s = io.vehicle->brake_lag_s;  // the initial guess
  io.estimate_brake_lag = true;
  io.num_threads = o.threads > 0 ? o.threads : 1;
  const std::vector<VehicleLog> logs = {ReadVehicleLog(log_paths[0]), ReadVehicleLog(log_paths[2])};
  const std::vector<VehicleLog> validation = {ReadVehicleLog(log_paths[1])};
  const IdentifiedModel model = Identify(logs, validation, io);
  const fs::path model_path = out / "model" / "model.json";
  WriteFileAtomic(model_path, ModelToJson(model, io));
  std::vector<std::string> fit_plots;
  if (o.plots) {
    try {
      fit_plots = PlotModelFits(model_path.parent_path(), "model", model, {&validation[0]});
    } catch (const std::exception& e) {
      message(std::string("      plots skipped: ") + e.what());
    }
  }
  WriteFileAtomic(out / "model" / "model_report.md", ModelReportMarkdown(model, io, fit_plots));
  const double t_identify = Since(stage);
  message("      C_f " + Fixed(model.physical[0], "%.0f") + ", C_r " +
          Fixed(model.physical[1], "%.0f") + ", I_z " + Fixed(model.physical[2], "%.0f") +
          " (truth " + Fixed(io.vehicle->Cf, "%.0f") + ", " + Fixed(io.vehicle->Cr, "%.0f") + ", " +
          Fixed(io.vehicle->Iz, "%.0f") + ")");
  report << "\n## 2. Identified model (" << Fixed(t_identify) << " s)\n\n"
         << "Grey-box, [model.json](model/model.json), [report](model/model_report.md).\n\n"
         << "| | identified | std | truth (VEHICLE.json) | error |\n|---|---|---|---|---|\n";
  const double truth[3] = {io.vehicle->Cf, io.vehicle->Cr, io.vehicle->Iz};
  const char* names[3] = {"C_f [N/rad]", "C_r [N/rad]", "I_z [kg m²]"};
  for (int i = 0; i < 3; ++i) {
    report << "| " << names[i] << " | " << Fixed(model.physical[i], "%.6g") << " | "
           << Fixed(model.physical_std[i]) << " | " << Fixed(truth[i], "%.6g") << " | "
           << Fixed(100 * (model.physical[i] / truth[i] - 1), "%+.2f %%") << " |\n";
  }
  const double lag = model.inputs.brake_lag_s, lag_truth = io.vehicle->brake_lag_s;
  report << "| brake lag [ms] | " << Fixed(1e3 * lag, "%.4g") << " | "
         << (model.brake_lag_estimated ? Fixed(1e3 * model.brake_lag_std) : std::string("fixed"))
         << " | " << Fixed(1e3 * lag_truth, "%.4g") << " | "
         << Fixed(100 * (lag / lag_truth - 1), "%+.2f %%") << " |\n";
  for (const std::string& p : fit_plots) report << "\n![" << p << "](model/" << p << ")\n";
  for (const std::string& w : model.warnings) report << "\n- warning: " << w;
  report << "\n";

  // 3. Tuning on the identified model, robust over speed and its uncertainty: the proposed
  //    controller, then the baselines with the same cost, set and budget.
  stage = Clock::now();
  message(
      "[3/4] tune: lane keeping on the identified model, the proposed controller and the "
      "baselines (lane_keeping_tune*.json)");
  std::vector<std::pair<std::string, std::string>> tuned_gains;  // bench name → GAINS.json
  std::vector<std::pair<std::string, TuneRunResult>> tuned_runs;
  for (const auto& [suffix, bench_name] :
       std::vector<std::pair<std::string, std::string>>{{"", "proposed_tuned"},
                                                        {"_lqr", "lqr_tuned"},
                                                        {"_pid", "pid_tuned"},
                                                        {"_smc", "smc_tuned"}}) {
    const fs::path job_path = tuning / ("lane_keeping_tune" + suffix + ".json");
    Json job = io::LoadJsonFile(job_path.string());
    job["scenario"] = (tuning / job["scenario"].get<std::string>()).string();
    job["patch"]["plant"]["file"] = model_path.string();
    job["patch"]["model"]["file"] = model_path.string();
    for (const char* set : {"set", "validation"}) {
      for (Json& axis : job[set]["axes"]) {
        if (axis.contains("model_uncertainty")) {
          axis["model_uncertainty"]["file"] = model_path.string();
        }
      }
    }
    if (o.quick) {
      job["algorithm"]["global_evaluations"] = 40;
      job["algorithm"]["local_evaluations"] = 20;
      job["algorithm"]["max_time_s"] = 0;
      job["s2d_sources"] = {"model"};
      Json vars = Json::array();
      for (const Json& v : job["variables"]) {
        if (v["name"] != "tau") vars.push_back(v);
      }
      job["variables"] = vars;
      job["patch"]["timing"]["duration_s"] = 4.0;
    }
    const TuneJob tune_job = ParseTuneJob(job.dump(), job_path.string());
    message("      " + tune_job.name);
    TuneRunOptions to;
    to.threads = o.threads;
    to.validate = true;
    to.pareto = !o.quick && suffix.empty();
    to.plots = o.plots;
    to.message = [&](const std::string& m) { message("        " + m); };
    const fs::path gains_path = out / "tune" / ("lane_keeping" + suffix + "_gains.json");
    tuned_runs.emplace_back(tune_job.name, RunTuneJob(tune_job, gains_path, to));
    tuned_gains.emplace_back(bench_name, gains_path.string());
  }
  const double t_tune = Since(stage);
  report << "\n## 3. Tuned gains (" << Fixed(t_tune) << " s)\n\n"
         << "Every job on the identified model with the same scenario set, cost (normalised at "
            "the proposed controller's starting gains) and evaluation budget.\n\n"
         << "| job | gains | cost (tuning set) | cost (validation) |\n|---|---|---|---|\n";
  for (const auto& [name, tuned] : tuned_runs) {
    for (size_t i = 0; i < tuned.compare.size(); ++i) {
      report << "| " << name << " | " << tuned.compare[i].name << " | "
             << Fixed(tuned.compare[i].cost.total, "%.4g") << " | "
             << (i < tuned.validation.size() ? Fixed(tuned.validation[i].cost.total, "%.4g") : "—")
             << " |\n";
    }
  }
  for (const auto& [name, tuned] : tuned_runs) {
    report << "\n" << name << ": " << tuned.summary.BriefReport() << ".\n";
    for (const std::string& f : tuned.files) {
      const std::string file = fs::path(f).filename().string();
      if (file.size() > 4 && file.substr(file.size() - 4) == ".png") {
        report << "\n![" << file << "](tune/" << file << ")\n";
      }
    }
  }

  // 4. The benchmark on the truth vehicle.
  stage = Clock::now();
  message("[4/4] bench: every controller on the truth vehicle (bench_lane_keeping.json)");
  Json bench = io::LoadJsonFile((tuning / "bench_lane_keeping.json").string());
  if (o.quick) {
    bench["patch"]["timing"]["duration_s"] = 9.0;
    Json axes = Json::array();
    axes.push_back({{"name", "speed_kmh"},
                    {"set", {"plant.speed_kmh", "model.speed_kmh"}},
                    {"values", {60, 120}}});
    bench["sweep"]["axes"] = axes;
  }
  const BenchJob bench_job =
      ParseBenchJob(bench.dump(), (tuning / "bench_lane_keeping.json").string());
  BenchOptions bo;
  bo.threads = o.threads;
  bo.plots = o.plots;
  bo.gains_override = tuned_gains;
  bo.message = [&](const std::string& m) { message("      " + m); };
  const BenchResult bench_result = RunBench(bench_job, out / "bench", bo);
  const double t_bench = Since(stage);
  report << "\n## 4. Benchmark on the truth vehicle (" << Fixed(t_bench) << " s)\n\n"
         << bench_result.rows.size() << " runs; the full tables are in [bench/report.md]"
         << "(bench/report.md), every run in [bench/metrics.csv](bench/metrics.csv).\n\n"
         << "| controller | mean e1_max [m] | worst e1_max [m] | mean F_rms [N] | mean speed lost "
            "[m/s] |\n|---|---|---|---|---|\n";
  for (const std::string& c : bench_result.controllers) {
    const BenchAggregate e1 = AggregateMetric(bench_result, c, "e1_max");
    report << "| " << c << " | " << Fixed(e1.mean, "%.4g") << " | " << Fixed(e1.worst, "%.4g")
           << " | " << Fixed(AggregateMetric(bench_result, c, "F_rms").mean, "%.4g") << " | "
           << Fixed(AggregateMetric(bench_result, c, "speed_lost").mean, "%.4g") << " |\n";
  }
  for (const std::string& f : bench_result.files) {
    if (f.size() > 4 && f.substr(f.size() - 4) == ".png") {
      report << "\n![" << f << "](bench/" << f << ")\n";
    }
  }
  PipelineResult result;
  result.time_s = Since(t0);
  report << "\nTotal " << Fixed(result.time_s) << " s (logs " << Fixed(t_logs) << ", identify "
         << Fixed(t_identify) << ", tune " << Fixed(t_tune) << ", bench " << Fixed(t_bench)
         << ").\n";
  result.report = (out / "report.md").string();
  WriteFileAtomic(result.report, report.str());
  return result;
}

}  // namespace bstune

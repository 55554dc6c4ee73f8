// bstune — command-line entry point. One binary, git-style subcommands.
#include <unistd.h>
#include <CLI/CLI.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <iostream>
#include <string>

#include "bstune/identify/identify.h"
#include "bstune/identify/model_io.h"
#include "bstune/io/atomic_file.h"
#include "bstune/io/bench_io.h"
#include "bstune/io/output.h"
#include "bstune/io/pipeline.h"
#include "bstune/io/scenario_io.h"
#include "bstune/io/tune_io.h"
#include "bstune/sim/simulator.h"
#include "bstune/vehicle/truth_plant.h"

namespace {

struct SimulateArgs {
  std::string scenario;
  std::string out;
  std::string gains;
  uint64_t seed = 0;
  std::string mode;
  bool no_plots = false;
  bool quiet = false;
};

std::string Fmt(double v) {
  if (!std::isfinite(v)) return "n/a";
  char b[32];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

int RunSimulate(const SimulateArgs& args) {
  using namespace bstune;
  Scenario scenario = LoadScenario(args.scenario);
  if (!args.gains.empty()) ApplyGainsFile(args.gains, &scenario);
  if (args.seed != 0) scenario.sensors.seed = args.seed;
  if (args.mode == "sampled") scenario.timing.mode = SimulationMode::kSampled;
  if (args.mode == "continuous") scenario.timing.mode = SimulationMode::kContinuous;
  std::unique_ptr<Simulator> sim;
  try {
    sim = std::make_unique<Simulator>(scenario);
  } catch (const ConfigError& e) {
    const std::string origin =
        args.gains.empty() ? args.scenario : args.gains + " / " + args.scenario;
    throw ConfigError(origin + ": " + e.what());
  }
  // Every output location, before the run.
  const std::filesystem::path out(args.out);
  CheckOutputDirectory(out);
  for (const char* f :
       {"trace.csv", "summary.json", "trace_no_dbc.csv", "fig1_disturbances.png", "fig2_s1_s2.png",
        "fig3_tracking.png", "fig4_states.png", "fig5_input.png", "fig7_steering.png",
        "fig8_offset_and_input.png", "fig9_disturbances.png"}) {
    CheckOutputFile(out / f);
  }
  Simulator::Workspace ws = sim->MakeWorkspace();
  const auto start = std::chrono::steady_clock::now();
  const RunResult result = sim->Evaluate(&ws, /*record_trace=*/true);
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  WriteFileAtomic(out / "trace.csv", TraceToCsv(ws.trace));
  WriteFileAtomic(out / "summary.json", SummaryJson(*sim, result, scenario.sensors.seed));
  // On the vehicle, the same run without DBC (the paper's case 2) for Fig. 8.
  const bool vehicle = dynamic_cast<const VehicleTruthPlant*>(scenario.plant.get()) != nullptr;
  bool twin = false;
  if (vehicle && scenario.controller_enabled) {
    Scenario open_loop = scenario;
    open_loop.controller_enabled = false;
    const Simulator twin_sim(open_loop);
    Simulator::Workspace twin_ws = twin_sim.MakeWorkspace();
    twin_sim.Run(&twin_ws, RunOptions{});
    WriteFileAtomic(out / "trace_no_dbc.csv", TraceToCsv(twin_ws.trace));
    twin = true;
  }
  std::vector<std::string> plots;
  std::string plot_error;
  if (!args.no_plots) {
    try {
      plots = vehicle ? PlotVehicleFigures(out, ws.trace, twin, scenario.name)
                      : PlotPaperFigures(out, ws.trace, scenario.model->n(), scenario.model->r(),
                                         scenario.name);
    } catch (const std::exception& e) {
      plot_error = e.what();
    }
  }
  if (!args.quiet) {
    const Metrics& m = result.metrics;
    const ControllerSpec spec = scenario.Controller();
    const std::string controller =
        !scenario.controller_enabled ? "no controller"
        : spec.kind == ControllerKind::kBackstepping
            ? spec.Name() + ", s2d source " + ToString(scenario.gains.s2d.kind)
            : spec.Name();
    std::printf("%s: %s, %d samples to t = %.4g s in %.1f ms (%s, %s)\n", scenario.name.c_str(),
                ToString(result.status), result.samples, result.t_end, elapsed * 1e3,
                scenario.timing.mode == SimulationMode::kSampled ? "sampled" : "continuous",
                controller.c_str());
    std::printf("  e1: max %s, rms %s   u: max %s, rms %s, int u^2 %s, TV %s\n",
                Fmt(m.e1_max_abs).c_str(), Fmt(m.e1_rms).c_str(), Fmt(m.u_max_abs).c_str(),
                Fmt(m.u_rms).c_str(), Fmt(m.u_integral_sq).c_str(),
                Fmt(m.u_total_variation).c_str());
    std::printf("  max |z2| after %.3g s: %s   DOB error max: d1 %s, d2 %s\n",
                scenario.metrics.z2_after_s, Fmt(m.z2_max_abs_after).c_str(),
                Fmt(m.d1_error_max_abs).c_str(), Fmt(m.d2_error_max_abs).c_str());
    if (std::isfinite(m.noise_amplification)) {
      std::printf("  noise amplification RMS(du)/RMS(noise): %s\n",
                  Fmt(m.noise_amplification).c_str());
    }
    std::printf("  wrote %s, %s", (out / "trace.csv").c_str(), (out / "summary.json").c_str());
    if (twin) std::printf(", trace_no_dbc.csv");
    for (const std::string& p : plots) std::printf(", %s", p.c_str());
    std::printf("\n");
  }
  if (!plot_error.empty())
    std::fprintf(stderr, "bstune: warning: plots skipped: %s\n", plot_error.c_str());
  if (result.status != RunStatus::kCompleted) {
    std::fprintf(stderr, "bstune: the run diverged after t = %.6g s: %s\n", result.t_end,
                 result.reason);
    return 3;
  }
  return 0;
}

struct LogArgs {
  std::string maneuver;
  std::string out;
  uint64_t seed = 0;
  bool quiet = false;
};

int RunLog(const LogArgs& args) {
  using namespace bstune;
  Maneuver maneuver = LoadManeuver(args.maneuver);
  if (args.seed != 0) maneuver.scenario.sensors.seed = args.seed;
  CheckOutputFile(args.out);
  const Simulator sim(maneuver.scenario);
  Simulator::Workspace ws = sim.MakeWorkspace();
  const RunResult result = sim.Run(&ws, RunOptions{});
  if (result.status != RunStatus::kCompleted) {
    throw std::runtime_error(args.maneuver + ": the vehicle left the valid range at t = " +
                             std::to_string(result.t_end) + " s (" + result.reason +
                             "); no log written");
  }
  const std::string csv = ManeuverLogCsv(maneuver, ws.trace);
  WriteFileAtomic(args.out, csv);
  if (!args.quiet) {
    const long lines = std::count(csv.begin(), csv.end(), '\n');
    std::printf("%s: %.4g s of %s at %.4g km/h, logged at %.4g Hz to %s (%ld lines)\n",
                maneuver.scenario.name.c_str(), maneuver.scenario.timing.duration_s,
                maneuver.vehicle_name.c_str(), maneuver.speed_kmh, maneuver.log_rate_hz,
                args.out.c_str(), lines);
  }
  return 0;
}

struct IdentifyArgs {
  std::vector<std::string> logs;
  std::vector<std::string> validate;
  std::string mode = "free";
  std::string vehicle;
  std::string out;
  bool no_offsets = false;
  bool huber = false;
  double segment_s = 2.0;
  double cluster_s = 5.0;
  bool ceres_covariance = false;
  bool constant_coefficients = false;
  int input_noise_replicates = 16;
  std::string brake_lag = "estimate";
  int threads = 1;
  bool no_plots = false;
  bool quiet = false;
};

int RunIdentify(const IdentifyArgs& args) {
  using namespace bstune;
  IdentifyOptions o;
  o.mode = args.mode == "grey-box" ? IdentifyMode::kGreyBox : IdentifyMode::kFree;
  if (!args.vehicle.empty()) {
    o.vehicle = LoadVehicle(args.vehicle);
    o.brake_lag_s = o.vehicle->brake_lag_s;  // the initial guess, or the known lag
  }
  if (args.brake_lag == "estimate") {
    o.estimate_brake_lag = true;
  } else if (args.brake_lag == "vehicle") {
    if (!o.vehicle) throw ConfigError("--brake-lag vehicle: needs --vehicle");
  } else {
    char* end = nullptr;
    const double lag = std::strtod(args.brake_lag.c_str(), &end);
    if (end == args.brake_lag.c_str() || *end != '\0' || !(lag >= 0.0) || !std::isfinite(lag)) {
      throw ConfigError("--brake-lag: '" + args.brake_lag +
                        "' is not 'estimate', 'vehicle' or a lag >= 0 in seconds");
    }
    o.brake_lag_s = lag;
  }
  o.estimate_offsets = !args.no_offsets;
  o.huber = args.huber;
  o.segment_s = args.segment_s;
  o.cluster_s = args.cluster_s;
  o.ceres_covariance = args.ceres_covariance;
  o.follow_speed = !args.constant_coefficients;
  o.input_noise_replicates = args.input_noise_replicates;
  o.num_threads = args.threads;
  std::vector<VehicleLog> logs, validation;
  for (const std::string& p : args.logs) logs.push_back(ReadVehicleLog(p));
  for (const std::string& p : args.validate) validation.push_back(ReadVehicleLog(p));
  // Every output location, before the work.
  {
    const std::filesystem::path out(args.out);
    const std::filesystem::path dir = out.has_parent_path() ? out.parent_path() : ".";
    CheckOutputFile(out);
    CheckOutputFile(dir / (out.stem().string() + "_report.md"));
    if (!args.no_plots) {
      for (const VehicleLog& l : validation.empty() ? logs : validation) {
        const std::string name =
            out.stem().string() + "_" + std::filesystem::path(l.path).stem().string();
        CheckOutputFile(dir / (name + ".csv"));
        CheckOutputFile(dir / (name + ".png"));
      }
    }
  }
  if (!args.quiet) {
    std::fprintf(stderr, "identify: %zu estimation log(s), %zu validation log(s), %s mode ...\n",
                 logs.size(), validation.size(), args.mode.c_str());
  }
  const IdentifiedModel model = Identify(logs, validation, o);
  const std::filesystem::path out(args.out);
  const std::filesystem::path dir = out.has_parent_path() ? out.parent_path() : ".";
  WriteFileAtomic(out, ModelToJson(model, o));
  std::vector<std::string> plots;
  if (!args.no_plots) {
    std::vector<const VehicleLog*> shown;
    for (const VehicleLog& l : validation.empty() ? logs : validation) shown.push_back(&l);
    try {
      plots = PlotModelFits(dir, out.stem().string(), model, shown);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "bstune: warning: plots skipped: %s\n", e.what());
    }
  }
  const std::filesystem::path report = dir / (out.stem().string() + "_report.md");
  WriteFileAtomic(report, ModelReportMarkdown(model, o, plots));
  for (const std::string& w : model.warnings)
    std::fprintf(stderr, "bstune: warning: %s\n", w.c_str());
  bool any = false;
  for (bool b : model.identifiable) any = any || b;
  if (!args.quiet) {
    const auto v = model.coefficients.Values();
    std::printf("identified at %.4g km/h in %.2f s (%s)\n", model.vx * 3.6, model.time_s,
                model.ceres_report.c_str());
    for (int i = 0; i < 11; ++i) {
      std::printf("  %-5s %12.6g  +- %s\n", LateralCoefficients::kNames[i], v[i],
                  model.identifiable[i] ? Fmt(model.std[i]).c_str() : "not identifiable");
    }
    const std::string lag_how = model.brake_lag_estimated
                                    ? "  +- " + Fmt(model.brake_lag_std) + " (estimated)"
                                : model.brake_lag_note.empty() ? std::string(" (fixed)")
                                                               : " (" + model.brake_lag_note + ")";
    std::printf("  brake lag %.4g s%s\n", model.inputs.brake_lag_s, lag_how.c_str());
    for (const LogFit& f : model.fits) {
      std::printf("  fit %-11s %s: e1 %.1f%% e2 %.1f%% e3 %.1f%% e4 %.1f%%\n",
                  f.validation ? "validation" : "estimation", f.path.c_str(), f.fit_percent[0],
                  f.fit_percent[1], f.fit_percent[2], f.fit_percent[3]);
    }
    std::printf("  Assumption 2 %s (margin %.4g 1/s%s)\n  wrote %s, %s\n",
                model.assumption2_holds ? "holds" : "FAILS", model.assumption2_margin,
                model.assumption2_confident ? ", with confidence" : ", not with confidence",
                out.c_str(), report.c_str());
  }
  return any ? 0 : 4;
}

// Ctrl-C during `tune`: the first stops the run cleanly (best gains so far are written), a
// second one, later than 0.5 s, kills the process.
std::atomic<bool> g_stop{false};
std::atomic<long long> g_first_interrupt_ns{0};
extern "C" void OnInterrupt(int) {
  // Only async-signal-safe calls here (clock_gettime, _Exit, lock-free atomics).
  timespec ts;
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  const long long now = ts.tv_sec * 1000000000LL + ts.tv_nsec;
  if (!g_stop.exchange(true)) {
    g_first_interrupt_ns.store(now);
    return;
  }
  // A second Ctrl-C kills; one within 0.5 s of the first is the same one delivered twice (as
  // `timeout` does: to the process, then to its group).
  if (now - g_first_interrupt_ns.load() > 500000000LL) std::_Exit(130);
}

struct TuneArgs {
  std::string job;
  std::string out;
  int threads = 0;
  uint64_t seed = 0;
  int max_evals = -1;
  double max_time_s = -1.0;
  bool validate = false;
  bool pareto = false;
  bool no_plots = false;
  bool quiet = false;
};

std::string Duration(double s) {
  char b[32];
  if (s < 120) {
    std::snprintf(b, sizeof b, "%.0f s", s);
  } else {
    std::snprintf(b, sizeof b, "%.1f min", s / 60);
  }
  return b;
}

int RunTune(const TuneArgs& args) {
  using namespace bstune;
  std::signal(SIGINT, OnInterrupt);  // from the start: a Ctrl-C while loading stops at once
  const TuneJob job = LoadTuneJob(args.job);
  for (const std::string& w : job.warnings)
    std::fprintf(stderr, "bstune: warning: %s\n", w.c_str());
  TuneRunOptions o;
  o.threads = args.threads;
  o.seed = args.seed;
  o.max_evaluations = args.max_evals;
  o.max_time_s = args.max_time_s;
  o.validate = args.validate;
  o.pareto = args.pareto;
  o.plots = !args.no_plots;
  o.stop = &g_stop;
  const bool tty = ::isatty(STDERR_FILENO) != 0;
  double last_print = -1e9;
  bool open_line = false;
  if (!args.quiet) {
    o.message = [&](const std::string& m) {
      if (open_line) std::fputc('\n', stderr);
      open_line = false;
      std::fprintf(stderr, "%s\n", m.c_str());
    };
    // Live progress: a rewritten line on a terminal (5 per second), a line every 5 s otherwise.
    o.progress = [&](const TuneProgress& p) {
      const bool last = p.evaluations >= p.budget;
      if (p.elapsed_s - last_print < (tty ? 0.2 : 5.0) && !last) return;
      last_print = p.elapsed_s;
      const CostBreakdown& b = *p.best;
      std::fprintf(stderr,
                   "%s[%s] eval %d/%d  best %.4g (track %s effort %s noise %s sat %s)  "
                   "%s elapsed, ETA %s%s",
                   tty ? "\r" : "", p.phase, p.evaluations, p.budget, b.total,
                   Fmt(b.tracking).c_str(), Fmt(b.effort).c_str(), Fmt(b.noise).c_str(),
                   Fmt(b.saturation).c_str(), Duration(p.elapsed_s).c_str(),
                   Duration(p.eta_s).c_str(), tty ? "   " : "\n");
      open_line = tty;
    };
  }
  const TuneRunResult r = RunTuneJob(job, args.out, o);
  std::signal(SIGINT, SIG_DFL);
  if (open_line) std::fputc('\n', stderr);
  for (const std::string& w : r.warnings) std::fprintf(stderr, "bstune: warning: %s\n", w.c_str());
  if (!args.quiet) {
    std::printf("%s\n", r.summary.BriefReport().c_str());
    std::printf("  %-10s %10s %10s %10s %10s %10s  %s\n", "gains", "cost", "tracking", "effort",
                "noise", "saturation", "diverged runs");
    for (const NamedCost& c : r.compare) {
      std::printf("  %-10s %10.4g %10s %10s %10s %10s  %d\n", c.name.c_str(), c.cost.total,
                  Fmt(c.cost.tracking).c_str(), Fmt(c.cost.effort).c_str(),
                  Fmt(c.cost.noise).c_str(), Fmt(c.cost.saturation).c_str(), c.cost.diverged);
    }
    // Per scenario run, tuned gains (raw metrics, SI units).
    const auto& runs = r.summary.best_cost.runs;
    std::printf("  tuned, per scenario run:  %-28s %8s %11s %10s %11s %6s\n", "case", "cost",
                "RMS e1", "RMS u", "noise ampl.", "sat.");
    for (size_t i = 0; i < runs.size() && i < 40; ++i) {
      const auto& run = runs[i];
      std::string label = job.set.cases[static_cast<size_t>(run.case_index)].label;
      if (run.seed != 0) label += " seed=" + std::to_string(run.seed);
      std::printf("  %-52s %8.4g %11s %10s %11s %6s%s\n", label.c_str(), run.cost,
                  Fmt(run.tracking).c_str(), Fmt(run.effort).c_str(), Fmt(run.noise).c_str(),
                  Fmt(run.saturation).c_str(),
                  run.status == RunStatus::kDiverged ? "  DIVERGED" : "");
    }
    if (runs.size() > 40) std::printf("  … %zu more in %s\n", runs.size() - 40, args.out.c_str());
    if (!r.validation.empty()) {
      std::printf("  validation set:\n");
      for (const NamedCost& c : r.validation) {
        std::printf("  %-10s %10.4g %10s %10s %10s %10s  %d\n", c.name.c_str(), c.cost.total,
                    Fmt(c.cost.tracking).c_str(), Fmt(c.cost.effort).c_str(),
                    Fmt(c.cost.noise).c_str(), Fmt(c.cost.saturation).c_str(), c.cost.diverged);
      }
    }
    std::printf("  wrote");
    for (const std::string& f : r.files) std::printf(" %s", f.c_str());
    std::printf("\n");
  }
  if (r.interrupted) {
    std::fprintf(stderr, "bstune: interrupted; %s holds the best gains so far\n", args.out.c_str());
    return 130;
  }
  return r.summary.termination.rfind("error", 0) == 0 ? 1 : 0;
}

struct BenchArgs {
  std::string bench;
  std::string out;
  int threads = 0;
  std::vector<std::string> gains;
  bool no_plots = false;
  bool quiet = false;
};

int RunBenchCommand(const BenchArgs& args) {
  using namespace bstune;
  const BenchJob job = LoadBenchJob(args.bench);
  BenchOptions o;
  o.threads = args.threads;
  o.plots = !args.no_plots;
  for (const std::string& g : args.gains) {
    const size_t eq = g.find('=');
    if (eq == std::string::npos || eq == 0) {
      throw ConfigError("--gains " + g + ": expected NAME=GAINS.json");
    }
    o.gains_override.emplace_back(g.substr(0, eq), g.substr(eq + 1));
  }
  if (!args.quiet)
    o.message = [](const std::string& m) { std::fprintf(stderr, "%s\n", m.c_str()); };
  const BenchResult r = RunBench(job, args.out, o);
  if (!args.quiet) {
    std::printf("%s: %zu runs in %.1f s\n  %-22s %10s %10s %10s %12s %10s %9s\n", job.name.c_str(),
                r.rows.size(), r.time_s, "controller", "e1_max", "e1_rms", "F_rms", "noise ampl.",
                "speed lost", "diverged");
    for (const std::string& c : r.controllers) {
      const auto diverged = std::count_if(r.rows.begin(), r.rows.end(), [&](const BenchRow& row) {
        return row.controller == c && row.status == RunStatus::kDiverged;
      });
      std::printf("  %-22s %10s %10s %10s %12s %10s %9ld\n", c.c_str(),
                  Fmt(AggregateMetric(r, c, "e1_max").worst).c_str(),
                  Fmt(AggregateMetric(r, c, "e1_rms").mean).c_str(),
                  Fmt(AggregateMetric(r, c, "F_rms").mean).c_str(),
                  Fmt(AggregateMetric(r, c, "noise_amplification").mean).c_str(),
                  Fmt(AggregateMetric(r, c, "speed_lost").mean).c_str(),
                  static_cast<long>(diverged));
    }
    std::printf("  (e1_max: worst case; the others: means)\n  wrote");
    for (const std::string& f : r.files)
      std::printf(" %s", (std::filesystem::path(args.out) / f).c_str());
    std::printf("\n");
  }
  return 0;
}

struct PipelineArgs {
  std::string out;
  std::string tuning;
  int threads = 0;
  bool quick = false;
  bool no_plots = false;
  bool quiet = false;
};

int RunPipelineCommand(const PipelineArgs& args) {
  bstune::PipelineOptions o;
  if (!args.tuning.empty()) {
    o.tuning_dir = args.tuning;
  } else if (!std::filesystem::exists("tuning/lane_keeping_tune.json")) {
    o.tuning_dir = BSTUNE_INSTALLED_TUNING_DIR;
  }
  o.threads = args.threads;
  o.quick = args.quick;
  o.plots = !args.no_plots;
  const auto t0 = std::chrono::steady_clock::now();
  if (!args.quiet) {
    o.message = [t0](const std::string& m) {
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::fprintf(stderr, "%6.1f s  %s\n", s, m.c_str());
    };
  }
  const bstune::PipelineResult r = bstune::RunPipeline(args.out, o);
  if (!args.quiet) std::printf("pipeline done in %.0f s: %s\n", r.time_s, r.report.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "bstune — sliding-mode backstepping with disturbance observer and super-twisting input:\n"
      "simulate, identify, tune, benchmark and deploy (see README.md)."};
  app.require_subcommand(1);
  app.set_version_flag("--version", bstune::kVersion);

  SimulateArgs sim;
  CLI::App* simulate = app.add_subcommand(
      "simulate",
      "Closed-loop simulation of a scenario: writes DIR/trace.csv, DIR/summary.json and the\n"
      "paper-style figures (fig1..fig5*.png; on the vehicle fig7..fig9*.png and the same run\n"
      "without DBC in trace_no_dbc.csv). Exit code 3 if the run diverged.");
  simulate->add_option("scenario", sim.scenario, "SCENARIO.json")
      ->required()
      ->check(CLI::ExistingFile);
  simulate->add_option("--out", sim.out, "output directory")->required();
  simulate
      ->add_option("--gains", sim.gains,
                   "GAINS.json replacing the scenario's gains (or its controller, for a tuned "
                   "baseline)")
      ->check(CLI::ExistingFile);
  simulate->add_option("--seed", sim.seed, "measurement-noise seed replacing the scenario's (> 0)");
  simulate->add_option("--mode", sim.mode, "override timing.mode")
      ->check(CLI::IsMember({"sampled", "continuous"}));
  simulate->add_flag("--no-plots", sim.no_plots, "skip the PNG figures");
  simulate->add_flag("--quiet,-q", sim.quiet, "print nothing on success");

  LogArgs log;
  CLI::App* log_cmd = app.add_subcommand(
      "log",
      "Drives the truth vehicle through a maneuver (open loop) and writes what its sensors\n"
      "measured in the DESIGN log schema (measured e1..e4, e*_true, c0..c3, ...).");
  log_cmd->add_option("maneuver", log.maneuver, "MANEUVER.json")
      ->required()
      ->check(CLI::ExistingFile);
  log_cmd->add_option("--out", log.out, "LOG.csv")->required();
  log_cmd->add_option("--seed", log.seed, "sensor-noise seed replacing the maneuver's (> 0)");
  log_cmd->add_flag("--quiet,-q", log.quiet, "print nothing on success");

  IdentifyArgs ident;
  CLI::App* identify = app.add_subcommand(
      "identify",
      "Identifies the lateral error model (83) from logs with Ceres (output error, multiple\n"
      "shooting): MODEL.json with standard deviations, a markdown report and fit plots.\n"
      "Exit code 4 if nothing is identifiable.");
  identify->add_option("logs", ident.logs, "estimation LOG.csv files")
      ->required()
      ->check(CLI::ExistingFile);
  identify->add_option("--out", ident.out, "MODEL.json")->required();
  identify
      ->add_option("--mode", ident.mode,
                   "free (11 coefficients at one speed) or grey-box (Cf, Cr, Iz)")
      ->check(CLI::IsMember({"free", "grey-box"}));
  identify
      ->add_option("--vehicle", ident.vehicle, "VEHICLE.json (m, lf, lr, tw; grey-box needs it)")
      ->check(CLI::ExistingFile);
  identify->add_option("--validate", ident.validate, "validation LOG.csv files")
      ->check(CLI::ExistingFile);
  identify->add_flag("--no-offsets", ident.no_offsets,
                     "no per-log constant offsets on the e2, e4 rows");
  identify->add_flag("--huber", ident.huber, "Huber loss against outliers (3 sigma)");
  identify->add_option("--segment-s", ident.segment_s, "multiple-shooting segment length [s]");
  identify->add_option("--cluster-s", ident.cluster_s,
                       "length of the residual clusters of the robust uncertainty [s]");
  identify->add_flag("--ceres-covariance", ident.ceres_covariance,
                     "std_white by ceres::Covariance (sparse QR) instead of the Schur complement");
  identify->add_flag(
      "--constant-coefficients", ident.constant_coefficients,
      "free mode: hold the coefficients constant instead of following eq. (83)'s 1/vx "
      "to the logged speed");
  identify
      ->add_option("--input-noise-replicates", ident.input_noise_replicates,
                   "re-solve N times with a second realisation of the steering noise for the "
                   "errors-in-variables share of the std (0 = off; default 16)")
      ->check(CLI::NonNegativeNumber);
  identify->add_option(
      "--brake-lag", ident.brake_lag,
      "first-order lag between the logged F_bs and the force: 'estimate' (with the "
      "coefficients; from the vehicle's brakes.lag_s or 0.1 s), 'vehicle' (the vehicle's, "
      "fixed) or seconds (fixed; 0 = none); default: estimate");
  identify->add_option("--threads", ident.threads, "threads for Ceres");
  identify->add_flag("--no-plots", ident.no_plots, "skip the PNG plots");
  identify->add_flag("--quiet,-q", ident.quiet, "print nothing on success");

  TuneArgs tune;
  CLI::App* tune_cmd = app.add_subcommand(
      "tune",
      "Tunes the controller's gains with NLopt against tracking, effort and noise\n"
      "amplification over the job's scenario set: writes GAINS.json (gains, cost breakdown\n"
      "per term and scenario, what is needed to repeat the run), GAINS_history.csv and plots.\n"
      "Ctrl-C stops cleanly and writes the best gains so far (exit code 130).");
  tune_cmd->add_option("job", tune.job, "JOB.json")->required()->check(CLI::ExistingFile);
  tune_cmd->add_option("--out", tune.out, "GAINS.json")->required();
  tune_cmd->add_option("--threads", tune.threads,
                       "threads (0 = all cores); any count gives the "
                       "same result");
  tune_cmd->add_option("--seed", tune.seed, "NLopt seed replacing the job's (> 0)");
  tune_cmd->add_option("--max-evals", tune.max_evals,
                       "cap on the evaluations (split between the phases as in the job)");
  tune_cmd->add_option("--max-time", tune.max_time_s, "wall-clock budget [s] replacing the job's");
  tune_cmd->add_flag("--validate", tune.validate,
                     "also evaluate start, compare and tuned gains on the job's validation set");
  tune_cmd->add_flag("--pareto", tune.pareto, "also sweep the job's Pareto front");
  tune_cmd->add_flag("--no-plots", tune.no_plots, "skip the PNG plots");
  tune_cmd->add_flag("--quiet,-q", tune.quiet, "print nothing on success");

  BenchArgs bench;
  CLI::App* bench_cmd = app.add_subcommand(
      "bench",
      "Runs the proposed controller and the baselines (LQR, PID, SMC, backstepping without DOB,\n"
      "no DBC, ...) on a scenario swept over speed, friction, mass, noise, bank and seeds: writes\n"
      "DIR/metrics.csv (one row per controller and run), DIR/report.md and the plots.");
  bench_cmd->add_option("bench", bench.bench, "BENCH.json")->required()->check(CLI::ExistingFile);
  bench_cmd->add_option("--out", bench.out, "output directory")->required();
  bench_cmd->add_option("--threads", bench.threads, "threads (0 = all cores)");
  bench_cmd->add_option("--gains", bench.gains,
                        "NAME=GAINS.json: replace the gains of the controller NAME");
  bench_cmd->add_flag("--no-plots", bench.no_plots, "skip the PNG plots");
  bench_cmd->add_flag("--quiet,-q", bench.quiet, "print nothing on success");

  PipelineArgs pipe;
  CLI::App* pipeline_cmd = app.add_subcommand(
      "pipeline",
      "The whole workflow on the shipped defaults: identification logs from the truth vehicle\n"
      "(DIR/logs), grey-box identification (DIR/model), robust tuning on the identified model\n"
      "(DIR/tune), the benchmark against the baselines on the truth vehicle (DIR/bench), and\n"
      "DIR/report.md linking every table and plot.");
  pipeline_cmd->add_option("--out", pipe.out, "output directory")->required();
  pipeline_cmd->add_option("--tuning", pipe.tuning,
                           "the shipped tuning/ directory (default: ./tuning, else the installed "
                           "one)");
  pipeline_cmd->add_option("--threads", pipe.threads, "threads (0 = all cores)");
  pipeline_cmd->add_flag("--quick", pipe.quick,
                         "a shortened configuration (small tuning budget, 2-case bench)");
  pipeline_cmd->add_flag("--no-plots", pipe.no_plots, "skip the PNG plots");
  pipeline_cmd->add_flag("--quiet,-q", pipe.quiet, "print nothing on success");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    if (*simulate) return RunSimulate(sim);
    if (*log_cmd) return RunLog(log);
    if (*identify) return RunIdentify(ident);
    if (*tune_cmd) return RunTune(tune);
    if (*bench_cmd) return RunBenchCommand(bench);
    if (*pipeline_cmd) return RunPipelineCommand(pipe);
  } catch (const bstune::ConfigError& e) {
    std::fprintf(stderr, "bstune: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bstune: error: %s\n", e.what());
    return 1;
  }
  return 0;
}

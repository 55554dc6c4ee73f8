// bstune — command-line entry point. One binary, git-style subcommands.
#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <string>

#include "bstune/io/atomic_file.h"
#include "bstune/io/output.h"
#include "bstune/io/scenario_io.h"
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
  if (!args.gains.empty()) scenario.gains = LoadGains(args.gains);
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
  Simulator::Workspace ws = sim->MakeWorkspace();
  const auto start = std::chrono::steady_clock::now();
  const RunResult result = sim->Evaluate(&ws, /*record_trace=*/true);
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  const std::filesystem::path out(args.out);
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
    std::printf("%s: %s, %d samples to t = %.4g s in %.1f ms (%s, s2d source %s)\n",
                scenario.name.c_str(), ToString(result.status), result.samples, result.t_end,
                elapsed * 1e3,
                scenario.timing.mode == SimulationMode::kSampled ? "sampled" : "continuous",
                ToString(scenario.gains.s2d.kind));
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
  simulate->add_option("--gains", sim.gains, "GAINS.json replacing the scenario's gains")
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

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    if (*simulate) return RunSimulate(sim);
    if (*log_cmd) return RunLog(log);
  } catch (const bstune::ConfigError& e) {
    std::fprintf(stderr, "bstune: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bstune: error: %s\n", e.what());
    return 1;
  }
  return 0;
}

// `bstune simulate SCENARIO.json --out DIR`
#include <cstdio>
#include <string>

#include "bstune/app/simulate_job.h"
#include "cli.h"

namespace bstune::cli {

namespace {

class SimulateCommand final : public Command {
 public:
  CLI::App* Register(CLI::App& app) override {
    CLI::App* c = app.add_subcommand(
        "simulate",
        "Closed-loop simulation of a scenario: writes DIR/trace.csv, DIR/summary.json and the\n"
        "paper-style figures (fig1..fig5*.png; on the vehicle fig7..fig9*.png and the same run\n"
        "without DBC in trace_no_dbc.csv). Exit code 3 if the run diverged.");
    c->add_option("scenario", o_.scenario, "SCENARIO.json")->required()->check(CLI::ExistingFile);
    c->add_option("--out", out_, "output directory")->required();
    c->add_option("--gains", o_.gains,
                  "GAINS.json replacing the scenario's gains (or its controller, for a tuned "
                  "baseline)")
        ->check(CLI::ExistingFile);
    c->add_option("--seed", o_.seed, "measurement-noise seed replacing the scenario's (> 0)");
    c->add_option("--mode", mode_, "override timing.mode")
        ->check(CLI::IsMember({"sampled", "continuous"}));
    c->add_option("--trace", trace_,
                  "trace format(s), comma-separated: csv (trace.csv), hdf5 (trace.h5: one "
                  "dataset per column with its units; for long runs and MATLAB/Python/Julia) or "
                  "csv,hdf5")
        ->default_str("csv")
        ->check(CLI::Validator(
            [](std::string& v) -> std::string {
              if (v == "csv" || v == "hdf5" || v == "csv,hdf5" || v == "hdf5,csv") return "";
              return "'" + (v.size() > 40 ? v.substr(0, 40) + "…" : v) +
                     "': expected csv, hdf5 or csv,hdf5";
            },
            "csv|hdf5|csv,hdf5"));
    AddThreadsOption(c, &o_.threads,
                     "threads for the run: with 2 or more (3 with trace.csv, which is written "
                     "beside the run), a continuous run with an adaptive integrator records its "
                     "samples on a thread of its own (the same results)");
    AddNoLimitFlag(c, &o_.no_limit, "a run");
    c->add_flag("--no-plots", no_plots_, "skip the PNG figures");
    c->add_flag("--quiet,-q", quiet_, "print nothing on success");
    return c;
  }

  ExitCode Run() override {
    InterruptAtOnce(
        "the files written so far are whole (the old ones or the new), no "
        "temporary is left");
    o_.out = out_;
    o_.plots = !no_plots_;
    o_.trace_csv = trace_.find("csv") != std::string::npos;
    o_.trace_hdf5 = trace_.find("hdf5") != std::string::npos;
    if (mode_ == "sampled") o_.mode = SimulationMode::kSampled;
    if (mode_ == "continuous") o_.mode = SimulationMode::kContinuous;
    const SimulateSummary s = RunSimulate(o_);
    if (!quiet_) {
      const Metrics& m = s.result.metrics;
      std::printf(
          "%s: %s, %d samples to t = %.4g s in %.1f ms (%s, %s)\n", s.scenario.c_str(),
          ToString(s.result.status), s.result.samples, s.result.t_end, s.run_time_in_seconds * 1e3,
          s.mode == SimulationMode::kSampled ? "sampled" : "continuous", s.controller.c_str());
      std::printf("  e1: max %s, rms %s   u: max %s, rms %s, int u^2 %s, TV %s\n",
                  Fmt(m.e1_max_abs).c_str(), Fmt(m.e1_rms).c_str(), Fmt(m.u_max_abs).c_str(),
                  Fmt(m.u_rms).c_str(), Fmt(m.u_integral_sq).c_str(),
                  Fmt(m.u_total_variation).c_str());
      std::printf("  max |z2| after %.3g s: %s   DOB error max: d1 %s, d2 %s\n", s.z2_after_s,
                  Fmt(m.z2_max_abs_after).c_str(), Fmt(m.d1_error_max_abs).c_str(),
                  Fmt(m.d2_error_max_abs).c_str());
      if (std::isfinite(m.noise_amplification)) {
        std::printf("  noise amplification RMS(du)/RMS(noise): %s\n",
                    Fmt(m.noise_amplification).c_str());
      }
      if (s.substeps) std::printf("  %s\n", SubstepsSummary(*s.substeps).c_str());
      std::printf("  wrote");
      for (size_t i = 0; i < s.files.size(); ++i) {
        std::printf("%s %s", i ? "," : "", s.files[i].c_str());
      }
      std::printf("\n");
    }
    for (const std::string& w : s.warnings) Warn(w);
    if (s.result.status != RunStatus::kCompleted) {
      std::fprintf(stderr, "bstune: the run diverged after t = %.6g s: %s%s%s\n", s.result.t_end,
                   s.result.reason, s.result.plant_failure.empty() ? "" : ": ",
                   s.result.plant_failure.c_str());
      return ExitCode::kDiverged;
    }
    return ExitCode::kSuccess;
  }

 private:
  SimulateOptions o_;
  std::string out_;
  std::string mode_;
  std::string trace_ = "csv";
  bool no_plots_ = false;
  bool quiet_ = false;
};

}  // namespace

std::unique_ptr<Command> MakeSimulateCommand() { return std::make_unique<SimulateCommand>(); }

}  // namespace bstune::cli

// `bstune bench BENCH.json --out DIR`
#include <algorithm>
#include <cstdio>
#include <filesystem>

#include "bstune/app/bench_job.h"
#include "cli.h"

namespace bstune::cli {

namespace {

class BenchCommand final : public Command {
 public:
  CLI::App* Register(CLI::App& app) override {
    CLI::App* c = app.add_subcommand(
        "bench",
        "Runs the proposed controller and the baselines (LQR, PID, SMC, backstepping without DOB,\n"
        "no DBC, ...) on a scenario swept over speed, friction, mass, noise, bank and seeds: "
        "writes\nDIR/metrics.csv (one row per controller and run), DIR/report.md and the plots.");
    c->add_option("bench", bench_, "BENCH.json")->required()->check(CLI::ExistingFile);
    c->add_option("--out", out_, "output directory")->required();
    AddThreadsOption(c, &o_.threads, "threads");
    c->add_option("--gains", gains_, "NAME=GAINS.json: replace the gains of the controller NAME");
    c->add_flag("--resume", o_.resume,
                "continue a killed run of the same sweep: skip the runs DIR/metrics.journal.csv "
                "holds (the outputs equal an uninterrupted run's)");
    AddNoLimitFlag(c, &o_.no_limit, "a sweep");
    c->add_flag("--no-plots", no_plots_, "skip the PNG plots");
    c->add_flag("--quiet,-q", quiet_, "print nothing on success");
    return c;
  }

  bool OnEveryRank() const override { return true; }

  ExitCode Run() override {
    InterruptAtOnce(
        (std::filesystem::path(out_) / "metrics.journal.csv").string() +
        " keeps every run completed (once the sweep has begun): the same command with --resume "
        "goes on from there");
    const BenchJob job = LoadBenchJob(bench_);
    o_.plots = !no_plots_;
    o_.team = &CurrentTeam();
    for (const std::string& g : gains_) {
      const size_t eq = g.find('=');
      if (eq == std::string::npos || eq == 0) {
        throw ConfigError("", "--gains " + g, "expected NAME=GAINS.json");
      }
      o_.gains_override.emplace_back(g.substr(0, eq), g.substr(eq + 1));
    }
    if (!quiet_) o_.message = [](const std::string& m) { std::fprintf(stderr, "%s\n", m.c_str()); };
    const BenchResult r = RunBench(job, out_, o_);
    if (!quiet_) {
      std::printf("%s: %zu runs in %.1f s\n  %-22s %10s %10s %10s %12s %10s %9s\n",
                  job.name.c_str(), r.rows.size(), r.time_s, "controller", "e1_max", "e1_rms",
                  "F_rms", "noise ampl.", "speed lost", "diverged");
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
      for (const std::string& f : r.files) {
        std::printf(" %s", (std::filesystem::path(out_) / f).c_str());
      }
      std::printf("\n");
    }
    return ExitCode::kSuccess;
  }

 private:
  BenchOptions o_;
  std::string bench_;
  std::string out_;
  std::vector<std::string> gains_;
  bool no_plots_ = false;
  bool quiet_ = false;
};

}  // namespace

std::unique_ptr<Command> MakeBenchCommand() { return std::make_unique<BenchCommand>(); }

}  // namespace bstune::cli

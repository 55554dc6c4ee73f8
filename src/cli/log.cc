// `bstune log MANEUVER.json --out LOG.csv`
#include <cstdio>

#include "bstune/app/log_job.h"
#include "cli.h"

namespace bstune::cli {

namespace {

class LogCommand final : public Command {
 public:
  CLI::App* Register(CLI::App& app) override {
    CLI::App* c = app.add_subcommand(
        "log",
        "Drives the truth vehicle through a maneuver (open loop) and writes what its sensors\n"
        "measured in the DESIGN log schema (measured e1..e4, e*_true, c0..c3, ...).");
    c->add_option("maneuver", o_.maneuver, "MANEUVER.json")->required()->check(CLI::ExistingFile);
    c->add_option("--out", out_, "LOG.csv")->required();
    c->add_option("--seed", o_.seed, "sensor-noise seed replacing the maneuver's (> 0)");
    c->add_flag("--quiet,-q", quiet_, "print nothing on success");
    return c;
  }

  ExitCode Run() override {
    InterruptAtOnce(
        "the files written so far are whole (the old ones or the new), no "
        "temporary is left");
    o_.out = out_;
    const LogSummary s = RunLog(o_);
    if (!quiet_) {
      std::printf("%s: %.4g s of %s at %.4g km/h, logged at %.4g Hz to %s (%ld lines)\n",
                  s.maneuver.c_str(), s.duration_s, s.vehicle.c_str(), s.speed_kmh, s.log_rate_hz,
                  out_.c_str(), s.lines);
    }
    return ExitCode::kSuccess;
  }

 private:
  LogOptions o_;
  std::string out_;
  bool quiet_ = false;
};

}  // namespace

std::unique_ptr<Command> MakeLogCommand() { return std::make_unique<LogCommand>(); }

}  // namespace bstune::cli

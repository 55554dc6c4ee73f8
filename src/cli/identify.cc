// `bstune identify LOG.csv… --out MODEL.json`
#include <cstdio>

#include "bstune/app/identify_job.h"
#include "bstune/format.h"
#include "bstune/io/log_io.h"
#include "bstune/io/model_io.h"
#include "cli.h"

namespace bstune::cli {

namespace {

class IdentifyCommand final : public Command {
 public:
  CLI::App* Register(CLI::App& app) override {
    CLI::App* c = app.add_subcommand(
        "identify",
        "Identifies the lateral error model (83) from logs with Ceres (output error, multiple\n"
        "shooting): MODEL.json with standard deviations, a markdown report and fit plots.\n"
        "Exit code 4 if nothing is identifiable.");
    c->add_option("logs", o_.logs, "estimation LOG.csv files")
        ->required()
        ->check(CLI::ExistingFile);
    c->add_option("--out", out_, "MODEL.json")->required();
    c->add_option("--mode", mode_, "free (11 coefficients at one speed) or grey-box (Cf, Cr, Iz)")
        ->check(CLI::IsMember({"free", "grey-box"}));
    c->add_option("--vehicle", vehicle_, "VEHICLE.json (m, lf, lr, tw; grey-box needs it)")
        ->check(CLI::ExistingFile);
    c->add_option("--validate", o_.validation, "validation LOG.csv files")
        ->check(CLI::ExistingFile);
    CLI::Option* columns =
        c->add_option("--columns", columns_,
                      "where the schema's columns are in your CSV, and their units: "
                      "'delta=steer_angle_deg:deg, vx=speed_kmh:km/h, t=time_ms:ms' (units s, ms, "
                      "us, m, cm, rad, deg, m/s, km/h, rad/s, deg/s, N, kN, m/s^2, g)");
    c->add_option("--log-map", log_map_, "LOGMAP.json: the same as --columns, as a file")
        ->check(CLI::ExistingFile)
        ->excludes(columns);
    c->add_flag("--no-offsets", no_offsets_, "no per-log constant offsets on the e2, e4 rows");
    c->add_flag("--huber", m_.huber, "Huber loss against outliers (3 sigma)");
    c->add_option("--segment-s", m_.segment_s, "multiple-shooting segment length [s]")
        ->check(Positive());
    c->add_option("--cluster-s", m_.cluster_s,
                  "length of the residual clusters of the robust uncertainty [s]")
        ->check(Positive());
    c->add_flag("--ceres-covariance", m_.ceres_covariance,
                "std_white by ceres::Covariance (sparse QR) instead of the Schur complement");
    c->add_flag("--constant-coefficients", constant_coefficients_,
                "free mode: hold the coefficients constant instead of following eq. (83)'s 1/vx "
                "to the logged speed");
    c->add_option("--input-noise-replicates", m_.input_noise_replicates,
                  "re-solve N times with a second realisation of the steering noise for the "
                  "errors-in-variables share of the std (0 = off; default 16; at most " +
                      std::to_string(kMaxInputNoiseReplicates) + ")")
        ->check(CLI::Range(0, kMaxInputNoiseReplicates));
    c->add_option("--brake-lag", brake_lag_,
                  "first-order lag between the logged F_bs and the force: 'estimate' (with the "
                  "coefficients; from the vehicle's brakes.lag_s or 0.1 s), 'vehicle' (the "
                  "vehicle's, fixed) or seconds (fixed; 0 = none); default: estimate");
    c->add_option("--intersample", intersample_,
                  "how an input behaved between samples, for every log whatever it declares: "
                  "NAME=zoh|foh|cubic|auto (NAME delta, psi_dot_des, F_bs; repeatable). Default: "
                  "each log's '# intersample:' line, else delta and psi_dot_des by AIC (auto) and "
                  "F_bs held (zoh)");
    c->add_option("--max-lateral-acceleration", m_.max_lateral_acceleration,
                  "leave out the samples whose |a_y| exceeds A [m/s^2] (beyond the tyres' linear "
                  "range; each log split there, as at a gap); a_y from the log's ay column, else "
                  "from the slope of e2")
        ->check(Positive());
    c->add_option("--steering-ratio", m_.steering_ratio,
                  "steering-wheel angle over road-wheel angle, for logs whose delta is their "
                  "steering_wheel column (no delta column; map it as steering_wheel=NAME): "
                  "delta = steering_wheel / R. Default: the vehicle's steering.ratio")
        ->check(CLI::Range(1.0, 100.0));
    AddThreadsOption(c, &m_.num_threads, "threads for Ceres");
    c->add_flag("--no-plots", no_plots_, "skip the PNG plots");
    c->add_flag("--quiet,-q", quiet_, "print nothing on success");
    c->add_flag("--verbose,-v", verbose_,
                "also print Ceres's own warnings (rejected trial steps, evaluation errors)");
    return c;
  }

  ExitCode Run() override {
    InterruptAtOnce(
        "the files written so far are whole (the old ones or the new), no "
        "temporary is left");
    SetSolverLog(verbose_);
    if (!columns_.empty()) o_.columns = ParseLogColumnMap(columns_, "--columns");
    if (!log_map_.empty()) o_.columns = LoadLogColumnMap(log_map_);
    IdentifyArgs args;
    args.mode = mode_;
    args.vehicle = vehicle_;
    args.brake_lag = brake_lag_;
    args.intersample = intersample_;
    args.no_offsets = no_offsets_;
    args.constant_coefficients = constant_coefficients_;
    m_ = ResolveIdentifyOptions(args, m_);
    o_.identify = m_;
    o_.out = out_;
    o_.plots = !no_plots_;
    if (!quiet_) {
      std::fprintf(stderr, "identify: %zu estimation log(s), %zu validation log(s), %s mode ...\n",
                   o_.logs.size(), o_.validation.size(), mode_.c_str());
    }
    const IdentifyRunSummary r = RunIdentify(o_);
    for (const std::string& w : r.warnings) Warn(w);
    for (const std::string& w : r.summary.warnings) Warn(w);
    if (!quiet_) Print(r);
    return r.summary.termination == IdentifySummary::Termination::kNothingIdentifiable
               ? ExitCode::kNotIdentifiable
               : ExitCode::kSuccess;
  }

 private:
  void Print(const IdentifyRunSummary& r) const {
    const IdentifiedModel& model = r.model;
    if (r.summary.termination == IdentifySummary::Termination::kNothingIdentifiable) {
      // No solve ran: no time or solver report to give, no coefficient to list.
      std::printf(
          "nothing identified at %.4g km/h: no input was excited (the warning names what "
          "was constant); every coefficient is null in\n  ",
          model.vx * 3.6);
      for (const std::string& f : r.files) std::printf(" %s", f.c_str());
      std::printf("\n");
      return;
    }
    std::printf("identified at %.4g km/h in %.2f s (%s)\n", model.vx * 3.6,
                r.summary.total_time_in_seconds, r.summary.ceres_report.c_str());
    for (int i = 0; i < LateralCoefficients::kCount; ++i) {
      const CoefficientSource from = model.source[static_cast<size_t>(i)];
      std::printf("  %-5s %12s  %s\n", LateralCoefficients::kNames[i],
                  FormatNumber(model.Value(i), "%.6g").c_str(),
                  model.identifiable[i]                 ? ("+- " + Fmt(model.std[i])).c_str()
                  : from == CoefficientSource::kVehicle ? "not identifiable: the vehicle's value"
                                                        : "not identifiable: no value");
    }
    const std::string lag_how = model.brake_lag_estimated
                                    ? "  +- " + Fmt(model.brake_lag_std) + " (estimated)"
                                : model.brake_lag_note.empty() ? std::string(" (fixed)")
                                                               : " (" + model.brake_lag_note + ")";
    std::printf("  brake lag %.4g s%s\n", model.inputs.brake_lag_s, lag_how.c_str());
    std::printf("  between samples: %s\n", IntersampleSummary(model).c_str());
    for (const LogFit& f : model.fits) {
      std::printf("  fit %-11s %s: e1 %.1f%% e2 %.1f%% e3 %.1f%% e4 %.1f%%\n",
                  f.validation ? "validation" : "estimation", f.path.c_str(), f.fit_percent[0],
                  f.fit_percent[1], f.fit_percent[2], f.fit_percent[3]);
    }
    for (const LogFit& f : model.fits) {  // the residual tests' verdicts (the report has lags)
      std::string verdicts;
      for (int i = 0; i < 4; ++i) {
        const ResidualTest& t = f.residual_tests[static_cast<size_t>(i)];
        verdicts += " e" + std::to_string(i + 1) + " " +
                    (t.white    ? "white"
                     : t.tested ? "correlated"
                                : "not tested");
      }
      std::printf("  residuals %-11s %s:%s\n", f.validation ? "validation" : "estimation",
                  f.path.c_str(), verdicts.c_str());
    }
    using V = IdentifiedModel::Verdict;
    const std::string a24 =
        "a24 = " + Fmt(model.coefficients.a24) + " +- " + Fmt(model.std[2]) +
        (model.assumption2_verdict == V::kNotEstablished
             ? ", its sign not determined"
             : ", margin " + FormatNumber(model.assumption2_margin, "%.4g") + " 1/s");
    std::printf(
        "  Assumption 2 %s (%s)\n  wrote",
        model.assumption2_verdict == V::kFails ? "FAILS" : ToString(model.assumption2_verdict),
        a24.c_str());
    for (const std::string& f : r.files) std::printf(" %s", f.c_str());
    std::printf("\n");
  }

  IdentifyRunOptions o_;
  IdentifyOptions m_;  // the method's options from the flags
  std::string out_;
  std::string mode_ = "free";
  std::string vehicle_;
  std::string brake_lag_ = "estimate";
  bool no_offsets_ = false;
  std::string columns_;
  std::vector<std::string> intersample_;
  std::string log_map_;
  bool verbose_ = false;
  bool constant_coefficients_ = false;
  bool no_plots_ = false;
  bool quiet_ = false;
};

}  // namespace

std::unique_ptr<Command> MakeIdentifyCommand() { return std::make_unique<IdentifyCommand>(); }

}  // namespace bstune::cli

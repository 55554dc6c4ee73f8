// Identification of the lateral error model, eq. (83), from logs (Ceres): output error with
// multiple shooting, in `free` mode (the 11 coefficients at one speed) or `grey-box` (C_f, C_r,
// I_z jointly over logs at several speeds). In the shape of Ceres's Solve: IdentifyOptions in,
// the estimate (IdentifiedModel) and the solver's report (IdentifySummary) out. The method and its
// stages (src/identify/): docs/equations.md#identification and docs/identification.md.
#pragma once

#include <array>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "bstune/identify/residual_test.h"
#include "bstune/identify/vehicle_log.h"
#include "bstune/vehicle/vehicle.h"

namespace bstune {

enum class IdentifyMode { kFree, kGreyBox };

/// The most input-noise replicates (each is two Gauss–Newton steps over the whole problem).
inline constexpr int kMaxInputNoiseReplicates = 1000;

struct IdentifyOptions {
  IdentifyMode mode = IdentifyMode::kFree;
  /// Grey-box needs the vehicle's m, lf, lr, tw; free mode uses it (if given) for the value of
  /// coefficients the data cannot identify.
  std::optional<VehicleParams> vehicle;
  bool estimate_offsets = true;
  /// Free mode: the 11 coefficients hold at the logs' mean speed and follow eq. (83)'s speed
  /// dependence (a22, a24, a42, a44, b_w4 ∝ 1/v_x, b_w2 + v_x ∝ 1/v_x) to the logged speed of
  /// each step, so a speed that drifts during the drive (brake pulses) does not bias them. With
  /// a constant speed it changes nothing. (Grey-box mode always follows the speed.)
  bool follow_speed = true;
  /// First-order lag of the brake actuator [s] between the logged F_bs command and the force;
  /// 0 = none. Known (fixed) unless `estimate_brake_lag`, where it is the initial guess (0: 0.1 s).
  double brake_lag_s = 0.0;
  /// Estimate the brake lag with the coefficients (when F_bs is excited; bounds 0 … 2 s): one
  /// more parameter, in the coefficients' covariance. A lag below the logs' sample period is
  /// compared with the model without lag, which is kept when it fits at least as well.
  /// `bstune identify` and the pipeline estimate it by default (--brake-lag).
  bool estimate_brake_lag = false;
  bool huber = false;
  double huber_scale = 3.0;  ///< in units of the measurement noise std
  double segment_s = 2.0;    ///< multiple-shooting segment length [s]
  double continuity_weight = 100.0;
  /// Length of the clusters of consecutive segments for the cluster-robust uncertainty [s]:
  /// residuals further apart than this are taken as independent.
  double cluster_s = 5.0;
  /// Also compute the white-residual covariance with ceres::Covariance (sparse QR, SVD
  /// fallback) instead of the Schur complement; slower, the reference for the fast path.
  bool ceres_covariance = false;
  /// Replicates of the final solve (two Gauss–Newton steps from the solution) with a second
  /// realisation of the steering sensor's noise added to δ (and of the camera's to an excited
  /// ψ̇_des), whose spread (and mean shift) joins the stated covariance when that noise is above
  /// 1 % of the input's spread (errors in variables); 0 or 1 = off.
  int input_noise_replicates = 16;  ///< 0 … kMaxInputNoiseReplicates
  int max_iterations = 200;
  /// The prediction horizon of the k-step-ahead fit (LogFit::ahead_fit_percent) [s].
  double ahead_horizon_s = 1.0;
  int num_threads = 1;  ///< Ceres's threads: 1 … kMaxThreads, 0 = all cores
  /// How each input (LogInput order) behaved between samples, for every log whatever it
  /// declares (the command line beats the metadata); kAuto: chosen by AIC among zoh, foh and
  /// cubic when the input is excited (one choice for all logs). Empty: what each log declares
  /// (`# intersample:`), and for the logs that declare nothing δ and ψ̇_des chosen by AIC, F_bs
  /// held (a command).
  IntersampleDeclaration intersample;
  /// Samples whose lateral acceleration exceeds this [m/s²] are left out, each log split there
  /// (the tyres' linear range; infinite: none). |a_y| from the log's `ay` column, else from
  /// the slope of the measured ė₁ (ë₁ + v_x ψ̇_des).
  double max_lateral_acceleration = std::numeric_limits<double>::infinity();
  /// Steering-wheel angle over road-wheel angle, for a log whose δ is its steering_wheel column
  /// (VehicleLog::delta_from_steering_wheel): 0 takes the vehicle's `steering.ratio`.
  double steering_ratio = 0.0;
  bool IsValid(std::string* error) const;
};

/// The ratio that turns a log's steering_wheel into δ: options.steering_ratio, else the vehicle's
/// steering.ratio, else 0 (none).
double SteeringRatio(const IdentifyOptions& options);
/// The log with δ = steering_wheel / SteeringRatio(options) where it has no delta column
/// (VehicleLog::delta_from_steering_wheel, δ not yet filled); the log itself otherwise. Without a
/// ratio, a ConfigError naming the log. Identification calls it; so do those who simulate a log.
VehicleLog WithRoadWheelAngle(const VehicleLog& log, const IdentifyOptions& options);

/// How the logged inputs enter eq. (83): the identification's choices, reused to simulate.
struct ModelInputs {
  /// First-order lag of the brakes between the logged F_bs command and the force [s].
  double brake_lag_s = 0.0;
  /// The coefficients go from c.vx to the logged speed of each step (eq. (83)'s 1/v_x).
  bool follow_speed = false;
  /// > 0: ψ̇_des enters as its moving average over this window [s]; infinite: as each log's
  /// mean (a ψ̇_des that is not excited is camera noise around a constant curvature).
  double psid_average_s = 0.0;
  /// > 0: the logs' δ was their steering_wheel column divided by this (WithRoadWheelAngle).
  double steering_ratio = 0.0;
  /// Between samples (LogInput order; never kAuto): δ and ψ̇_des cubic, F_bs held, unless a
  /// log declares otherwise (VehicleLog::intersample, which wins for that log).
  std::array<Intersample, kNumLogInputs> intersample = {Intersample::kCubic, Intersample::kCubic,
                                                        Intersample::kZoh};
  /// The behaviour of input `i` in `log`: its declaration, else this.
  Intersample For(const VehicleLog& log, LogInput i) const {
    const auto k = static_cast<size_t>(i);
    return log.intersample[k].value_or(intersample[k]);
  }
};

/// One candidate of the intersample choice (IdentifyOptions::intersample kAuto): the inputs'
/// behaviour tried, and the AIC of the weighting pass's fit with it.
struct IntersampleCandidate {
  std::array<Intersample, kNumLogInputs> intersample{};
  double aic = 0.0;
};

struct LogFit {
  std::string path;
  bool validation = false;
  /// NRMSE fit per output, pure simulation from the least-squares initial state `x0` (as
  /// MATLAB's compare, whose default estimates the initial condition).
  std::array<double, 4> fit_percent{};
  /// The k-step-ahead fit (MATLAB compare's prediction horizon): from the measured state at
  /// every start, the model simulated for IdentifyOptions::ahead_horizon_s, compared with the
  /// measured state there. A marginally damped model drifts in pure simulation; this judges it
  /// on the horizon a controller acts on.
  std::array<double, 4> ahead_fit_percent{};
  std::array<double, 4> x0{};
  LateralCoefficients coefficients;  ///< the model simulated (grey-box: at the log's speed)
  double mean_fit_percent = 0.0;
  /// e₂, e₄ offsets: estimated with the model (estimation logs) or fitted with x0 (validation)
  std::array<double, 2> offsets{};
  double mean_speed = 0.0;
  /// Per output e1 … e4: the residual test of measured minus simulated (the simulation of
  /// fit_percent), as MATLAB's resid.
  std::array<ResidualTest, 4> residual_tests;
};

/// Where a coefficient's value comes from.
enum class CoefficientSource {
  kNone,       ///< not identifiable and no vehicle: no value (null in MODEL.json)
  kEstimated,  ///< identified from the logs (with its std)
  kVehicle,    ///< not identifiable from these logs: the vehicle's value (eq. (83), --vehicle)
};
const char* ToString(CoefficientSource source);  ///< "estimated", "vehicle", "none"

/// The estimate: what MODEL.json holds and what a scenario or a tuning job uses.
struct IdentifiedModel {
  IdentifyMode mode = IdentifyMode::kFree;
  double vx = 0.0;  ///< the speed the coefficients hold at (mean over the estimation logs)
  LateralCoefficients coefficients;
  /// Standard deviations; NaN where the coefficient is not identifiable from the data.
  std::array<double, 11> std{};
  std::array<bool, 11> identifiable{};
  /// Where each value comes from. A kNone coefficient's value in `coefficients` is only the
  /// placeholder the fit ran with (its input was not excited): MODEL.json writes it as null.
  std::array<CoefficientSource, 11> source{};
  /// The value of coefficient i for consumers: NaN when its source is kNone.
  double Value(int i) const;
  /// The standard deviations a white-residual, correct-model analysis gives (s²(JᵀJ)⁻¹); `std`
  /// is the cluster-robust one, never below these. NaN where not identifiable.
  std::array<double, 11> std_white{};
  // Grey-box: C_f, C_r, I_z with standard deviations and correlation.
  std::array<double, 3> physical{};
  std::array<double, 3> physical_std{};
  std::array<double, 3> physical_std_white{};
  std::array<std::array<double, 3>, 3> physical_correlation{};
  /// How `std` was obtained: clusters behind the robust uncertainty (fewer than 4: white), the
  /// input-noise replicates in it (0: δ's noise was negligible) and the estimated noise std of δ
  /// [rad] and of an excited ψ̇_des [rad/s] they used.
  int uncertainty_clusters = 0;
  int input_noise_replicates = 0;
  double delta_noise_std = 0.0;
  double psid_noise_std = 0.0;
  /// RMS of each output's residual after the weighting pass (measurement noise and model
  /// mismatch together): the weights of the final solve. NaN when nothing was estimated.
  std::array<double, 4> noise_std{};
  /// noise_std over each measurement's sample-to-sample noise: ≈ 1 when the residuals are
  /// white sensor noise, ≫ 1 when the model leaves structured error (warned above 3).
  std::array<double, 4> residual_to_noise{};
  ModelInputs inputs;  ///< how the logged inputs entered the model (for simulating it again)
  /// The brake lag (inputs.brake_lag_s) was estimated; its std [s] (NaN: fixed, not
  /// identifiable, or the model without lag was kept).
  bool brake_lag_estimated = false;
  double brake_lag_std = std::numeric_limits<double>::quiet_NaN();
  std::string brake_lag_note;  ///< why an estimated lag is 0 (the model without lag was kept)
  std::vector<LogFit> fits;
  double ahead_horizon_s = 1.0;  ///< of LogFit::ahead_fit_percent [s]
  double aic = 0.0;              ///< of the weighted least-squares fit
  /// How inputs.intersample was set, per input: "auto" (the AIC's choice), "option"
  /// (IdentifyOptions::intersample, the command line), "declared" (every estimation log declares
  /// it), "not excited" (the input is constant: the choice cannot matter) or "default" (F_bs
  /// held).
  std::array<std::string, kNumLogInputs> intersample_source{};
  /// The candidates the AIC compared (empty when nothing was chosen), in the order tried.
  std::vector<IntersampleCandidate> intersample_candidates;
  bool assumption2_holds = false;
  bool assumption2_confident = false;  ///< a24 − 3 std(a24) > 0
  double assumption2_margin = 0.0;
  /// The one verdict on Assumption 2 (a24 > 0) that the console, MODEL.json and the report give.
  enum class Verdict { kHolds, kNotEstablished, kFails };
  /// Holds: a24 more than 3 std above 0; fails: more than 3 std below; else not established
  /// (also when a24 has no std). The margin a23/a24 means something only when it is determined.
  Verdict assumption2_verdict = Verdict::kNotEstablished;
};
/// "holds", "not established", "fails".
const char* ToString(IdentifiedModel::Verdict verdict);

/// The solver's report: what happened, not what was estimated.
struct IdentifySummary {
  enum class Termination {
    kNotRun,
    kConverged,            ///< the final solve converged
    kNotConverged,         ///< the iteration limit stopped the final solve (see `message`)
    kFailed,               ///< the solver failed, or the estimate is not finite (`message`)
    kNothingIdentifiable,  ///< no input excited: nothing was estimated
  };
  Termination termination = Termination::kNotRun;
  std::string message;       ///< Ceres's message of the final solve
  std::string ceres_report;  ///< Ceres's BriefReport of the final solve and the weighting pass
  double final_cost = 0.0;
  int residuals = 0;
  int parameters = 0;
  bool covariance_rank_deficient = false;
  std::vector<std::string> warnings;
  double total_time_in_seconds = 0.0;

  std::string BriefReport() const;
};
const char* ToString(IdentifySummary::Termination termination);

/// Ceres's own log (glog): its warnings, such as the "Error in evaluating the ResidualBlock"
/// that a trial step into a region where the model is not finite gives and that the solver then
/// rejects, are shown only when `verbose`; its errors always. Process-wide; `bstune identify`
/// and `pipeline` set it from `--verbose`.
void SetSolverLog(bool verbose);

/// The logs as identification uses them: each checked (what Identify refuses, a ConfigError
/// naming the log, the line and the column) and split at its gaps (a step above 2.5 median
/// periods) into pieces, identified without continuity across them (VehicleLog::piece); what
/// was done is said in `warnings`. The intersample behaviour options.intersample sets replaces
/// each log's declaration; the amplitude check warns when more than 5 % of a log's samples are
/// beyond the tyres' linear range (|a_y| > 4 m/s², or with options.vehicle a slip angle > 3°),
/// and options.max_lateral_acceleration leaves the samples above it out (splitting the log
/// there, as at a gap). Identify() does this itself, or takes it done (PreparedLogs).
std::vector<VehicleLog> PrepareLogs(const std::vector<VehicleLog>& logs,
                                    const IdentifyOptions& options,
                                    std::vector<std::string>* warnings);

/// The estimation and validation logs as PrepareLogs makes them, with its warnings in that order:
/// what Identify works on, prepared once where a caller needs the pieces too (the fit plots).
struct PreparedLogs {
  std::vector<VehicleLog> logs, validation;
  std::vector<std::string> warnings;
};
PreparedLogs PrepareIdentificationLogs(const IdentifyOptions& options,
                                       const std::vector<VehicleLog>& logs,
                                       const std::vector<VehicleLog>& validation);

/// Identifies eq. (83) from the estimation logs; fit % also on the validation logs. Throws
/// ConfigError for unusable input (no logs, grey-box without a vehicle, logs too short, rows
/// slower than 1 m/s, values outside the schema's units, gaps, a log given twice). Unless
/// `summary->termination` is kConverged, nothing was estimated: every coefficient is NaN and
/// not identifiable (a solve that failed or did not converge never passes for an estimate).
void Identify(const IdentifyOptions& options, const std::vector<VehicleLog>& logs,
              const std::vector<VehicleLog>& validation, IdentifiedModel* model,
              IdentifySummary* summary);
/// The same from logs PrepareIdentificationLogs prepared with these options (its warnings first).
void Identify(const IdentifyOptions& options, const PreparedLogs& prepared, IdentifiedModel* model,
              IdentifySummary* summary);

/// Pure simulation of eq. (83) over a log from x0 (for fit % and plots), with the logged inputs
/// entering as `in` says; returns e₁ … e₄ per sample.
std::array<std::vector<double>, 4> SimulateLateralModel(const LateralCoefficients& c,
                                                        const VehicleLog& log,
                                                        std::array<double, 2> offsets,
                                                        const std::array<double, 4>& x0,
                                                        const ModelInputs& in = {});

/// The initial state (and, with `fit_offsets`, the e₂/e₄ offsets) that make the pure
/// simulation of `c` over `log` fit the measured e₁ … e₄ best (least squares, each output
/// scaled by its spread), as MATLAB's compare estimates the initial condition by default; the
/// first sample (and `offsets`) where that is not determined.
struct InitialFit {
  std::array<double, 4> x0{};
  std::array<double, 2> offsets{};
};
InitialFit FitInitialState(const LateralCoefficients& c, const VehicleLog& log,
                           std::array<double, 2> offsets, const ModelInputs& in = {},
                           bool fit_offsets = false);

/// NRMSE fit [%] of `simulated` against `measured` (100 = perfect, as MATLAB's compare).
double FitPercent(const std::vector<double>& measured, const std::vector<double>& simulated);
/// The k-step-ahead fit % per output over a log: from the measured state at every start (one
/// per `stride` samples), eq. (83) simulated for `horizon_s` and compared with the measurement
/// there (NRMSE over the starts).
std::array<double, 4> AheadFitPercent(const LateralCoefficients& c, const VehicleLog& log,
                                      std::array<double, 2> offsets, const ModelInputs& in,
                                      double horizon_s, size_t stride = 10);

}  // namespace bstune

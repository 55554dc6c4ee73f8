// Identification of eq. (83): exact recovery on noise-free logs of the linear model, grey-box
// across speeds, honest uncertainty and "not identifiable" reports.
#include "bstune/identify/identify.h"
#include "bstune/io/vehicle_io.h"

#include <gtest/gtest.h>

#include <ceres/ceres.h>

#include <cmath>
#include <cstdio>
#include <limits>

#include "bstune/sim/parallel.h"
#include "bstune/sim/rng.h"

#include "../src/identify/residuals.h"
#include "bstune/io/trace_io.h"
#include "test_support.h"

namespace bstune {
namespace {

using namespace bstune::testing;
using nlohmann::json;

// A log of the linear lateral model itself (the sedan's eq. (83) at `kmh`), noise-free, logged at
// the simulator's 1 kHz: δ and ψ̇_des are sums of sines, F_bs pseudo-random pulses (the logged
// command; with brake_lag_s > 0 the model sees it through that first-order lag).
VehicleLog LinearModelLog(double kmh, double duration_s, uint64_t seed, bool excite_psid = true,
                          bool excite_force = true, double period_s = 1e-3,
                          double brake_lag_s = 0.0) {
  json j;
  j["name"] = "linear_model_log";
  j["plant"] = {{"type", "lateral_error"},
                {"vehicle", Source("tuning/vehicles/c_class_sedan.json")},
                {"speed_kmh", kmh}};
  json delta = json::array({{{"type", "sin"}, {"amplitude", 0.01}, {"omega", 2.1}},
                            {{"type", "sin"}, {"amplitude", 0.006}, {"omega", 7.3}, {"phase", 1.0}},
                            {{"type", "sin"}, {"amplitude", 0.004}, {"omega", 0.9}}});
  json psid = excite_psid ? json::array({{{"type", "sin"}, {"amplitude", 0.02}, {"omega", 0.7}},
                                         {{"type", "sin"}, {"amplitude", 0.01}, {"omega", 3.1}}})
                          : json(0.0);
  j["w"] = {{{"name", "delta"}, {"signal", delta}}, {{"name", "psi_dot_des"}, {"signal", psid}}};
  j["controller"] = {{"type", "none"}};
  if (excite_force) {
    j["open_loop_input"] = {{{"type", "prbs"},
                             {"amplitude", 400.0},
                             {"start", brake_lag_s > 0.0 ? 0.5 : 0.0},  // from rest when it lags
                             {"end", duration_s},
                             {"min_dwell_s", 0.2},
                             {"max_dwell_s", 0.8},
                             {"seed", seed}}};
  }
  j["timing"] = {
      {"duration_s", duration_s}, {"controller_period_s", period_s}, {"plant_substeps", 10}};
  if (brake_lag_s > 0.0) j["actuator"] = {{"lag_s", brake_lag_s}};
  const SimRun run = Simulate(FromJson(j));
  EXPECT_EQ(run.result.status, RunStatus::kCompleted);
  VehicleLog log;
  log.path = "linear_" + std::to_string(static_cast<int>(kmh)) + "kph";
  log.t = run.Col("t");
  log.delta = run.Col("delta");
  log.psi_dot_des = run.Col("psi_dot_des");
  log.F_bs = run.Col("u");
  for (int i = 0; i < 4; ++i) log.e[i] = run.Col("x" + std::to_string(i + 1));
  log.vx.assign(log.t.size(), kmh / 3.6);
  return log;
}

VehicleParams Sedan() { return LoadVehicle(Source("tuning/vehicles/c_class_sedan.json")); }

TEST(Identify, FreeModeRecoversTheLinearModelExactly) {
  const VehicleLog log = LinearModelLog(80, 20, 3);
  IdentifyOptions o;
  o.mode = IdentifyMode::kFree;
  o.estimate_offsets = false;
  const Identification m = RunIdentification({log}, {}, o);
  const auto truth = LateralErrorCoefficients(Sedan(), 80 / 3.6).Values();
  const auto got = m.coefficients.Values();
  for (int i = 0; i < 11; ++i) {
    EXPECT_NEAR(got[i], truth[i], 1e-6 * std::abs(truth[i]))
        << LateralCoefficients::kNames[i] << "\n"
        << m.summary.ceres_report;
    EXPECT_TRUE(m.identifiable[i]);
  }
  EXPECT_GT(m.fits[0].mean_fit_percent, 99.9);
  for (double f : m.fits[0].ahead_fit_percent) EXPECT_GT(f, 99.9);
  EXPECT_TRUE(m.assumption2_holds);
  EXPECT_TRUE(m.assumption2_confident);
  EXPECT_EQ(m.assumption2_verdict, IdentifiedModel::Verdict::kHolds);
}

// A model right on the horizon a controller acts on can drift over a whole log: a pure
// simulation of a log whose e1 wanders (a slow lateral drift the model does not have) fits
// below 50 %, and the warning says so with the 1 s-ahead fit beside it.
TEST(Identify, APureSimulationFitBelowFiftyPercentIsSaidWithTheAheadFit) {
  VehicleLog log = LinearModelLog(80, 20, 3, true, true, 1e-2);
  Rng rng(4);
  double walk = 0.0;  // a slow drift the model does not have: a random walk of some 30 m
  for (size_t k = 0; k < log.size(); ++k) log.e[0][k] += (walk += 0.6 * rng.Normal());
  IdentifyOptions o;
  o.estimate_offsets = false;
  o.input_noise_replicates = 0;
  const Identification m = RunIdentification({log}, {}, o);
  ASSERT_EQ(m.summary.termination, IdentifySummary::Termination::kConverged);
  ASSERT_LT(m.fits[0].fit_percent[0], 50.0)
      << "the drift did not lower the fit: the test shows nothing";
  EXPECT_GT(m.fits[0].ahead_fit_percent[0], m.fits[0].fit_percent[0]);
  bool said = false;
  for (const std::string& w : m.summary.warnings) {
    said = said || (w.find("linear_80kph (estimation): pure-simulation fit below 50 % (e1") !=
                        std::string::npos &&
                    w.find("1 s-ahead fit: e1") != std::string::npos);
  }
  EXPECT_TRUE(said);
}

// The brake lag estimated with the coefficients: recovered exactly from noise-free logs of the
// linear model whose brakes lag by 0.15 s (from the default initial guess of 0.1 s), and a lag
// of 0 is recovered as the model without lag (the RK4 model with a vanishing lag is not it).
TEST(Identify, EstimatesTheBrakeLagWithTheCoefficients) {
  const auto truth = LateralErrorCoefficients(Sedan(), 80 / 3.6).Values();
  for (const double lag : {0.15, 0.0}) {
    const VehicleLog log = LinearModelLog(80, 20, 3, true, true, 1e-3, lag);
    IdentifyOptions o;
    o.estimate_offsets = false;
    o.estimate_brake_lag = true;
    const Identification m = RunIdentification({log}, {}, o);
    const auto got = m.coefficients.Values();
    for (int i = 0; i < 11; ++i) {
      EXPECT_NEAR(got[i], truth[i], 1e-6 * std::abs(truth[i]))
          << "lag " << lag << ": " << LateralCoefficients::kNames[i] << "\n"
          << m.summary.ceres_report;
    }
    EXPECT_NEAR(m.inputs.brake_lag_s, lag, 1e-6 * std::max(lag, 0.01)) << m.summary.ceres_report;
    if (lag > 0.0) {
      EXPECT_TRUE(m.brake_lag_estimated);
      EXPECT_GT(m.brake_lag_std, 0.0);
      EXPECT_LT(m.brake_lag_std, 1e-3 * lag);
    } else {
      EXPECT_FALSE(m.brake_lag_estimated);
      EXPECT_NE(m.brake_lag_note.find("without lag"), std::string::npos);
    }
    EXPECT_GT(m.fits[0].mean_fit_percent, 99.9);
  }
}

// A wrong fixed lag biases the estimate (I_z by ~14 % on the truth-vehicle logs for 0.08 s);
// an unexcited F_bs leaves the lag fixed, not "estimated".
TEST(Identify, BrakeLagIsOnlyEstimatedWhenTheBrakesAreExcited) {
  const VehicleLog log = LinearModelLog(80, 10, 3, true, false, 0.01);
  IdentifyOptions o;
  o.estimate_brake_lag = true;
  o.brake_lag_s = 0.08;
  const Identification m = RunIdentification({log}, {}, o);
  EXPECT_FALSE(m.brake_lag_estimated);
  EXPECT_EQ(m.inputs.brake_lag_s, 0.08);
  EXPECT_FALSE(m.identifiable[10]);  // b_F4
}

TEST(Identify, GreyBoxAcrossSpeedsRecoversThePhysicalParameters) {
  const VehicleLog slow = LinearModelLog(60, 15, 4), fast = LinearModelLog(120, 15, 5);
  IdentifyOptions o;
  o.mode = IdentifyMode::kGreyBox;
  o.vehicle = Sedan();
  o.estimate_offsets = false;
  const Identification m = RunIdentification({slow, fast}, {}, o);
  const VehicleParams v = Sedan();
  EXPECT_NEAR(m.physical[0], v.Cf, 1e-6 * v.Cf) << m.summary.ceres_report;
  EXPECT_NEAR(m.physical[1], v.Cr, 1e-6 * v.Cr);
  EXPECT_NEAR(m.physical[2], v.Iz, 1e-6 * v.Iz);
  EXPECT_NEAR(m.vx, 90 / 3.6, 1e-9);
}

// Noisy truth-vehicle logs (the shipped identification drives, through the camera and inertial
// sensors), grey-box from 60 and 120 km/h as the pipeline does (brake lag estimated too): C_f,
// C_r, I_z and every coefficient at the unseen 80 km/h within 5 % of the truth plant's eq. (83),
// the truth plant's 80 ms brake lag within 2 std and 10 %, and the fit on the 80 km/h log ≥ 90 %
// (mean over e₁ … e₄).
TEST(Identify, GreyBoxOnNoisyTruthVehicleLogsIsWithinFivePercent) {
  const VehicleLog slow = TruthVehicleLog("ident_60kph"), fast = TruthVehicleLog("ident_120kph");
  const VehicleLog validation = TruthVehicleLog("ident_80kph");
  IdentifyOptions o;
  o.mode = IdentifyMode::kGreyBox;
  o.vehicle = Sedan();
  o.estimate_brake_lag = true;  // from the default guess, not the vehicle's
  const Identification id = RunIdentification({slow, fast}, {validation}, o);
  const VehicleParams v = Sedan();
  ASSERT_TRUE(id.brake_lag_estimated);
  EXPECT_NEAR(id.inputs.brake_lag_s, v.brake_lag_s, 2.0 * id.brake_lag_std);
  EXPECT_NEAR(id.inputs.brake_lag_s, v.brake_lag_s, 0.1 * v.brake_lag_s);
  EXPECT_NEAR(id.physical[0], v.Cf, 0.05 * v.Cf);
  EXPECT_NEAR(id.physical[1], v.Cr, 0.05 * v.Cr);
  EXPECT_NEAR(id.physical[2], v.Iz, 0.05 * v.Iz);
  VehicleParams identified = v;
  identified.Cf = id.physical[0];
  identified.Cr = id.physical[1];
  identified.Iz = id.physical[2];
  const double vx = validation.MeanSpeed();
  const auto truth = LateralErrorCoefficients(v, vx).Values();
  const auto got = LateralErrorCoefficients(identified, vx).Values();
  for (int i = 0; i < 11; ++i) {
    EXPECT_NEAR(got[i], truth[i], 0.05 * std::abs(truth[i])) << LateralCoefficients::kNames[i];
  }
  EXPECT_TRUE(id.assumption2_holds);
  ASSERT_EQ(id.fits.size(), 3u);
  EXPECT_TRUE(id.fits[2].validation);
  EXPECT_GE(id.fits[2].mean_fit_percent, 90.0);
}

// Free mode on the noisy 80 km/h truth-vehicle log: the e₂ row is weakly determined there (the
// lane observer's e₂), but the stated (robust) std says so — every coefficient within 2.5 std of
// the truth plant's eq. (83), every coefficient identified to better than 5 % within 5 % — and
// a24's sign is reported as not established rather than as an oversteering car.
TEST(Identify, FreeModeOnANoisyTruthVehicleLogStatesItsUncertainty) {
  const VehicleLog log = TruthVehicleLog("ident_80kph");
  IdentifyOptions o;
  o.vehicle = Sedan();
  o.brake_lag_s = o.vehicle->brake_lag_s;
  const Identification id = RunIdentification({log}, {}, o);
  const auto truth = LateralErrorCoefficients(Sedan(), id.vx).Values();
  const auto got = id.coefficients.Values();
  for (int i = 0; i < 11; ++i) {
    if (!id.identifiable[i]) continue;  // b_w2, b_w4 on the straight road
    const double err = std::abs(got[i] - truth[i]);
    EXPECT_LT(err, 2.5 * id.std[i]) << LateralCoefficients::kNames[i];
    if (id.std[i] < 0.05 * std::abs(got[i])) {
      EXPECT_LT(err, 0.05 * std::abs(truth[i])) << LateralCoefficients::kNames[i];
    }
  }
  EXPECT_FALSE(id.identifiable[8]);
  EXPECT_FALSE(id.identifiable[9]);
  bool not_established = false, oversteer = false;
  for (const std::string& w : id.summary.warnings) {
    not_established = not_established || w.find("not established") != std::string::npos;
    oversteer = oversteer || w.find("oversteer") != std::string::npos;
  }
  EXPECT_FALSE(oversteer);
  if (!id.assumption2_holds) {
    EXPECT_TRUE(not_established);
  }
}

// Adds measurement noise to e₁ … e₄: white, or first-order coloured with correlation time tau_s.
void AddNoise(VehicleLog* log, uint64_t seed, double tau_s) {
  const std::array<double, 4> sd = {0.01, 0.005, 5e-4, 1e-3};
  Rng rng(seed);
  const double dt = log->t[1] - log->t[0];
  const double rho = tau_s > 0 ? std::exp(-dt / tau_s) : 0.0;
  std::array<double, 4> n{};
  for (size_t k = 0; k < log->size(); ++k) {
    for (int i = 0; i < 4; ++i) {
      n[i] = rho * n[i] + std::sqrt(1 - rho * rho) * sd[i] * rng.Normal();
      log->e[i][k] += n[i];
    }
  }
}

// Mean squared z-score, (error / std)², over a set of identified coefficients.
struct MeanSquaredZ {
  double sum = 0.0;
  int n = 0;
  void Add(double got, double truth, double std) {
    sum += (got - truth) * (got - truth) / (std * std);
    ++n;
  }
  double Mean() const { return sum / n; }
};

double Spread(const std::vector<double>& u) {
  double m = 0, q = 0;
  for (double v : u) m += v, q += v * v;
  m /= u.size();
  return std::sqrt(q / u.size() - m * m);
}

// The fast covariance path (Schur complement of JᵀJ) is the white-residual covariance that
// ceres::Covariance computes; also with the brake lag estimated (its row and column marginalised
// out of the coefficients' covariance).
TEST(Identify, WhiteCovarianceMatchesCeresCovariance) {
  VehicleLog log = LinearModelLog(80, 20, 8, true, true, 0.01, 0.12);
  AddNoise(&log, 8, 0.0);
  for (const IdentifyMode mode : {IdentifyMode::kFree, IdentifyMode::kGreyBox}) {
    for (const bool estimate_lag : {false, true}) {
      IdentifyOptions o;
      o.mode = mode;
      o.vehicle = Sedan();
      o.brake_lag_s = 0.12;
      o.estimate_brake_lag = estimate_lag;
      const Identification fast = RunIdentification({log}, {}, o);
      EXPECT_EQ(fast.brake_lag_estimated, estimate_lag);
      o.ceres_covariance = true;
      const Identification ref = RunIdentification({log}, {}, o);
      for (int i = 0; i < 11; ++i) {
        ASSERT_TRUE(fast.identifiable[i]) << LateralCoefficients::kNames[i];
        EXPECT_GT(fast.std_white[i], 0.0);
        EXPECT_NEAR(fast.std_white[i], ref.std_white[i], 1e-6 * ref.std_white[i])
            << LateralCoefficients::kNames[i];
        EXPECT_GE(fast.std[i], fast.std_white[i] * (1 - 1e-12));
      }
    }
  }
}

// Coloured measurement noise (correlation time 0.3 s) breaks the white-residual covariance; the
// cluster-robust std still describes the error. Over 20 logs (30 s, 100 Hz) and 11 coefficients
// the mean squared z-score (error over stated std; 1 is ideal) is 1.8 for the robust std and 19
// for the white one.
TEST(IdentifyStatistics, RobustStdCoversColouredNoise) {
  const auto truth = LateralErrorCoefficients(Sedan(), 80 / 3.6).Values();
  MeanSquaredZ robust, white;
  for (uint64_t seed = 11; seed <= 30; ++seed) {
    VehicleLog log = LinearModelLog(80, 30, seed, true, true, 0.01);
    AddNoise(&log, seed, 0.3);
    const Identification m = RunIdentification({log}, {}, IdentifyOptions{});
    const auto got = m.coefficients.Values();
    for (int i = 0; i < 11; ++i) {
      ASSERT_TRUE(m.identifiable[i]);
      robust.Add(got[i], truth[i], m.std[i]);
      white.Add(got[i], truth[i], m.std_white[i]);
    }
  }
  const double z2_robust = robust.Mean(), z2_white = white.Mean();
  std::printf("mean squared z-score: robust %.2f, white %.2f\n", z2_robust, z2_white);
  EXPECT_LT(z2_robust, 2.5);
  EXPECT_GT(z2_white, 5.0 * z2_robust);
}

// Noise on an input (δ, 4 % of its spread, white) moves the estimate through the model itself;
// the solves repeated with a second realisation of that noise widen the stated std to cover it.
// Over 6 logs of the linear model (20 s, 100 Hz) the mean squared z-score is 0.7 with the
// (16) replicates and 3.4 without them. The δ noise level is estimated to 10 %.
TEST(IdentifyStatistics, InputNoiseReplicatesCoverSteeringSensorNoise) {
  const auto truth = LateralErrorCoefficients(Sedan(), 80 / 3.6).Values();
  MeanSquaredZ with_replicates, without_replicates;
  for (uint64_t seed = 41; seed <= 46; ++seed) {
    VehicleLog log = LinearModelLog(80, 20, seed, true, true, 0.01);
    AddNoise(&log, seed, 0.0);
    const double sd = 0.04 * Spread(log.delta);
    Rng rng(seed + 1000);
    for (double& d : log.delta) d += sd * rng.Normal();
    IdentifyOptions o;
    const Identification with = RunIdentification({log}, {}, o);
    o.input_noise_replicates = 0;
    const Identification without = RunIdentification({log}, {}, o);
    ASSERT_EQ(with.input_noise_replicates, 16);
    EXPECT_EQ(without.input_noise_replicates, 0);
    EXPECT_NEAR(with.delta_noise_std, sd, 0.1 * sd);
    const auto got = with.coefficients.Values();
    for (int i = 0; i < 11; ++i) {
      if (!with.identifiable[i]) continue;
      EXPECT_GE(with.std[i], without.std[i]);
      with_replicates.Add(got[i], truth[i], with.std[i]);
      without_replicates.Add(got[i], truth[i], without.std[i]);
    }
  }
  const double z2_with = with_replicates.Mean(), z2_without = without_replicates.Mean();
  std::printf("mean squared z-score with input-noise replicates %.2f, without %.2f\n", z2_with,
              z2_without);
  EXPECT_LT(z2_with, 1.5);
  EXPECT_GT(z2_without, 2.5 * z2_with);
}

// Fit % starts the pure simulation from the least-squares initial state and, for a validation
// log, its own offsets: both are recovered exactly from a log of the model itself.
// A residual that is not finite beyond x = 2: Levenberg-Marquardt's first trial steps land there,
// Ceres rejects them, and says so on its log.
struct WallResidual {
  template <class T>
  bool operator()(const T* x, T* r) const {
    r[0] = x[0] < T(2.0) ? T(10.0) * (x[0] - T(5.0)) : T(std::numeric_limits<double>::infinity());
    return true;
  }
};

std::string SolveAgainstTheWall() {
  double x = 0.0;
  ceres::Problem problem;
  problem.AddResidualBlock(new ceres::AutoDiffCostFunction<WallResidual, 1, 1>(new WallResidual),
                           nullptr, &x);
  ceres::Solver::Options options;
  options.max_num_iterations = 20;
  ceres::Solver::Summary summary;
  ::testing::internal::CaptureStderr();
  ceres::Solve(options, &problem, &summary);
  return ::testing::internal::GetCapturedStderr();
}

TEST(Identify, CeresWarningsReachStderrOnlyWhenVerbose) {
  SetSolverLog(true);
  EXPECT_NE(SolveAgainstTheWall().find("Error in evaluating the ResidualBlock"), std::string::npos)
      << "the solver did not hit the wall: this test shows nothing";
  SetSolverLog(false);
  const std::string quiet = SolveAgainstTheWall();
  EXPECT_EQ(quiet.find("Error in evaluating"), std::string::npos) << quiet;
}

// A trial point whose model diverges (a22 = +500 1/s) gives large finite residuals, never inf or
// NaN: nothing for Ceres to report as an evaluation error, and the step is rejected as any worse
// one.
TEST(Identify, ADivergingSegmentHasFiniteResiduals) {
  using namespace identify_internal;
  const VehicleLog log = LinearModelLog(80, 4, 3, true, true, 0.01);
  const Prepared p = Prepare(log, ModelInputs{});
  const std::array<double, 4> inv_sigma = {1.0, 1.0, 1.0, 1.0};
  SegmentSpec s{&p, 0, log.size() - 1, false, IdentifyMode::kFree, nullptr, &inv_sigma, 100.0, 0.0};
  auto theta = LateralErrorCoefficients(Sedan(), 80 / 3.6).Values();
  const double x0[4] = {0.1, 0.0, 0.0, 0.0}, off[2] = {0.0, 0.0};
  std::vector<double> r(static_cast<size_t>(NumResiduals(s)));
  SegmentResiduals<double>(s, theta.data(), x0, off, nullptr, r.data());
  for (double v : r) ASSERT_LT(std::abs(v), 10.0);  // the model itself: small residuals
  theta[kA22] = 500.0;
  SegmentResiduals<double>(s, theta.data(), x0, off, nullptr, r.data());
  for (double v : r) ASSERT_TRUE(std::isfinite(v));
  EXPECT_EQ(r.back(), kDivergedState);
  s.has_next = true;
  s.k1 = log.size() - 2;
  r.assign(static_cast<size_t>(NumResiduals(s)), 0.0);
  SegmentResiduals<double>(s, theta.data(), x0, off, nullptr, r.data());
  for (double v : r) ASSERT_TRUE(std::isfinite(v));
}

TEST(Identify, FitInitialStateRecoversTheStartAndOffsets) {
  VehicleLog log = LinearModelLog(80, 10, 9, true, true, 0.01);
  const LateralCoefficients c = LateralErrorCoefficients(Sedan(), 80 / 3.6);
  const std::array<double, 4> x0 = {0.3, -0.1, 0.02, 0.01};
  const std::array<double, 2> off = {0.05, -0.02};
  ModelInputs in;
  in.brake_lag_s = 0.08;
  const auto sim = SimulateLateralModel(c, log, off, x0, in);
  for (int i = 0; i < 4; ++i) log.e[i] = sim[i];
  const InitialFit f = FitInitialState(c, log, {0.0, 0.0}, in, true);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(f.x0[i], x0[i], 1e-8) << i;
  EXPECT_NEAR(f.offsets[0], off[0], 1e-8);
  EXPECT_NEAR(f.offsets[1], off[1], 1e-8);
  const InitialFit g = FitInitialState(c, log, off, in, false);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(g.x0[i], x0[i], 1e-8) << i;
  EXPECT_EQ(g.offsets, off);
}

TEST(Identify, StraightRoadLeavesBw2Bw4Unidentifiable) {
  const VehicleLog log = LinearModelLog(80, 15, 6, /*excite_psid=*/false);
  IdentifyOptions o;
  o.estimate_offsets = false;
  const Identification m = RunIdentification({log}, {}, o);
  EXPECT_FALSE(m.identifiable[8]);
  EXPECT_FALSE(m.identifiable[9]);
  EXPECT_TRUE(std::isnan(m.std[8]));
  EXPECT_TRUE(m.identifiable[0]);
  bool warned = false;
  for (const std::string& w : m.summary.warnings)
    warned = warned || w.find("b_w2") != std::string::npos;
  EXPECT_TRUE(warned);
  // Never a number that was not identified: without a vehicle no value, with one the vehicle's.
  EXPECT_EQ(m.source[8], CoefficientSource::kNone);
  EXPECT_EQ(m.source[9], CoefficientSource::kNone);
  EXPECT_TRUE(std::isnan(m.Value(8)));
  EXPECT_TRUE(std::isnan(m.Value(9)));
  EXPECT_EQ(m.source[0], CoefficientSource::kEstimated);
  EXPECT_TRUE(std::isfinite(m.Value(0)));
  o.vehicle = Sedan();
  const Identification v = RunIdentification({log}, {}, o);
  EXPECT_EQ(v.source[8], CoefficientSource::kVehicle);
  const auto truth = LateralErrorCoefficients(*o.vehicle, v.vx).Values();
  EXPECT_NEAR(v.Value(8), truth[8], 1e-9 * std::abs(truth[8]));
  EXPECT_NEAR(v.Value(9), truth[9], 1e-9 * std::abs(truth[9]));
}

TEST(Identify, ConstantInputsAreReportedNotIdentifiable) {
  VehicleLog log = LinearModelLog(80, 5, 7);
  std::fill(log.delta.begin(), log.delta.end(), 0.0);
  std::fill(log.psi_dot_des.begin(), log.psi_dot_des.end(), 0.0);
  std::fill(log.F_bs.begin(), log.F_bs.end(), 0.0);
  const Identification m = RunIdentification({log}, {}, IdentifyOptions{});
  for (int i = 0; i < 11; ++i) EXPECT_FALSE(m.identifiable[i]);
  ASSERT_FALSE(m.summary.warnings.empty());
  EXPECT_NE(m.summary.warnings[0].find("not identifiable"), std::string::npos);
}

TEST(Identify, OptionsAreValidated) {
  IdentifyOptions o;
  o.mode = IdentifyMode::kGreyBox;
  std::string error;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("--vehicle"), std::string::npos);
  EXPECT_THROW(RunIdentification({}, {}, IdentifyOptions{}), ConfigError);
  // Ceres never sees an invalid thread count; the replicates are bounded.
  for (int threads : {-1, kMaxThreads + 1}) {
    IdentifyOptions t;
    t.num_threads = threads;
    EXPECT_FALSE(t.IsValid(&error)) << threads;
    EXPECT_NE(error.find("--threads"), std::string::npos);
  }
  IdentifyOptions r;
  r.input_noise_replicates = 100000;
  EXPECT_FALSE(r.IsValid(&error));
  EXPECT_NE(error.find("--input-noise-replicates: must be in [0, 1000]"), std::string::npos);
  IdentifyOptions seg;
  seg.segment_s = 1e300;
  EXPECT_FALSE(seg.IsValid(&error));
}

// The message of the ConfigError that identifying `log` throws ("" if none).
std::string LogError(const VehicleLog& log, const std::vector<VehicleLog>& more = {}) {
  std::vector<VehicleLog> logs = {log};
  logs.insert(logs.end(), more.begin(), more.end());
  try {
    RunIdentification(logs, {}, IdentifyOptions{});
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(Identify, RefusesLogsItCannotUseNamingTheLineAndColumn) {
  VehicleLog base = LinearModelLog(80, 5, 7);
  base.line.resize(base.size());
  for (size_t k = 0; k < base.size(); ++k) base.line[k] = k + 3;  // a header and a comment
  {
    // Rows at standstill: eq. (83) divides by v_x.
    VehicleLog l = base;
    for (size_t k = 100; k < 106; ++k) l.vx[k] = 0.0;
    const std::string e = LogError(l);
    EXPECT_NE(e.find("linear_80kph:103: column 'vx': 0 is outside [1, 100] (6 of 5001 rows)"),
              std::string::npos)
        << e;
  }
  {
    VehicleLog l = base;  // all negative: a reversed sign convention
    for (double& v : l.vx) v = -v;
    EXPECT_NE(LogError(l).find("column 'vx'"), std::string::npos);
  }
  {
    VehicleLog l = base;
    l.delta[2000] = 1e300;
    const std::string e = LogError(l);
    EXPECT_NE(e.find("linear_80kph:2003: column 'delta': 1e+300 is outside [-1, 1]"),
              std::string::npos)
        << e;
  }
  {
    VehicleLog l = base;  // time in ms (of a 100 Hz log)
    for (double& t : l.t) t *= 1e4;
    const std::string e = LogError(l);
    EXPECT_NE(e.find("linear_80kph: column 't': median sample period 10 s: time must be in "
                     "seconds (is it in ms?)"),
              std::string::npos)
        << e;
  }
  {
    VehicleLog l = base;  // a gap with fewer than 10 samples on either side: nothing to identify
    l.t.resize(15);
    l.vx.resize(15), l.delta.resize(15), l.psi_dot_des.resize(15), l.F_bs.resize(15);
    for (auto& e : l.e) e.resize(15);
    l.line.resize(std::min<size_t>(l.line.size(), 15));
    for (size_t k = 8; k < l.size(); ++k) l.t[k] += 10.0;
    const std::string e = LogError(l);
    EXPECT_NE(e.find("linear_80kph: column 't': no piece between its gaps has 10 samples"),
              std::string::npos)
        << e;
  }
  // The same log twice would shrink the std as if it were independent data.
  VehicleLog twice = base;
  twice.path = "copy.csv";
  const std::string e = LogError(base, {twice});
  EXPECT_NE(e.find("copy.csv: the same data as estimation log linear_80kph"), std::string::npos)
      << e;
}

// Rows of `fine` (a 10 kHz log) at 100 Hz: every 100th, moved by up to ±`jitter_rows` rows
// (±0.1 ms each) at random, without the rows in `dropouts` ([from, to) of the 100 Hz rows).
VehicleLog Subsample(const VehicleLog& fine, int jitter_rows,
                     const std::vector<std::pair<size_t, size_t>>& dropouts, uint64_t seed) {
  Rng rng(seed);
  VehicleLog out;
  out.path = fine.path;
  for (size_t k = 0; 100 * k + 100 < fine.size(); ++k) {
    bool dropped = false;
    for (const auto& [a, b] : dropouts) dropped = dropped || (k >= a && k < b);
    if (dropped) continue;
    const long shift =
        jitter_rows > 0 && k > 0
            ? static_cast<long>(std::floor(rng.Uniform() * (2 * jitter_rows + 1))) - jitter_rows
            : 0;
    const size_t r = static_cast<size_t>(static_cast<long>(100 * k) + shift);
    out.t.push_back(fine.t[r]);
    out.vx.push_back(fine.vx[r]);
    out.delta.push_back(fine.delta[r]);
    out.psi_dot_des.push_back(fine.psi_dot_des[r]);
    out.F_bs.push_back(fine.F_bs[r]);
    for (size_t i = 0; i < 4; ++i) out.e[i].push_back(fine.e[i][r]);
  }
  return out;
}

// A log as a data logger gives it: 3 % jitter on the sample times and two dropouts. The gaps
// split it into three pieces, the jitter is integrated step by step, and the model is the one
// the evenly sampled log gives.
TEST(Identify, JitterAndDropoutsGiveTheModelOfTheEvenLog) {
  const VehicleLog fine = LinearModelLog(80, 20, 5, true, false, 1e-4);
  const VehicleLog even = Subsample(fine, 0, {}, 1);
  const VehicleLog rough = Subsample(fine, 3, {{600, 650}, {1300, 1340}}, 2);
  IdentifyOptions o;
  o.estimate_offsets = false;
  o.input_noise_replicates = 0;
  const Identification a = RunIdentification({even}, {}, o);
  const Identification b = RunIdentification({rough}, {}, o);
  ASSERT_EQ(b.summary.termination, IdentifySummary::Termination::kConverged);
  bool split = false, irregular = false;
  for (const std::string& w : b.summary.warnings) {
    split = split || w.find("2 gap(s)") != std::string::npos;
    irregular = irregular || w.find("irregular sampling") != std::string::npos;
  }
  EXPECT_TRUE(split);
  EXPECT_TRUE(irregular);
  ASSERT_EQ(b.fits.size(), 3u);
  EXPECT_NE(b.fits[1].path.find("(piece 2 of 3)"), std::string::npos) << b.fits[1].path;
  const auto truth = LateralErrorCoefficients(Sedan(), 80 / 3.6).Values();
  const auto va = a.coefficients.Values(), vb = b.coefficients.Values();
  // A dropout the reader marked (empty or NaN cells) breaks the log as a gap does.
  VehicleLog broken = even;
  broken.breaks = {1000};
  broken.dropout_rows = 3;
  const Identification c = RunIdentification({broken}, {}, o);
  EXPECT_EQ(c.fits.size(), 2u);
  bool said = false;
  for (const std::string& w : c.summary.warnings) {
    said = said || w.find("rows with empty or NaN cells left out") != std::string::npos;
  }
  EXPECT_TRUE(said);
  // Measured: the even log within 6e-6 of the truth, the rough one within 6e-5.
  for (int i = 0; i < 10; ++i) {  // b_F4: no braking in this log
    EXPECT_NEAR(vb[i], va[i], 2e-4 * std::abs(va[i])) << LateralCoefficients::kNames[i];
    EXPECT_NEAR(vb[i], truth[i], 2e-4 * std::abs(truth[i])) << LateralCoefficients::kNames[i];
  }
}

TEST(Identify, IrregularSamplingIsAWarning) {
  VehicleLog l = LinearModelLog(80, 5, 7);
  for (size_t k = 1; k + 1 < l.size(); k += 2) l.t[k] += 2e-5;  // 2 % jitter on every other
  const Identification m = RunIdentification({l}, {}, IdentifyOptions{});
  bool warned = false;
  for (const std::string& w : m.summary.warnings) {
    warned = warned || w.find("linear_80kph: irregular sampling") != std::string::npos;
  }
  EXPECT_TRUE(warned);
}

TEST(Identify, ASolveThatDidNotConvergeEstimatesNothing) {
  const VehicleLog log = LinearModelLog(80, 5, 7);
  IdentifyOptions o;
  o.max_iterations = 1;
  const Identification m = RunIdentification({log}, {}, o);
  EXPECT_EQ(m.summary.termination, IdentifySummary::Termination::kNotConverged);
  EXPECT_NE(m.summary.message.find("did not converge in 1 iterations"), std::string::npos)
      << m.summary.message;
  for (int i = 0; i < LateralCoefficients::kCount; ++i) {
    EXPECT_FALSE(m.identifiable[i]);
    EXPECT_TRUE(std::isnan(m.coefficients.Values()[i]));  // never the initial guess
  }
}

}  // namespace
}  // namespace bstune

// Identification on logs the project did not make (tests/foreign_vehicle.h): another car, other
// coordinates, another integrator, inputs held as a by-wire system holds them. The intersample
// behaviour (declared, forced or chosen by AIC), a user's own CSV, and the amplitude check.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <sstream>

#include "bstune/identify/identify.h"
#include "bstune/io/log_io.h"
#include "foreign_vehicle.h"
#include "test_support.h"

namespace bstune {
namespace {

using namespace bstune::testing;

// The largest relative error of the excited coefficients (straight road: not b_w2, b_w4).
double WorstRelativeError(const IdentifiedModel& m, const LateralCoefficients& truth) {
  const auto got = m.coefficients.Values(), want = truth.Values();
  double worst = 0.0;
  for (int i : kStraightRoadCoefficients) worst = std::max(worst, std::abs(got[i] / want[i] - 1.0));
  return worst;
}

IdentifyOptions Free() {
  IdentifyOptions o;
  o.input_noise_replicates = 0;
  return o;
}

bool Warned(const IdentifySummary& s, const std::string& what) {
  for (const std::string& w : s.warnings) {
    if (w.find(what) != std::string::npos) return true;
  }
  return false;
}

const double kVx = 80 / 3.6;

// Held inputs, nothing declared: auto tries zoh, foh and cubic for δ and keeps zoh, whose model
// is exact; cubic forced gives the bias the issue measured, at a far higher AIC.
TEST(IdentifyForeign, HeldInputsAreIdentifiedExactlyByAutoAndZoh) {
  ForeignLogOptions lo;
  lo.rate_hz = 500;  // RK4 between the samples is exact to 1e-7 here
  lo.duration_s = 12;
  const VehicleLog log = ForeignLog(ForeignCar{}, lo);
  const LateralCoefficients truth = ForeignTruth(ForeignCar{}, kVx);

  const Identification automatic = RunIdentification({log}, {}, Free());
  ASSERT_EQ(automatic.summary.termination, IdentifySummary::Termination::kConverged);
  EXPECT_EQ(automatic.inputs.intersample[0], Intersample::kZoh);
  EXPECT_EQ(automatic.intersample_source[0], "auto");
  EXPECT_EQ(automatic.intersample_source[2], "default");
  ASSERT_EQ(automatic.intersample_candidates.size(), 3u);  // cubic (the start), zoh, foh
  double aic_cubic = 0, aic_zoh = 0;
  for (const IntersampleCandidate& c : automatic.intersample_candidates) {
    if (c.intersample[0] == Intersample::kCubic) aic_cubic = c.aic;
    if (c.intersample[0] == Intersample::kZoh) aic_zoh = c.aic;
  }
  EXPECT_LT(aic_zoh, aic_cubic - 1000.0);
  EXPECT_LT(WorstRelativeError(automatic, truth), 1e-6);

  IdentifyOptions zoh = Free();
  zoh.intersample[0] = Intersample::kZoh;
  const Identification held = RunIdentification({log}, {}, zoh);
  EXPECT_EQ(held.intersample_source[0], "option");
  EXPECT_TRUE(held.intersample_candidates.empty());
  EXPECT_LT(WorstRelativeError(held, truth), 1e-6);

  IdentifyOptions cubic = Free();
  cubic.intersample[0] = Intersample::kCubic;
  const Identification smooth = RunIdentification({log}, {}, cubic);
  const double bias = WorstRelativeError(smooth, truth);
  std::printf("worst excited coefficient: auto %.2g, zoh %.2g, cubic forced %.2g\n",
              WorstRelativeError(automatic, truth), WorstRelativeError(held, truth), bias);
  EXPECT_GT(bias, 0.01);

  // A log's declaration is used as it is (no choice), and the command line beats it.
  VehicleLog declared = log;
  declared.intersample[0] = Intersample::kZoh;
  const Identification d = RunIdentification({declared}, {}, Free());
  EXPECT_EQ(d.intersample_source[0], "declared");
  EXPECT_TRUE(d.intersample_candidates.empty());
  EXPECT_LT(WorstRelativeError(d, truth), 1e-6);
  const Identification beaten = RunIdentification({declared}, {}, cubic);
  EXPECT_EQ(beaten.inputs.intersample[0], Intersample::kCubic);
  EXPECT_GT(WorstRelativeError(beaten, truth), 0.01);
}

// Steering continuous in time (a driver's hands): auto keeps cubic.
TEST(IdentifyForeign, ContinuousSteeringIsIdentifiedWithCubic) {
  ForeignLogOptions lo;
  lo.rate_hz = 200;
  lo.duration_s = 20;
  lo.delta_held = false;
  const VehicleLog log = ForeignLog(ForeignCar{}, lo);
  const Identification m = RunIdentification({log}, {}, Free());
  ASSERT_EQ(m.summary.termination, IdentifySummary::Termination::kConverged);
  EXPECT_EQ(m.inputs.intersample[0], Intersample::kCubic);
  const double err = WorstRelativeError(m, ForeignTruth(ForeignCar{}, kVx));
  std::printf("continuous steering, auto: worst excited coefficient %.2g\n", err);
  EXPECT_LT(err, 1e-4);
}

// The braking command declared linear between samples (a logger that records a ramped force):
// the lag's exact response to the ramp is what the model integrates, and a log of the car with
// held braking is still fitted best by zoh when F_bs is chosen too.
TEST(IdentifyForeign, TheBrakeCommandCanBeChosenToo) {
  ForeignLogOptions lo;
  lo.rate_hz = 200;
  lo.duration_s = 20;
  lo.brake_lag_s = 0.08;
  const VehicleLog log = ForeignLog(ForeignCar{}, lo);
  IdentifyOptions o = Free();
  o.estimate_brake_lag = true;
  o.intersample[2] = Intersample::kAuto;
  const Identification m = RunIdentification({log}, {}, o);
  ASSERT_EQ(m.summary.termination, IdentifySummary::Termination::kConverged);
  EXPECT_EQ(m.inputs.intersample[0], Intersample::kZoh);
  EXPECT_EQ(m.inputs.intersample[2], Intersample::kZoh);
  EXPECT_EQ(m.intersample_candidates.size(), 5u);
  EXPECT_NEAR(m.inputs.brake_lag_s, 0.08, 1e-6);
  EXPECT_LT(WorstRelativeError(m, ForeignTruth(ForeignCar{}, kVx)), 1e-5);
}

// The log as a user's logger writes it: its own column names and units, UNIX time in ms, 3 %
// jitter, two dropouts (empty cells). Read through a column map, it identifies the model of the
// same drive logged in the schema, within the stated std.
TEST(IdentifyForeign, AUsersCsvGivesTheModelOfTheSchemaLog) {
  ForeignLogOptions lo;
  lo.duration_s = 40;
  lo.noise_std = {0.01, 0.02, 0.001, 0.003};
  const VehicleLog schema = ForeignLog(ForeignCar{}, lo, "schema.csv");
  ForeignLogOptions rough = lo;
  rough.jitter = 0.03;
  rough.noise_seed = 2;
  const VehicleLog drive = ForeignLog(ForeignCar{}, rough);
  std::ostringstream csv;
  csv << "# exported by a data logger\n"
      << "time_ms,speed_kmh,steer_angle_deg,yaw_rate_des,brake_diff_kN,lat_off,lat_vel,head,"
         "head_rate\n";
  for (size_t k = 0; k < drive.size(); ++k) {
    char row[512];
    const bool drop = (k >= 1200 && k < 1210) || k == 2900;
    std::snprintf(row, sizeof row, "%.3f,%.17g,%s,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n",
                  1.7e12 + 1e3 * drive.t[k], drive.vx[k] * 3.6,
                  drop ? "" : std::to_string(drive.delta[k] * 180.0 / M_PI).c_str(),
                  drive.psi_dot_des[k], drive.F_bs[k] / 1e3, drive.e[0][k], drive.e[1][k],
                  drive.e[2][k], drive.e[3][k]);
    csv << row;
  }
  const LogColumnMap map = ParseLogColumnMap(
      "t=time_ms:ms, vx=speed_kmh:km/h, delta=steer_angle_deg:deg, psi_dot_des=yaw_rate_des, "
      "F_bs=brake_diff_kN:kN, e1=lat_off, e2=lat_vel, e3=head, e4=head_rate",
      "--columns");
  const VehicleLog read = ParseVehicleLog(csv.str(), "logger.csv", map);
  EXPECT_EQ(read.dropout_rows, 11u);
  const Identification a = RunIdentification({schema}, {}, Free());
  const Identification b = RunIdentification({read}, {}, Free());
  ASSERT_EQ(b.summary.termination, IdentifySummary::Termination::kConverged);
  EXPECT_TRUE(Warned(b.summary, "2 gap(s)")) << b.summary.warnings.size();
  EXPECT_EQ(b.fits.size(), 3u);
  EXPECT_EQ(a.inputs.intersample[0], Intersample::kZoh);
  EXPECT_EQ(b.inputs.intersample[0], Intersample::kZoh);
  const auto va = a.coefficients.Values(), vb = b.coefficients.Values();
  for (int i : kStraightRoadCoefficients) {
    const double both = std::hypot(a.std[i], b.std[i]);
    EXPECT_LT(std::abs(va[i] - vb[i]), 3.0 * both) << LateralCoefficients::kNames[i];
  }
}

// Magic-formula tyres driven to 5 m/s²: the amplitude check says that the logs went beyond the
// linear range (and by how much); --max-lateral-acceleration leaves those samples out, the log
// split there, and the secant-stiffness bias shrinks.
TEST(IdentifyForeign, TyresBeyondTheirLinearRangeAreSaidAndCanBeLeftOut) {
  ForeignCar car;
  car.magic_formula = true;
  ForeignLogOptions lo;
  lo.duration_s = 40;
  lo.delta_amplitude = 0.02;
  lo.delta_held = false;
  const VehicleLog log = ForeignLog(car, lo);
  IdentifyOptions o = Free();
  o.mode = IdentifyMode::kGreyBox;
  o.vehicle = AsVehicle(car);
  const Identification all = RunIdentification({log}, {}, o);
  ASSERT_EQ(all.summary.termination, IdentifySummary::Termination::kConverged);
  EXPECT_TRUE(Warned(all.summary, "beyond the tyres' linear range"));
  o.max_lateral_acceleration = 2.5;
  const Identification linear = RunIdentification({log}, {}, o);
  ASSERT_EQ(linear.summary.termination, IdentifySummary::Termination::kConverged);
  EXPECT_TRUE(Warned(linear.summary, "--max-lateral-acceleration 2.5 m/s^2 left out"));
  EXPECT_FALSE(Warned(linear.summary, "beyond the tyres' linear range"));
  EXPECT_GT(linear.fits.size(), 1u);
  const double bias_all = std::abs(all.physical[0] / car.Cf - 1.0);
  const double bias_linear = std::abs(linear.physical[0] / car.Cf - 1.0);
  for (const std::string& w : all.summary.warnings) std::printf("%s\n", w.c_str());
  std::printf("C_f %+.2f %% (all samples), %+.2f %% (|a_y| <= 2.5); C_r %+.2f %%, %+.2f %%\n",
              100 * (all.physical[0] / car.Cf - 1), 100 * (linear.physical[0] / car.Cf - 1),
              100 * (all.physical[1] / car.Cr - 1), 100 * (linear.physical[1] / car.Cr - 1));
  EXPECT_LT(bias_linear, bias_all);
}

// A hard case for the solver — magic-formula tyres at 5.8 m/s², held steering fitted as cubic,
// grey-box over two speeds with the lag estimated — with Ceres's own log on (`identify -v`):
// stderr holds no evaluation error (a diverging trial step has finite residuals).
TEST(IdentifyForeign, StderrHoldsNoCeresEvaluationErrors) {
  ForeignCar car;
  car.magic_formula = true;
  std::vector<VehicleLog> logs;
  for (double kmh : {60.0, 120.0}) {
    ForeignLogOptions lo;
    lo.speed_kmh = kmh;
    lo.delta_amplitude = 0.02;
    lo.brake_lag_s = 0.08;
    lo.noise_std = {0.02, 0.05, 0.002, 0.005};
    logs.push_back(ForeignLog(car, lo, "mf_" + std::to_string(static_cast<int>(kmh)) + ".csv"));
  }
  IdentifyOptions o = Free();
  o.mode = IdentifyMode::kGreyBox;
  o.vehicle = AsVehicle(car);
  o.estimate_brake_lag = true;
  o.intersample[0] = Intersample::kCubic;
  SetSolverLog(true);
  ::testing::internal::CaptureStderr();
  const Identification m = RunIdentification(logs, {}, o);
  const std::string err = ::testing::internal::GetCapturedStderr();
  SetSolverLog(false);
  EXPECT_EQ(m.summary.termination, IdentifySummary::Termination::kConverged);
  EXPECT_EQ(err.find("Error in evaluating"), std::string::npos) << err.substr(0, 2000);
}

// A log with the steering wheel's angle and no delta column (the other car's δ times 15.5, as a
// car's logger records it): identify divides it by the steering ratio and gets the coefficients
// of the log with δ; without a ratio it is refused, naming the column. The wheel's angle mapped as
// delta is warned about.
TEST(IdentifyForeign, TheSteeringWheelIsDividedByTheSteeringRatio) {
  ForeignLogOptions lo;
  lo.duration_s = 20;
  lo.delta_amplitude = 0.015;
  const VehicleLog with_delta = ForeignLog(ForeignCar{}, lo);
  VehicleLog wheel = with_delta;
  wheel.optional["steering_wheel"] = with_delta.delta;
  for (double& v : wheel.optional["steering_wheel"]) v *= 15.5;
  wheel.delta.clear();
  wheel.delta_from_steering_wheel = true;
  IdentifyOptions o = Free();
  const Identification reference = RunIdentification({with_delta}, {}, o);
  ASSERT_EQ(reference.summary.termination, IdentifySummary::Termination::kConverged);
  EXPECT_EQ(reference.inputs.steering_ratio, 0.0);
  o.steering_ratio = 15.5;
  const Identification from_wheel = RunIdentification({wheel}, {}, o);
  ASSERT_EQ(from_wheel.summary.termination, IdentifySummary::Termination::kConverged);
  EXPECT_EQ(from_wheel.inputs.steering_ratio, 15.5);
  const auto a = reference.coefficients.Values(), b = from_wheel.coefficients.Values();
  for (int i : kStraightRoadCoefficients) {
    EXPECT_NEAR(b[i], a[i], 1e-8 * std::abs(a[i])) << LateralCoefficients::kNames[i];
  }
  EXPECT_FALSE(Warned(from_wheel.summary, "steering-wheel angle"));
  // The vehicle's ratio where no option gives one (grey-box: the car's file).
  VehicleParams car = AsVehicle(ForeignCar{});
  car.steering_ratio = 15.5;
  IdentifyOptions grey = Free();
  grey.mode = IdentifyMode::kGreyBox;
  grey.vehicle = car;
  EXPECT_EQ(RunIdentification({wheel}, {}, grey).inputs.steering_ratio, 15.5);
  // No ratio at all: refused, naming the log and the column.
  try {
    RunIdentification({wheel}, {}, Free());
    ADD_FAILURE() << "a steering wheel without a ratio was taken";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("foreign.csv: column 'steering_wheel'"), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("--steering-ratio"), std::string::npos) << e.what();
  }
  // The wheel's angle taken as δ: up to 0.5 rad at 80 km/h, warned about.
  VehicleLog as_delta = with_delta;
  as_delta.delta = wheel.optional["steering_wheel"];
  const Identification wrong = RunIdentification({as_delta}, {}, Free());
  EXPECT_TRUE(Warned(wrong.summary, "foreign.csv: delta reaches 0.5"));
  EXPECT_TRUE(Warned(wrong.summary, "is it the steering-wheel angle?"));
}

}  // namespace
}  // namespace bstune

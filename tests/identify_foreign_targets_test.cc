// Issue 13's targets, measured on logs this project did not write (tests/foreign_vehicle.h: the
// other car, exact zero-order-hold discretisation, inputs held for a sample, nothing declared):
// free mode at 80 km/h noise-free and noisy, and a Monte Carlo of grey-box from 60 + 120 km/h
// validated on 80 km/h. Prints the figures docs/identification.md gives.
//
// Not a unit test (about 25 identifications, 30 s in Release): the label `coverage` keeps it
// out of the sanitizer run, whose identify tests cover the same code.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "bstune/identify/identify.h"
#include "foreign_vehicle.h"
#include "test_support.h"

namespace bstune {
namespace {

using namespace bstune::testing;
using L = LateralCoefficients;

// Sensor noise as a camera and a gyro give it on e1 … e4 (white).
constexpr std::array<double, 4> kNoise = {0.02, 0.05, 0.002, 0.005};

ForeignLogOptions Drive(double kmh, bool noisy, uint64_t noise_seed) {
  ForeignLogOptions lo;
  lo.speed_kmh = kmh;
  lo.duration_s = 60;
  lo.rate_hz = 100;
  lo.brake_lag_s = 0.08;
  lo.seed = static_cast<uint64_t>(kmh);
  if (noisy) lo.noise_std = kNoise;
  lo.noise_seed = noise_seed;
  return lo;
}

TEST(IdentifyForeignTargets, FreeModeAt80WithHeldInputs) {
  const ForeignCar car;
  const LateralCoefficients truth = ForeignTruth(car, 80 / 3.6);
  IdentifyOptions o;
  o.estimate_brake_lag = true;
  const auto want = truth.Values();
  for (bool noisy : {false, true}) {
    const Identification m =
        RunIdentification({ForeignLog(car, Drive(80, noisy, 7), "foreign_80kph.csv")}, {}, o);
    ASSERT_EQ(m.summary.termination, IdentifySummary::Termination::kConverged) << m.summary.message;
    EXPECT_EQ(m.inputs.intersample[0], Intersample::kZoh);
    const auto got = m.coefficients.Values();
    std::printf("free, 80 km/h, %s (auto chose delta %s; lag %.4g s):\n",
                noisy ? "noisy" : "noise-free", ToString(m.inputs.intersample[0]),
                m.inputs.brake_lag_s);
    for (int i : kStraightRoadCoefficients) {
      const double rel = got[i] / want[i] - 1.0, z = (got[i] - want[i]) / m.std[i];
      std::printf("  %-5s %+8.3f %%  %+6.2f std\n", L::kNames[i], 100 * rel, z);
      if (noisy) {
        EXPECT_TRUE(std::abs(rel) < 0.05 || std::abs(z) < 2.0) << L::kNames[i];
      } else {
        EXPECT_LT(std::abs(rel), 0.02) << L::kNames[i];
      }
    }
  }
}

TEST(IdentifyForeignTargets, GreyBoxAcrossSpeedsMonteCarlo) {
  const ForeignCar car;
  const double truth[3] = {car.Cf, car.Cr, car.Iz};
  IdentifyOptions o;
  o.mode = IdentifyMode::kGreyBox;
  o.vehicle = AsVehicle(car);
  o.estimate_brake_lag = true;
  constexpr int kRealisations = 20;
  double z2 = 0.0, worst = 0.0, min_fit = 100.0;
  for (uint64_t seed = 1; seed <= kRealisations; ++seed) {
    const Identification m =
        RunIdentification({ForeignLog(car, Drive(60, true, 100 + seed), "foreign_60kph.csv"),
                           ForeignLog(car, Drive(120, true, 200 + seed), "foreign_120kph.csv")},
                          {ForeignLog(car, Drive(80, true, 300 + seed), "foreign_80kph.csv")}, o);
    ASSERT_EQ(m.summary.termination, IdentifySummary::Termination::kConverged) << seed;
    EXPECT_EQ(m.inputs.intersample[0], Intersample::kZoh) << seed;
    for (int i = 0; i < 3; ++i) {
      const double err = m.physical[i] - truth[i];
      worst = std::max(worst, std::abs(err / truth[i]));
      z2 += err * err / (m.physical_std[i] * m.physical_std[i]);
      EXPECT_LT(std::abs(err / truth[i]), 0.02) << seed << " " << i;
    }
    for (const LogFit& f : m.fits) {
      if (f.validation) min_fit = std::min(min_fit, f.mean_fit_percent);
    }
  }
  z2 /= 3 * kRealisations;
  std::printf(
      "grey-box 60 + 120 km/h, %d noise realisations: worst |error| of C_f, C_r, I_z %.3f %%, "
      "mean squared z-score %.2f, lowest validation fit (80 km/h) %.1f %%\n",
      kRealisations, 100 * worst, z2, min_fit);
  EXPECT_LE(z2, 2.0);
  EXPECT_GT(z2, 0.2);  // not uselessly wide either
}

}  // namespace
}  // namespace bstune

// The residual test (identify/residual_test.h, as MATLAB's resid): its statistics on sequences of
// known correlation, and its verdict on identifications of the other car (tests/foreign_vehicle.h)
// where the model is right and where it is not.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "bstune/identify/identify.h"
#include "bstune/identify/residual_test.h"
#include "bstune/sim/rng.h"
#include "foreign_vehicle.h"
#include "test_support.h"

namespace bstune {
namespace {

using namespace bstune::testing;

std::vector<double> WhiteNoise(size_t n, uint64_t seed) {
  Rng rng(seed);
  std::vector<double> v(n);
  for (double& x : v) x = rng.Normal();
  return v;
}

bool Contains(const std::vector<int>& v, int x) {
  return std::find(v.begin(), v.end(), x) != v.end();
}

// White residuals: the Ljung–Box Q is χ²(25), of mean 25, and the verdict white but for its 1 %
// false alarms and the cross tests' few; an AR(1) residual (φ = 0.5) is correlated at lag 1 with
// r₁ ≈ φ.
TEST(ResidualTest, WhiteNoiseIsWhiteAndAnAutoregressionIsNot) {
  const std::vector<double> u0 = WhiteNoise(2000, 1), u1 = WhiteNoise(2000, 2);
  const std::vector<double> constant(2000, 3.0);
  double q_sum = 0.0;
  int white = 0;
  const int n = 200;
  for (int s = 0; s < n; ++s) {
    const ResidualTest t = TestResiduals(WhiteNoise(2000, 100 + s), {&u0, &u1, &constant});
    ASSERT_TRUE(t.tested);
    ASSERT_EQ(t.autocorrelation.size(), static_cast<size_t>(kResidualLags + 1));
    EXPECT_EQ(t.cross[0].size(), static_cast<size_t>(2 * kResidualLags + 1));
    EXPECT_TRUE(t.cross[2].empty());  // a constant input: nothing to correlate with
    q_sum += t.ljung_box_q;
    white += t.white;
  }
  // Q's mean over 200 draws: 25 ± 3 (its std is √50 / √200 = 0.5 for independent draws).
  EXPECT_NEAR(q_sum / n, 25.0, 3.0);
  EXPECT_GE(white, n * 95 / 100) << white << " of " << n;  // about 1 % + 2 × 0.2 % expected

  std::vector<double> ar = WhiteNoise(2000, 7);
  for (size_t k = 1; k < ar.size(); ++k) ar[k] += 0.5 * ar[k - 1];
  const ResidualTest t = TestResiduals(ar, {&u0, &u1, &constant});
  EXPECT_FALSE(t.white);
  EXPECT_NEAR(t.autocorrelation[1], 0.5, 0.06);
  EXPECT_NEAR(t.autocorrelation[2], 0.25, 0.07);
  EXPECT_TRUE(Contains(t.auto_outside, 1));
  EXPECT_EQ(t.verdict.rfind("correlated at lags 1", 0), 0u) << t.verdict;
}

// A residual that follows an input three samples late is correlated with that input at τ = 3
// and with no other; the verdict names it.
TEST(ResidualTest, AResidualThatFollowsAnInputIsCorrelatedWithItAtItsLag) {
  const std::vector<double> u0 = WhiteNoise(3000, 1), u1 = WhiteNoise(3000, 2);
  std::vector<double> e = WhiteNoise(3000, 3);
  for (size_t k = 3; k < e.size(); ++k) e[k] += 0.4 * u1[k - 3];
  const ResidualTest t = TestResiduals(e, {&u0, &u1, nullptr});
  EXPECT_FALSE(t.white);
  EXPECT_FALSE(t.cross_correlated[0]);
  EXPECT_TRUE(t.cross_correlated[1]);
  EXPECT_TRUE(Contains(t.cross_outside[1], 3));
  EXPECT_NEAR(t.cross[1][kResidualLags + 3], 0.4 / std::sqrt(1.16), 0.05);
  EXPECT_NE(t.verdict.find("with psi_dot_des at lags 3"), std::string::npos) << t.verdict;
  // Too short a log is not tested, and says so.
  const ResidualTest short_one = TestResiduals(std::vector<double>(50, 0.1), {});
  EXPECT_FALSE(short_one.tested);
  EXPECT_FALSE(short_one.white);
  EXPECT_NE(short_one.verdict.find("not tested"), std::string::npos);
}

IdentifyOptions Free() {
  IdentifyOptions o;
  o.input_noise_replicates = 0;
  return o;
}

// The other car, linear, with white sensor noise: the model (83) is right and its residuals are
// white on every output. Its brake lag (30 ms) left out of the model: e4's residual follows the
// braking command, and the test says so. (With a lag of 50 ms or more left out, the solver does
// not converge in its 200 iterations.)
TEST(IdentifyResiduals, WhiteWhereTheModelIsRightCorrelatedWithTheBrakeWhereItLacksItsLag) {
  ForeignLogOptions lo;
  lo.duration_s = 30;
  lo.force_amplitude = 800;
  lo.noise_std = {0.01, 0.005, 5e-4, 1e-3};
  const Identification right = RunIdentification({ForeignLog(ForeignCar{}, lo)}, {}, Free());
  ASSERT_EQ(right.summary.termination, IdentifySummary::Termination::kConverged);
  for (int i = 0; i < 4; ++i) {
    const ResidualTest& t = right.fits[0].residual_tests[static_cast<size_t>(i)];
    EXPECT_TRUE(t.white) << "e" << i + 1 << ": " << t.verdict;
    EXPECT_EQ(t.samples, 3001);  // 0 … 30 s at 100 Hz
  }
  lo.brake_lag_s = 0.03;
  IdentifyOptions o = Free();
  o.brake_lag_s = 0.0;
  o.estimate_brake_lag = false;
  const Identification lagless = RunIdentification({ForeignLog(ForeignCar{}, lo)}, {}, o);
  ASSERT_EQ(lagless.fits.size(), 1u) << lagless.summary.message;
  const ResidualTest& e4 = lagless.fits[0].residual_tests[3];
  std::printf("without its 30 ms brake lag, e4: %s\n", e4.verdict.c_str());
  EXPECT_FALSE(e4.white) << e4.verdict;
  EXPECT_TRUE(e4.cross_correlated[2]) << e4.verdict;
  EXPECT_NE(e4.verdict.find("with F_bs at lags"), std::string::npos) << e4.verdict;
}

}  // namespace
}  // namespace bstune

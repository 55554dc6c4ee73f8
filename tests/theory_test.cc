// The paper's theory, checked along simulated runs.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "test_support.h"

namespace bstune {
namespace {

using namespace bstune::testing;

// Theorem 3 (with ERRATA 8): |d̃_i(t)| ≤ exp(−t/(2ε_i)) |d̃_i(0)| + 2 ε_i sup|ḋ_i|.
void ExpectTheorem3(const SimRun& run, double tolerance) {
  const auto t = run.Col("t");
  const auto x1 = run.Col("x1"), x2 = run.Col("x2");
  const auto d1 = run.Col("d1"), d1h = run.Col("d1_hat");
  const auto d2 = run.Col("d2"), d2h = run.Col("d2_hat");
  const double eps1 = run.sim->scenario().controller.gains.eps1,
               eps2 = run.sim->scenario().controller.gains.eps2;
  // d₁ = sin(πt): sup|ḋ₁| = π. d₂ = 2 + cos(5x₁): ḋ₂ = −5 sin(5x₁) x₂ along the run.
  const double d1dot_max = std::numbers::pi;
  double d2dot_max = 0.0;
  for (size_t k = 0; k < t.size(); ++k) {
    d2dot_max = std::max(d2dot_max, std::abs(5 * std::sin(5 * x1[k]) * x2[k]));
  }
  const double e1_0 = std::abs(d1[0] - d1h[0]), e2_0 = std::abs(d2[0] - d2h[0]);
  EXPECT_NEAR(e2_0, 3.0, 1e-12);        // d₂(0) = 3, d̂₂(0) = 0
  double worst1 = -1e9, worst2 = -1e9;  // max of (|d̃| − bound)
  for (size_t k = 0; k < t.size(); ++k) {
    const double b1 = std::exp(-t[k] / (2 * eps1)) * e1_0 + 2 * eps1 * d1dot_max;
    const double b2 = std::exp(-t[k] / (2 * eps2)) * e2_0 + 2 * eps2 * d2dot_max;
    worst1 = std::max(worst1, std::abs(d1[k] - d1h[k]) - b1);
    worst2 = std::max(worst2, std::abs(d2[k] - d2h[k]) - b2);
  }
  EXPECT_LE(worst1, tolerance);
  EXPECT_LE(worst2, tolerance);
  // The bound is not vacuous: the steady error of d̃₁ is ε₁π/√(1+(ε₁π)²) ≈ 0.30 of 0.63.
  EXPECT_GT(MaxAbsAfter(
                t,
                [&] {
                  std::vector<double> e(t.size());
                  for (size_t k = 0; k < t.size(); ++k) e[k] = d1[k] - d1h[k];
                  return e;
                }(),
                5.0),
            0.25);
}

TEST(Theorem3, BoundHoldsContinuous) {
  auto j = ShippedJson("paper_example.json");
  j["timing"]["mode"] = "continuous";
  ExpectTheorem3(Simulate(FromJson(j)), 1e-9);
}

TEST(Theorem3, BoundHoldsSampledData) {
  // Sampled at 1 kHz the discrete observer has the exact pole exp(−T/ε); the bound still holds.
  ExpectTheorem3(Simulate(Shipped("paper_example.json")), 1e-9);
}

// ERRATA 4: with a consistent model, e₁, s₁, z₂ (and d̃) do not depend on a₃.
void ExpectA3Invariance(const std::string& mode, double tol_e1, double tol_s1, double tol_z2) {
  std::vector<SimRun> runs;
  for (double a3 : {20.0, 2.0, 60.0}) {
    auto j = ShippedJson("paper_example.json");
    j["plant"]["a3"] = a3;
    j["timing"]["mode"] = mode;
    j["timing"]["duration_s"] = 10;
    runs.push_back(Simulate(FromJson(j)));
    ASSERT_EQ(runs.back().result.status, RunStatus::kCompleted);
  }
  const auto e1 = runs[0].Col("e1"), s1 = runs[0].Col("s1"), z2 = runs[0].Col("z2");
  const auto x3 = runs[0].Col("x3");
  for (size_t i = 1; i < runs.size(); ++i) {
    const auto e1b = runs[i].Col("e1"), s1b = runs[i].Col("s1"), z2b = runs[i].Col("z2");
    const auto x3b = runs[i].Col("x3");
    double de1 = 0, ds1 = 0, dz2 = 0, dx3 = 0;
    for (size_t k = 0; k < e1.size(); ++k) {
      de1 = std::max(de1, std::abs(e1[k] - e1b[k]));
      ds1 = std::max(ds1, std::abs(s1[k] - s1b[k]));
      dz2 = std::max(dz2, std::abs(z2[k] - z2b[k]));
      dx3 = std::max(dx3, std::abs(x3[k] - x3b[k]));
    }
    EXPECT_LE(de1, tol_e1) << mode;
    EXPECT_LE(ds1, tol_s1) << mode;
    EXPECT_LE(dz2, tol_z2) << mode;
    EXPECT_GT(dx3, 0.01) << "the states themselves must differ";
  }
}

TEST(Errata4, TrackingDoesNotDependOnA3Continuous) {
  // The closed-loop error dynamics (46) are identical: equal to rounding.
  ExpectA3Invariance("continuous", 1e-12, 1e-12, 1e-10);
}

TEST(Errata4, TrackingDoesNotDependOnA3SampledData) {
  // Sampled-data: the zero-order hold leaves a₃ (x₄(t) − x₄(t_k)) inside a period, O(T).
  ExpectA3Invariance("sampled", 1e-6, 1e-4, 0.05);
}

// With d₁ = 0, d₂ constant and d̂(0) = d(0), the DOB errors vanish and `model` gives the exact
// ṡ₂d: the super-twisting loop (27) reaches z₂ = 0 in finite time and stays there.
TEST(SuperTwisting, ReachesZeroInFiniteTimeWhenS2dDotIsExact) {
  auto j = ShippedJson("paper_example.json");
  j["disturbances"]["d1"] = nlohmann::json::array();
  j["disturbances"]["d2"] = 2.0;
  j["controller"]["d_hat0"] = {0.0, 2.0};
  j["timing"]["mode"] = "continuous";
  j["timing"]["duration_s"] = 6;
  const SimRun run = Simulate(FromJson(j));
  ASSERT_EQ(run.result.status, RunStatus::kCompleted);
  const auto t = run.Col("t"), z2 = run.Col("z2");
  ASSERT_GT(std::abs(z2[0]), 0.5);  // z₂(0) = −ÿ_d(0) = −0.8
  // Reaching: |z₂| falls from 0.8 to the integrator's resolution (RK4 with a discontinuous
  // right-hand side holds |z₂| at ~1e-7 for h = 0.1 ms) in a fraction of a second ...
  size_t reach = t.size();
  for (size_t k = 0; k < t.size(); ++k) {
    if (std::abs(z2[k]) < 1e-5) {
      reach = k;
      break;
    }
  }
  ASSERT_LT(reach, t.size()) << "z2 never reached zero";
  EXPECT_LT(t[reach], 0.5);
  // ... and stays there: a sliding mode, not a decay that would continue below it.
  EXPECT_LT(MaxAbsAfter(t, z2, t[reach]), 1e-5);
  EXPECT_LT(MaxAbsAfter(t, run.Col("e1"), 3.0), 1e-6);
}

// The same loop in sampled data with the `difference` source slides to O(T²)-small z₂.
TEST(SuperTwisting, DifferenceSourceSlidesInSampledData) {
  const SimRun run = Simulate(Shipped("paper_example_difference.json"));
  ASSERT_EQ(run.result.status, RunStatus::kCompleted);
  EXPECT_LT(run.result.metrics.z2_max_abs_after, 1e-3);
  // `model` does not slide with the paper's gains: the k_s1-amplified DOB error (ERRATA).
  const SimRun model = Simulate(Shipped("paper_example.json"));
  EXPECT_GT(model.result.metrics.z2_max_abs_after, 10.0);
}

// `model` is the exact derivative of s₂d when the DOB is exact.
TEST(S2dSource, ModelIsTheTimeDerivativeOfS2dWhenTheDobIsExact) {
  auto j = ShippedJson("paper_example.json");
  j["disturbances"]["d1"] = 0.5;
  j["disturbances"]["d2"] = -1.0;
  j["controller"]["d_hat0"] = {0.5, -1.0};
  j["timing"]["mode"] = "continuous";
  j["timing"]["duration_s"] = 2;
  const SimRun run = Simulate(FromJson(j));
  const auto t = run.Col("t"), s2d = run.Col("s2d"), s2d_dot = run.Col("s2d_dot");
  double worst = 0, scale = 0;
  for (size_t k = 200; k + 1 < t.size(); ++k) {
    const double fd = (s2d[k + 1] - s2d[k - 1]) / (t[k + 1] - t[k - 1]);
    worst = std::max(worst, std::abs(fd - s2d_dot[k]));
    scale = std::max(scale, std::abs(s2d_dot[k]));
  }
  EXPECT_GT(scale, 0.1);
  EXPECT_LT(worst, 1e-3 * scale + 1e-4);
}

TEST(S2dSource, LevantWithASlowerS1LoopSlides) {
  const SimRun run = Simulate(Shipped("paper_example_levant_ks30.json"));
  ASSERT_EQ(run.result.status, RunStatus::kCompleted);
  EXPECT_LT(run.result.metrics.e1_max_abs, 1e-3);
  EXPECT_LT(run.result.metrics.z2_max_abs_after, 0.01);
}

// With the paper's k_s1 = 1000 at 1 kHz the Levant source cannot keep up (README errata).
TEST(S2dSource, LevantWithThePaperGainsAtOneKilohertzDiverges) {
  for (double L : {1e3, 1e5, 1e7}) {
    auto j = ShippedJson("paper_example_levant.json");
    j["controller"]["gains"]["s2d"]["L"] = L;
    const SimRun run = Simulate(FromJson(j));
    EXPECT_EQ(run.result.status, RunStatus::kDiverged) << "L = " << L;
    EXPECT_LT(run.result.t_end, 3.0);
  }
}

// Constant disturbances are estimated exactly (Remark 10): d̃ → 0 and e₁ → 0.
TEST(Remark10, ConstantDisturbancesAreRejected) {
  auto j = ShippedJson("paper_example_difference.json");
  j["disturbances"]["d1"] = 0.7;
  j["disturbances"]["d2"] = -1.5;
  j["reference"] = 0.2;
  const SimRun run = Simulate(FromJson(j));
  const auto t = run.Col("t");
  std::vector<double> e1d(t.size()), e2d(t.size());
  const auto d1 = run.Col("d1"), d1h = run.Col("d1_hat"), d2 = run.Col("d2"),
             d2h = run.Col("d2_hat");
  for (size_t k = 0; k < t.size(); ++k) {
    e1d[k] = d1[k] - d1h[k];
    e2d[k] = d2[k] - d2h[k];
  }
  EXPECT_LT(MaxAbsAfter(t, e1d, 15.0), 1e-6);
  EXPECT_LT(MaxAbsAfter(t, e2d, 15.0), 1e-6);
  EXPECT_LT(MaxAbsAfter(t, run.Col("e1"), 15.0), 1e-6);
}

// General r: r = 1 (n = 3) and r = 3 (n = 5) linear plants track a sinusoid.
nlohmann::json LinearScenario(int r) {
  nlohmann::json j;
  j["name"] = "linear_r" + std::to_string(r);
  if (r == 1) {
    // ẋ₁ = −x₁ + 2x₂ + 4x₃ + d₁, ẋ₂ = x₃, ẋ₃ = x₁ − x₂ + 0.5x₃ + 1.5u + d₂; 4s + 2 Hurwitz.
    j["plant"] = {{"type", "linear"}, {"n", 3},        {"r", 1},
                  {"a", {2.0, 4.0}},  {"c_r", {-1.0}}, {"c_n", {1.0, -1.0, 0.5}},
                  {"g0", 1.5}};
    j["controller"]["gains"] = {{"sigma", {5.0}}, {"k_s1", 20.0}, {"k_z1", 10.0},
                                {"k_z2", 5.0},    {"eps1", 0.05}, {"eps2", 0.05}};
  } else {
    // x₁…x₃ a chain, ẋ₃ = 0.2x₁ − x₃ + 3x₄ + x₅ + d₁; ẋ₄ = x₅, ẋ₅ = −x₄ + 2u + d₂.
    j["plant"] = {{"type", "linear"},
                  {"n", 5},
                  {"r", 3},
                  {"a", {3.0, 1.0}},
                  {"c_r", {0.2, 0.0, -1.0}},
                  {"c_n", {0.0, 0.0, 0.0, -1.0, 0.0}},
                  {"g0", 2.0}};
    // s³ + 30s² + 300s + 1000 = (s + 10)³.
    j["controller"]["gains"] = {{"sigma", {1000.0, 300.0, 30.0}},
                                {"k_s1", 20.0},
                                {"k_z1", 10.0},
                                {"k_z2", 5.0},
                                {"eps1", 0.05},
                                {"eps2", 0.05}};
  }
  j["disturbances"]["d1"] = {{{"type", "sin"}, {"amplitude", 0.3}, {"omega", 1.0}}};
  j["disturbances"]["d2"] = 0.5;
  j["reference"] = {{{"type", "sin"}, {"amplitude", 0.5}, {"omega", 0.5}}};
  j["timing"] = {{"duration_s", 20}, {"controller_period_s", 1e-3}, {"plant_substeps", 10}};
  j["metrics"] = {{"window_start_s", 10}};
  return j;
}

TEST(GeneralOrder, FirstAndThirdOrderPlantsTrack) {
  for (int r : {1, 3}) {
    for (const char* source : {"model", "difference"}) {
      auto j = LinearScenario(r);
      j["controller"]["gains"]["s2d"] = {{"source", source}};
      const SimRun run = Simulate(FromJson(j));
      ASSERT_EQ(run.result.status, RunStatus::kCompleted) << "r=" << r << " " << source;
      // The reference has amplitude 0.5; tracking to a small fraction of it.
      EXPECT_LT(run.result.metrics.e1_max_abs, 5e-3) << "r=" << r << " " << source;
      EXPECT_TRUE(std::isfinite(run.result.metrics.u_rms));
      const auto x = run.Col("x" + std::to_string(r + 2));
      EXPECT_LT(MaxAbsAfter(run.Col("t"), x, 0.0), 1e3) << "internal dynamics bounded";
    }
  }
}

}  // namespace
}  // namespace bstune

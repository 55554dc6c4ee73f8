#include <gtest/gtest.h>

#include <cmath>

#include "bstune/model/plants.h"

namespace bstune {
namespace {

TEST(PaperExample81, FunctionsMatchEquation81) {
  const auto m = MakePaperExample81(20, 4);
  const double x[4] = {0.4, -0.3, 0.2, 0.7};
  double fr, fn, g;
  m->Evaluate(x, nullptr, 0.0, &fr, &fn, &g);
  EXPECT_DOUBLE_EQ(fr, 3 * 0.4 * -0.3 + std::sin(-0.3));
  EXPECT_DOUBLE_EQ(fn, 0.16 + 2 * -0.3 + 3 * std::sin(0.4) + 0.7);
  EXPECT_DOUBLE_EQ(g, 1 + 0.5 * std::cos(0.04));
  EXPECT_DOUBLE_EQ(m->VirtualInput(x), 20 * 0.2 + 4 * 0.7);
  EXPECT_TRUE(m->Assumption2().hurwitz);
  EXPECT_NEAR(m->Assumption2().margin, 5.0, 1e-12);  // 4 s + 20: root −5
}

TEST(PaperExample81, DirectionalDerivativeByAutodiffMatchesFiniteDifference) {
  const auto m = MakePaperExample81(20, 4);
  const double x[4] = {0.4, -0.3, 0.2, 0.7};
  const double dx[2] = {0.9, -1.7};
  double derivative = 0;
  const double value = m->f_r_directional(x, nullptr, 0.0, dx, nullptr, 1.0, &derivative);
  EXPECT_DOUBLE_EQ(value, m->f_r(x, nullptr, 0.0));
  const double h = 1e-6;
  double xp[4] = {x[0] + h * dx[0], x[1] + h * dx[1], x[2], x[3]};
  double xm[4] = {x[0] - h * dx[0], x[1] - h * dx[1], x[2], x[3]};
  const double fd = (m->f_r(xp, nullptr, 0.0) - m->f_r(xm, nullptr, 0.0)) / (2 * h);
  EXPECT_NEAR(derivative, fd, 1e-8);
  // Analytic: ∇f_r = (3x₂, 3x₁ + cos x₂).
  EXPECT_NEAR(derivative, 3 * x[1] * dx[0] + (3 * x[0] + std::cos(x[1])) * dx[1], 1e-14);
}

TEST(LinearCoupled, ExogenousDirectionalDerivative) {
  // Vehicle-like: n = 4, r = 2, w = (δ, ψ̇_des).
  const auto m = MakeLinearCoupled(4, 2, 2, {30, 2}, {0, -5}, {0, 1, -2, -3}, {10, -20}, {7, 0.5},
                                   0.1, 0, 0.01);
  const double x[4] = {1, 2, 3, 4};
  const double w[2] = {0.1, 0.2};
  const double dx[2] = {2, 0.5};
  const double dw[2] = {1.0, -3.0};
  double derivative = 0;
  const double value = m->f_r_directional(x, w, 0.0, dx, dw, 1.0, &derivative);
  EXPECT_DOUBLE_EQ(value, -5 * 2 + 10 * 0.1 - 20 * 0.2 + 0.1);
  EXPECT_DOUBLE_EQ(derivative, -5 * 0.5 + 10 * 1.0 - 20 * -3.0);
}

TEST(CoupledModel, StructuralErrorsNameTheField) {
  auto message = [](auto&& make) {
    try {
      make();
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message([] { MakePaperExample81(20, 0); }).rfind("a:", 0), 0u);
  EXPECT_EQ(message([] {
              MakeLinearCoupled(2, 2, 0, {}, {0, 0}, {0, 0}, {}, {}, 0, 0, 1);
            }).rfind("n:", 0),
            0u);
  EXPECT_EQ(message([] {
              MakeLinearCoupled(3, 1, 0, {1, 1}, {0}, {0, 0}, {}, {}, 0, 0, 1);
            }).rfind("c_n:", 0),
            0u);
  EXPECT_EQ(message([] {
              MakeLinearCoupled(2, 1, 0, {1}, {0}, {0, 0}, {}, {}, 0, 0, 0);
            }).rfind("g0:", 0),
            0u);
}

TEST(CoupledModel, Assumption2ReportsMargin) {
  // a₃ + a₄ s with a₃ = −1: root at +1/a₄ → not Hurwitz.
  const auto bad = MakePaperExample81(-1, 4);
  EXPECT_FALSE(bad->Assumption2().hurwitz);
  EXPECT_NEAR(bad->Assumption2().margin, -0.25, 1e-12);
}

}  // namespace
}  // namespace bstune

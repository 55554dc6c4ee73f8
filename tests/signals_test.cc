#include "bstune/sim/signals.h"

#include <gtest/gtest.h>

#include <cmath>

namespace bstune {
namespace {

// Central difference of derivative k−1 must match derivative k.
void ExpectDerivativesConsistent(const TimeSignal& s, double t, int order, double tol) {
  const double h = 1e-5;
  std::vector<double> lo(order + 1), hi(order + 1), mid(order + 1);
  s.Evaluate(t - h, order, lo.data());
  s.Evaluate(t + h, order, hi.data());
  s.Evaluate(t, order, mid.data());
  for (int k = 1; k <= order; ++k) {
    const double fd = (hi[k - 1] - lo[k - 1]) / (2 * h);
    EXPECT_NEAR(mid[k], fd, tol * (1 + std::abs(mid[k]))) << "derivative " << k << " at t=" << t;
  }
}

TEST(TimeSignal, PaperReferenceClosedForm) {
  const TimeSignal yd = TimeSignal::PaperReference();
  for (double t : {0.0, 0.3, 1.7, 12.0}) {
    double v[4];
    yd.Evaluate(t, 3, v);
    EXPECT_NEAR(v[0], (1 - std::exp(-2 * t)) * std::sin(0.2 * t), 1e-15);
    const double d1 =
        2 * std::exp(-2 * t) * std::sin(0.2 * t) + (1 - std::exp(-2 * t)) * 0.2 * std::cos(0.2 * t);
    EXPECT_NEAR(v[1], d1, 1e-14);
  }
  double v0[3];
  yd.Evaluate(0.0, 2, v0);
  EXPECT_NEAR(v0[1], 0.0, 1e-15);
  EXPECT_NEAR(v0[2], 0.8, 1e-14);  // ÿ_d(0) = 2·0.2 + 2·0.2
  ExpectDerivativesConsistent(yd, 0.7, 4, 1e-6);
}

TEST(TimeSignal, SmoothStepAndPolynomialDerivatives) {
  TimeTerm step;
  step.kind = TimeTerm::Kind::kSmoothStep;
  step.t0 = 1.0;
  step.t1 = 3.0;
  step.value = 2.5;
  TimeTerm poly;
  poly.kind = TimeTerm::Kind::kPolynomial;
  poly.coefficients = {1.0, -2.0, 0.5, 0.25};
  const TimeSignal s({step, poly});
  ExpectDerivativesConsistent(s, 1.6, 4, 1e-5);
  ExpectDerivativesConsistent(s, 2.9, 4, 1e-5);
  double v[2];
  TimeSignal({step}).Evaluate(3.5, 1, v);
  EXPECT_DOUBLE_EQ(v[0], 2.5);
  EXPECT_DOUBLE_EQ(v[1], 0.0);
  TimeSignal({step}).Evaluate(2.0, 0, v);
  EXPECT_DOUBLE_EQ(v[0], 1.25);  // symmetric: half-way at the midpoint
}

TEST(TimeSignal, ValueMatchesEvaluate) {
  const TimeSignal yd = TimeSignal::PaperReference(1.5, 0.7, 3.0);
  for (double t : {0.0, 0.9, 5.1}) {
    double v;
    yd.Evaluate(t, 0, &v);
    EXPECT_DOUBLE_EQ(yd.Value(t), v);
  }
}

TEST(Disturbance, PaperD2) {
  StateTerm c;
  c.kind = StateTerm::Kind::kCos;
  c.state = 0;
  c.amplitude = 1.0;
  c.omega = 5.0;
  const Disturbance d2(TimeSignal::Constant(2.0), {c});
  const double x[4] = {0.3, 0, 0, 0};
  EXPECT_DOUBLE_EQ(d2.Value(7.0, x), 2.0 + std::cos(1.5));
  EXPECT_EQ(d2.MaxStateIndex(), 0);
}

}  // namespace
}  // namespace bstune

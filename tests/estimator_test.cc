// The Kalman filter on the lateral model (83): its covariance against the discrete Riccati
// equation solved another way, delayed frames fused at their capture time, the speed grid.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <numbers>

#include "bstune/control/lateral_kalman.h"
#include "bstune/control/riccati.h"
#include "bstune/io/vehicle_io.h"
#include "bstune/vehicle/vehicle.h"
#include "test_support.h"

namespace bstune {
namespace {

using Mat = Eigen::Matrix<double, 5, 5, Eigen::RowMajor>;

VehicleParams SedanParams() {
  return LoadVehicle(testing::Source("tuning/vehicles/c_class_sedan.json"));
}

LateralKalmanConfig SedanFilter(double vx) {
  LateralKalmanConfig c;
  c.model = LateralErrorCoefficients(SedanParams(), vx);
  c.brake_lag_s = 0.08;
  return c;
}

// The filter's Riccati equation X = A X Aᵀ − A X Hᵀ (H X Hᵀ + R)⁻¹ H X Aᵀ + Q by structured
// doubling on its dual (the LQR's solver), not by the filter's own recursion.
Eigen::MatrixXd SolveFilterDare(const Eigen::MatrixXd& A, const Eigen::MatrixXd& H,
                                const Eigen::MatrixXd& R, const Eigen::MatrixXd& Q) {
  return SolveDiscreteRiccati(A.transpose(), H.transpose() * R.inverse() * H, Q);
}

TEST(LateralKalman, SteadyStateCovarianceIsTheDareSolution) {
  // A frame at every sample without latency: the filter is the textbook one, and its covariance
  // after the updates converges to the posterior of the Riccati equation's solution.
  LateralKalmanConfig c = SedanFilter(22.2);
  c.follow_speed = false;
  c.frame_every = 1;
  c.frame_latency = 0;
  const LateralKalman kf(c);
  Mat A, Q;
  Eigen::Matrix<double, 5, 3, Eigen::RowMajor> B;
  kf.ModelAt(22.2, A.data(), B.data(), Q.data());
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(4, 5);
  H(0, 3) = 1.0;  // gyro
  double d[3];
  Eigen::Matrix<double, 5, 1> ha;
  kf.AccelerometerRows(22.2, ha.data(), d);
  H.row(1) = ha.transpose();
  H(2, 0) = 1.0;  // frame e1
  H(3, 2) = 1.0;  // frame e3
  Eigen::MatrixXd R = Eigen::MatrixXd::Zero(4, 4);
  R(0, 0) = kf.gyro_variance();
  R(1, 1) = kf.ay_variance();
  R(2, 2) = kf.frame_variance()[0];
  R(3, 3) = kf.frame_variance()[1];
  const Eigen::MatrixXd X = SolveFilterDare(A, H, R, Q);
  const Eigen::MatrixXd S = H * X * H.transpose() + R;
  const Eigen::MatrixXd posterior = X - X * H.transpose() * S.inverse() * H * X;

  LateralKalman::State st;
  kf.Reset(&st);
  LateralKalman::Sample in;
  in.speed = 22.2;
  in.capture = in.deliver = in.frame_valid = true;
  LateralKalman::Estimate est;
  for (int k = 0; k < 20000; ++k) kf.Step(in, &st, &est);
  const Eigen::Map<const Mat> P(st.P.data());
  for (int i = 0; i < 5; ++i) {
    for (int j = 0; j < 5; ++j) {
      const double scale = std::sqrt(posterior(i, i) * posterior(j, j));
      EXPECT_NEAR(P(i, j), posterior(i, j), 1e-7 * scale) << "P(" << i << "," << j << ")";
    }
  }
  EXPECT_EQ(st.updates_skipped, 0);
  // And the Riccati solution is the prior: one more prediction from the posterior gives it back.
  const Eigen::MatrixXd prior = A * P * A.transpose() + Q;
  EXPECT_LT((prior - X).norm(), 1e-7 * X.norm());
}

// The truth: the filter's own discrete model, exact measurements, frames captured every 50
// samples and delivered 50 samples later, excited by ψ̇_des and F; returns the largest |e₁ − ê₁|
// over the last second.
double DelayedFrameError(int told_latency) {
  LateralKalmanConfig c = SedanFilter(22.2);
  c.follow_speed = false;
  c.frame_latency = told_latency;
  const LateralKalman kf(c);
  Mat A, Q;
  Eigen::Matrix<double, 5, 3, Eigen::RowMajor> B;
  kf.ModelAt(22.2, A.data(), B.data(), Q.data());
  Eigen::Matrix<double, 5, 1> ha;
  double d[3];
  kf.AccelerometerRows(22.2, ha.data(), d);
  LateralKalman::State st;
  kf.Reset(&st);
  Eigen::Matrix<double, 5, 1> x = Eigen::Matrix<double, 5, 1>::Zero();
  x(0) = 0.3;  // the car starts off the centre; the filter does not know
  std::vector<double> e1_hist, e3_hist;
  double u_prev = 0.0, worst = 0.0;
  const int latency = 50;
  for (int k = 0; k < 10000; ++k) {
    const double t = k * 1e-3;
    const double delta = 0.0;  // (δ goes through the steering filter, which lags a moving δ)
    const double psi_des = 0.03 * std::sin(2 * std::numbers::pi * 0.15 * t + 1.0);
    const double F = 800 * std::sin(2 * std::numbers::pi * 0.7 * t);
    e1_hist.push_back(x(0));
    e3_hist.push_back(x(2));
    LateralKalman::Sample in;
    in.speed = 22.2;
    in.delta = delta;
    in.psi_dot_des = psi_des;
    in.yaw_rate = x(3) + psi_des;
    in.ay = ha.dot(x) + d[0] * delta + d[1] * psi_des;
    in.force_cmd_prev = u_prev;
    in.capture = k % 50 == 0;
    const int captured = k - latency;
    in.deliver = captured >= 0 && captured % 50 == 0 && told_latency == latency;
    if (told_latency != latency) {  // told 0: the same frames, taken as fresh on arrival
      in.capture = in.deliver = captured >= 0 && captured % 50 == 0;
    }
    in.frame_valid = in.deliver;
    if (in.deliver) {
      in.e1_frame = e1_hist[static_cast<size_t>(captured)];
      in.e3_frame = e3_hist[static_cast<size_t>(captured)];
    }
    LateralKalman::Estimate est;
    kf.Step(in, &st, &est);
    if (t >= 9.0) worst = std::max(worst, std::abs(est.x[0] - x(0)));
    const Eigen::Vector3d u(delta, psi_des, F);
    x = A * x + B * u;
    u_prev = F;
  }
  return worst;
}

TEST(LateralKalman, DelayedFramesAreFusedAtTheirCaptureTime) {
  // Without noise and with the model exact, the estimate converges to the truth despite the
  // 50 ms latency; a filter that takes the same frames as fresh keeps a lag error.
  const double fused = DelayedFrameError(50);
  const double as_fresh = DelayedFrameError(0);
  EXPECT_LT(fused, 1e-6);
  EXPECT_GT(as_fresh, 100 * fused);
  EXPECT_GT(as_fresh, 1e-4);
}

TEST(LateralKalman, TheSpeedGridMatchesTheModelAtThatSpeed) {
  // Interpolated between grid speeds, the discrete model stays within 1e-5 (relative to its
  // entries' scale) of the one built at that speed; on a grid speed it is the same.
  const LateralKalman grid(SedanFilter(22.2));
  for (double v : {12.0, 16.7, 22.2, 33.3}) {
    LateralKalmanConfig at = SedanFilter(22.2);
    at.model = LateralErrorCoefficients(SedanParams(), v);
    at.follow_speed = false;
    const LateralKalman fixed(at);
    Mat A1, A2, Q1, Q2;
    Eigen::Matrix<double, 5, 3, Eigen::RowMajor> B1, B2;
    grid.ModelAt(v, A1.data(), B1.data(), Q1.data());
    fixed.ModelAt(v, A2.data(), B2.data(), Q2.data());
    EXPECT_LT((A1 - A2).norm(), 1e-5 * A2.norm()) << v;
    EXPECT_LT((B1 - B2).norm(), 1e-5 * B2.norm()) << v;
    EXPECT_LT((Q1 - Q2).norm(), 1e-3 * Q2.norm()) << v;
  }
}

TEST(LateralKalman, InvalidConfigNamesTheField) {
  LateralKalmanConfig c = SedanFilter(22.2);
  c.ay_std = 0.0;
  testing::ExpectConfigError([&] { LateralKalman kf(c); }, "ay_std");
  c = SedanFilter(22.2);
  c.frame_latency = 400;
  testing::ExpectConfigError([&] { LateralKalman kf(c); }, "latency");
  c = SedanFilter(22.2);
  c.q_scale = -1;
  testing::ExpectConfigError([&] { LateralKalman kf(c); }, "q_scale");
}

TEST(LateralKalman, NonFiniteMeasurementsAreSkippedNotPropagated) {
  const LateralKalman kf(SedanFilter(22.2));
  LateralKalman::State st;
  kf.Reset(&st);
  LateralKalman::Sample in;
  in.speed = 22.2;
  in.yaw_rate = std::numeric_limits<double>::quiet_NaN();
  LateralKalman::Estimate est;
  for (int k = 0; k < 100; ++k) kf.Step(in, &st, &est);
  for (double v : est.x) EXPECT_TRUE(std::isfinite(v));
  EXPECT_EQ(st.updates_skipped, 100);
}

// Scales set on a run's state (a tuning candidate's) are the config's scales: the same bits, and
// only their ratio matters in steady state (K is invariant when Q and R scale together).
TEST(LateralKalman, ARunsScalesEqualTheConfigsAndOnlyTheirRatioSettles) {
  LateralKalmanConfig c = SedanFilter(22.2);
  const LateralKalman base(c);
  c.q_scale = 4.0;
  c.r_scale = 0.5;
  const LateralKalman scaled(c);
  c.q_scale = 8.0;
  c.r_scale = 1.0;
  const LateralKalman doubled(c);
  LateralKalman::State a, b, d;
  base.Reset(&a);
  LateralKalman::SetScales(&a, 4.0, 0.5);
  scaled.Reset(&b);
  doubled.Reset(&d);
  LateralKalman::Estimate ea, eb, ed;
  for (int k = 0; k < 20000; ++k) {
    LateralKalman::Sample in;
    in.speed = 22.2;
    in.delta = 0.01 * std::sin(1e-3 * k);
    in.yaw_rate = 0.02 * std::sin(2e-3 * k);
    in.ay = 0.3 * std::cos(1.5e-3 * k);
    in.force_cmd_prev = 200.0 * std::sin(3e-3 * k);
    in.capture = k % 50 == 0;
    in.deliver = k % 50 == c.frame_latency % 50 && k >= c.frame_latency;
    in.frame_valid = true;
    in.e1_frame = 0.1 * std::sin(1e-3 * k);
    in.e3_frame = 0.01 * std::cos(1e-3 * k);
    base.Step(in, &a, &ea);
    scaled.Step(in, &b, &eb);
    doubled.Step(in, &d, &ed);
    ASSERT_EQ(ea.x, eb.x) << k;
  }
  EXPECT_EQ(a.P, b.P);
  // Q × 2 and R × 2 against the first: the same estimate once the start's P is forgotten.
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(ed.x[i], eb.x[i], 1e-6 * (1.0 + std::abs(eb.x[i])));
  EXPECT_NEAR(d.P[0], 2.0 * b.P[0], 1e-6 * b.P[0]);
  // NaN keeps the config's.
  LateralKalman::SetScales(&d, std::numeric_limits<double>::quiet_NaN(), 3.0);
  EXPECT_EQ(d.q_scale, 8.0);
  EXPECT_EQ(d.r_scale, 3.0);
}

}  // namespace
}  // namespace bstune

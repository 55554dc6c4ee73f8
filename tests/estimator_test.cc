// The Kalman filter on the lateral model (83): its covariance against the discrete Riccati
// equation solved another way, delayed frames fused at their capture time, the speed grid.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <limits>
#include <numbers>
#include <random>
#include <tuple>
#include <vector>

#include "bstune/control/lateral_kalman.h"
#include "bstune/control/riccati.h"
#include "bstune/io/vehicle_io.h"
#include "bstune/vehicle/sensors.h"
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

// The filter's step as it was first written, on Eigen's fixed-size products (the order of every
// sum is Eigen 3.4's), kept as the reference its lane form (lateral_kalman_step.h) must match bit
// for bit.
void EigenReferenceStep(const LateralKalman& kf, const LateralKalman::Sample& in,
                        LateralKalman::State* s, LateralKalman::Estimate* out) {
  constexpr int N = LateralKalman::kStates;
  constexpr int U = LateralKalman::kInputs;
  using Mat = Eigen::Matrix<double, N, N, Eigen::RowMajor>;
  using InMat = Eigen::Matrix<double, N, U, Eigen::RowMajor>;
  using Vec = Eigen::Matrix<double, N, 1>;
  using State = LateralKalman::State;
  const LateralKalmanConfig& c = kf.config();
  const LateralKalmanConstantsT<double>& k = kf.constants();
  const double T = c.period_s;
  const double r_steer = s->r_scale * k.r_steer;
  // The steering filter: δ, δ̇ with white δ̈ (density q), δ measured.
  {
    double& d = s->steer[0];
    double& dd = s->steer[1];
    double& p00 = s->steer_P[0];
    double& p01 = s->steer_P[1];
    double& p11 = s->steer_P[2];
    if (s->k == 0) {
      d = std::isfinite(in.delta) ? in.delta : 0.0;
      dd = 0.0;
      p00 = r_steer, p01 = 0.0, p11 = 0.01;
    } else {
      d += T * dd;
      const double n00 = p00 + T * (2.0 * p01 + T * p11) + s->q_scale * k.steer_q[0];
      const double n01 = p01 + T * p11 + s->q_scale * k.steer_q[1];
      const double n11 = p11 + s->q_scale * k.steer_q[2];
      p00 = n00, p01 = n01, p11 = n11;
      const double S = p00 + r_steer;
      const double nu = in.delta - d;
      if (S > 0.0 && std::isfinite(S) && std::isfinite(nu)) {
        const double k0 = p00 / S, k1 = p01 / S;
        d += k0 * nu;
        dd += k1 * nu;
        p11 -= k1 * p01;
        p01 -= k0 * p01;
        p00 -= k0 * p00;
      } else {
        s->updates_skipped += 1.0;
      }
    }
  }
  const double delta = s->steer[0];
  Eigen::Map<Vec> x(s->x.data());
  Eigen::Map<Mat> P(s->P.data());
  if (s->k == 0) {
    if (std::isfinite(in.speed) && in.speed > 0.0) s->speed = in.speed;
  } else if (std::isfinite(in.speed)) {
    s->speed += k.speed_alpha * (in.speed - s->speed);
  }
  const double v = c.follow_speed ? std::clamp(s->speed, c.speed_min, c.speed_max) : c.model.vx;

  // Prediction over the period that ends now, with its held inputs.
  if (s->k > 0) {
    Mat A, Q;
    InMat B;
    kf.Interpolate(v, A.data(), B.data(), Q.data());
    const Eigen::Vector3d u(s->u_prev[0], s->u_prev[1], in.force_cmd_prev);
    x = (A * x + B * u).eval();
    P = (A * P * A.transpose() + s->q_scale * Q).eval();
    for (State::Pending& p : s->pending) {
      if (p.capture < 0) continue;
      Eigen::Map<Mat> M(p.M.data());
      M = (A * M).eval();
    }
  }

  // A scalar measurement y = hᵀx + noise of variance r, with Ph = P h, hᵀx and hᵀM given.
  auto update = [&](const Vec& Ph, double hP_h, double hx, double y, double r, auto hM) {
    const double S = hP_h + r;
    const double nu = y - hx;
    if (!(S > 0.0) || !std::isfinite(S) || !std::isfinite(nu)) {
      s->updates_skipped += 1.0;
      return;
    }
    const Vec K = Ph / S;
    x += K * nu;
    P -= K * Ph.transpose();
    for (State::Pending& p : s->pending) {
      if (p.capture < 0) continue;
      Eigen::Map<Mat> M(p.M.data());
      M -= K * hM(M);
    }
  };
  // The gyro measures e₄ alone (h = unit vector 4): P h is P's column, hᵀM M's row.
  {
    const Vec Ph = P.col(3);
    update(Ph, Ph(3), x(3), in.yaw_rate - in.psi_dot_des, s->r_scale * k.r_gyro,
           [](const Eigen::Map<Mat>& M) -> Eigen::Matrix<double, 1, N> { return M.row(3); });
  }
  Vec h_a;
  double d_a[U];
  kf.AccelerometerRows(v, h_a.data(), d_a);
  {
    const Vec Ph = P * h_a;
    update(Ph, h_a.dot(Ph), h_a.dot(x), in.ay - d_a[0] * delta - d_a[1] * in.psi_dot_des,
           s->r_scale * k.r_ay, [&](const Eigen::Map<Mat>& M) -> Eigen::Matrix<double, 1, N> {
             return h_a.transpose() * M;
           });
  }

  auto capture = [&] {
    State::Pending* slot = nullptr;
    for (State::Pending& p : s->pending) {
      if (p.capture < 0 && !slot) slot = &p;
    }
    if (!slot) {  // every slot in flight (cannot happen within Validate's bound): the oldest
      slot = &s->pending[0];
      for (State::Pending& p : s->pending) {
        if (p.capture < slot->capture) slot = &p;
      }
    }
    slot->capture = s->k;
    slot->x = s->x;
    slot->P = s->P;
    Eigen::Map<Mat>{slot->M.data()}.setIdentity();
  };
  auto deliver = [&] {
    const long captured = s->k - c.frame_latency;
    for (State::Pending& p : s->pending) {
      if (p.capture != captured) continue;
      p.capture = -1;
      if (!in.frame_valid || !std::isfinite(in.e1_frame) || !std::isfinite(in.e3_frame)) return;
      const Eigen::Map<const Mat> Ps(p.P.data());
      const Eigen::Map<const Mat> M(p.M.data());
      Eigen::Matrix<double, N, 2> PsH;
      PsH.col(0) = Ps.col(0);
      PsH.col(1) = Ps.col(2);
      Eigen::Matrix2d S;
      S << Ps(0, 0) + s->r_scale * k.r_frame[0], Ps(0, 2), Ps(2, 0),
          Ps(2, 2) + s->r_scale * k.r_frame[1];
      const double det = S.determinant();
      if (!(det > 0.0) || !std::isfinite(det) || !(S(0, 0) > 0.0)) {
        s->updates_skipped += 1.0;
        return;
      }
      const Eigen::Vector2d nu(in.e1_frame - p.x[0], in.e3_frame - p.x[2]);
      const Eigen::Matrix<double, N, 2> MPsH = M * PsH;
      const Eigen::Matrix<double, N, 2> K = MPsH * S.inverse();
      x += K * nu;
      P -= K * MPsH.transpose();
      return;
    }
  };
  if (c.frame_latency == 0) {
    if (in.capture) capture();
    if (in.deliver) deliver();
  } else {
    if (in.deliver) deliver();
    if (in.capture) capture();
  }
  P = (0.5 * (P + P.transpose())).eval();

  s->u_prev[0] = delta;
  s->u_prev[1] = in.psi_dot_des;
  ++s->k;
  out->x = s->x;
  out->delta = delta;
  out->delta_dot = s->steer[1];
  out->psi_ddot_des = std::isfinite(in.kappa_rate) ? v * v * in.kappa_rate : 0.0;
}

// Both forms from the same state, sample by sample, every field compared bit for bit.
void ExpectSameState(const LateralKalman::State& a, const LateralKalman::State& b, long k) {
  auto same = [&](double x, double y, const char* what, size_t i) {
    if (std::isnan(x) && std::isnan(y)) return;
    ASSERT_EQ(std::bit_cast<uint64_t>(x), std::bit_cast<uint64_t>(y))
        << what << "[" << i << "] at sample " << k << ": " << x << " against " << y;
  };
  for (size_t i = 0; i < 5; ++i) same(a.x[i], b.x[i], "x", i);
  for (size_t i = 0; i < 25; ++i) same(a.P[i], b.P[i], "P", i);
  same(a.speed, b.speed, "speed", 0);
  for (size_t i = 0; i < 2; ++i) same(a.steer[i], b.steer[i], "steer", i);
  for (size_t i = 0; i < 3; ++i) same(a.steer_P[i], b.steer_P[i], "steer_P", i);
  same(a.updates_skipped, b.updates_skipped, "updates_skipped", 0);
  ASSERT_EQ(a.k, b.k);
  for (size_t j = 0; j < a.pending.size(); ++j) {
    ASSERT_EQ(a.pending[j].capture, b.pending[j].capture) << j;
    if (a.pending[j].capture < 0) continue;
    for (size_t i = 0; i < 25; ++i) {
      same(a.pending[j].M[i], b.pending[j].M[i], "M", i);
      same(a.pending[j].P[i], b.pending[j].P[i], "P_s", i);
    }
  }
}

TEST(LateralKalman, TheLaneFormIsTheEigenFormBitForBit) {
  struct Case {
    bool follow;
    int frame_every, latency;
    double lag;
  };
  std::mt19937_64 gen(7);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (const Case& cs :
       {Case{true, 50, 50, 0.08}, Case{false, 50, 50, 0.08}, Case{true, 20, 45, 0.0},
        Case{true, 1, 0, 0.08}, Case{true, 10, 0, 0.05}}) {
    SCOPED_TRACE(std::to_string(cs.frame_every) + " / " + std::to_string(cs.latency));
    LateralKalmanConfig c = SedanFilter(22.2);
    c.follow_speed = cs.follow;
    c.frame_every = cs.frame_every;
    c.frame_latency = cs.latency;
    c.brake_lag_s = cs.lag;
    const LateralKalman kf(c);
    LateralKalman::State a, b;
    kf.Reset(&a);
    LateralKalman::SetScales(&a, 0.3 + 3 * unit(gen), 0.3 + 3 * unit(gen));
    b = a;
    double speed = 22.2, e1 = 0.5, e3 = 0.01;
    for (long k = 0; k < 4000; ++k) {
      LateralKalman::Sample in;
      speed += 0.05 * (unit(gen) - 0.5) - 0.002;
      in.speed = speed + 0.05 * (unit(gen) - 0.5);
      in.delta = 0.02 * std::sin(0.003 * k) + 2e-4 * (unit(gen) - 0.5);
      in.psi_dot_des = 0.02 * (unit(gen) - 0.5);
      in.yaw_rate = in.psi_dot_des + 0.05 * std::sin(0.002 * k) + 0.002 * (unit(gen) - 0.5);
      in.ay = 2.0 * std::sin(0.002 * k) + 0.05 * (unit(gen) - 0.5);
      in.kappa_rate = 1e-5 * (unit(gen) - 0.5);
      in.force_cmd_prev = 4000.0 * (unit(gen) - 0.5);
      e1 += 0.001 * (unit(gen) - 0.5);
      e3 += 1e-4 * (unit(gen) - 0.5);
      in.capture = k % cs.frame_every == 0;
      in.deliver = k >= cs.latency && (k - cs.latency) % cs.frame_every == 0;
      in.frame_valid = unit(gen) > 0.1;
      in.e1_frame = e1 + 0.02 * (unit(gen) - 0.5);
      in.e3_frame = e3 + 0.002 * (unit(gen) - 0.5);
      // Readings a sensor can give: a lost one (NaN), an overflow (inf).
      const double r = unit(gen);
      if (r < 0.01) {
        in.speed = kNaN;
      } else if (r < 0.02) {
        in.yaw_rate = std::numeric_limits<double>::infinity();
      } else if (r < 0.03) {
        in.ay = kNaN;
      } else if (r < 0.04) {
        in.delta = kNaN;
      } else if (r < 0.05) {
        in.e1_frame = kNaN;
      } else if (r < 0.06) {
        in.kappa_rate = kNaN;
      }
      LateralKalman::Estimate ea, eb;
      EigenReferenceStep(kf, in, &a, &ea);
      kf.Step(in, &b, &eb);
      ExpectSameState(a, b, k);
      if (::testing::Test::HasFatalFailure()) return;
      for (size_t i = 0; i < 5; ++i) {
        ASSERT_EQ(std::bit_cast<uint64_t>(ea.x[i]), std::bit_cast<uint64_t>(eb.x[i])) << k;
      }
      ASSERT_EQ(std::bit_cast<uint64_t>(ea.delta), std::bit_cast<uint64_t>(eb.delta));
      ASSERT_EQ(std::bit_cast<uint64_t>(ea.delta_dot), std::bit_cast<uint64_t>(eb.delta_dot));
      ASSERT_EQ(std::bit_cast<uint64_t>(ea.psi_ddot_des), std::bit_cast<uint64_t>(eb.psi_ddot_des));
    }
    EXPECT_GT(b.updates_skipped, 0.0);  // the skipped updates were reached
  }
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

// Filters whose grids have the same inputs share one grid through a store (the vehicle's
// sensors': a bench builds a filter per run); a filter of another model, brake lag or grid has its
// own; a grid is rebuilt once no filter holds it, with the same bits; the scales and measurement
// noise do not enter it. Without a store (bstune::control keeps none) each filter has its own.
TEST(LateralKalman, FiltersOfOneModelShareTheirGridAndOthersDoNot) {
  auto rows = [](const LateralKalman& kf) {
    const double *r0 = nullptr, *r1 = nullptr;
    double f = 0.0;
    kf.InterpolationRows(20.0, &r0, &r1, &f);
    return r0;
  };
  auto values = [](const LateralKalman& kf) {
    Mat A, Q;
    Eigen::Matrix<double, 5, 3, Eigen::RowMajor> B;
    kf.ModelAt(20.0, A.data(), B.data(), Q.data());
    return std::make_tuple(A, B, Q);
  };
  LateralKalmanConfig c = SedanFilter(22.2);
  std::tuple<Mat, Eigen::Matrix<double, 5, 3, Eigen::RowMajor>, Mat> first_values;
  LateralKalmanGridStore* store = &SharedKalmanGrids();
  {
    const LateralKalman a(c, store);
    LateralKalmanConfig noise = c;
    noise.q_scale = 3.0;
    noise.ay_std = 0.1;
    noise.initial_std[0] = 2.0;
    const LateralKalman b(noise, store);
    EXPECT_EQ(rows(a), rows(b));
    const LateralKalman alone(c);
    EXPECT_NE(rows(alone), rows(a));
    EXPECT_EQ(std::memcmp(rows(alone), rows(a), sizeof(double) * LateralKalman::kGridRow), 0);
    first_values = values(a);
    for (auto edit : std::vector<std::function<void(LateralKalmanConfig*)>>{
             [](LateralKalmanConfig* k) { k->brake_lag_s = 0.1; },
             [](LateralKalmanConfig* k) { k->model = LateralErrorCoefficients(SedanParams(), 30); },
             [](LateralKalmanConfig* k) { k->speed_step = 0.5; },
             [](LateralKalmanConfig* k) { k->d1_std = 0.02; },
             [](LateralKalmanConfig* k) { k->follow_speed = false; }}) {
      LateralKalmanConfig other = c;
      edit(&other);
      const LateralKalman o(other, store);
      EXPECT_NE(rows(o), rows(a));
    }
  }
  const LateralKalman again(c, store);  // the first grid expired with its filters
  const auto [A, B, Q] = values(again);
  const auto& [A0, B0, Q0] = first_values;
  EXPECT_EQ(std::memcmp(A.data(), A0.data(), sizeof(double) * 25), 0);
  EXPECT_EQ(std::memcmp(B.data(), B0.data(), sizeof(double) * 15), 0);
  EXPECT_EQ(std::memcmp(Q.data(), Q0.data(), sizeof(double) * 25), 0);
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

#include "bstune/control/lateral_kalman.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <string>
#include <unsupported/Eigen/MatrixFunctions>

#include "bstune/common.h"

namespace bstune {

namespace {

constexpr int N = LateralKalman::kStates;
constexpr int U = LateralKalman::kInputs;
using Mat = Eigen::Matrix<double, N, N, Eigen::RowMajor>;
using InMat = Eigen::Matrix<double, N, U, Eigen::RowMajor>;
using Vec = Eigen::Matrix<double, N, 1>;

void Require(bool ok, const char* field, const char* what) {
  if (!ok) throw ConfigError("", field, what);
}

// The continuous model at coefficients c (kNames order) and brake lag tau.
void Continuous(const double* c, double tau, Mat* A, InMat* B) {
  using L = LateralCoefficients;
  A->setZero();
  B->setZero();
  (*A)(0, 1) = 1.0;
  (*A)(1, 1) = c[L::kA22], (*A)(1, 2) = c[L::kA23], (*A)(1, 3) = c[L::kA24];
  (*A)(2, 3) = 1.0;
  (*A)(3, 1) = c[L::kA42], (*A)(3, 2) = c[L::kA43], (*A)(3, 3) = c[L::kA44];
  (*B)(1, 0) = c[L::kBd2], (*B)(1, 1) = c[L::kBw2];
  (*B)(3, 0) = c[L::kBd4], (*B)(3, 1) = c[L::kBw4];
  if (tau > 0.0) {
    (*A)(3, 4) = c[L::kBF4];
    (*A)(4, 4) = -1.0 / tau;
    (*B)(4, 2) = 1.0 / tau;
  } else {
    (*B)(3, 2) = c[L::kBF4];  // F is the command itself
  }
}

}  // namespace

void LateralKalmanConfig::Validate() const {
  const std::array<double, LateralCoefficients::kCount> c = model.Values();
  for (size_t i = 0; i < c.size(); ++i) {
    Require(std::isfinite(c[i]), LateralCoefficients::kNames[i], "not finite");
  }
  Require(std::isfinite(model.vx) && model.vx > 0.0, "model speed", "must be finite and > 0");
  Require(std::isfinite(brake_lag_s) && brake_lag_s >= 0.0, "brake_lag_s",
          "must be finite and >= 0");
  Require(std::isfinite(period_s) && period_s > 0.0, "period_s", "must be finite and > 0");
  Require(frame_every >= 1, "frame_every", "must be >= 1");
  Require(frame_latency >= 0, "frame_latency", "must be >= 0");
  Require(frame_latency / frame_every + 2 <= LateralKalman::kPending, "camera.latency_s",
          "too many frames in flight for the filter (latency / frame period + 2 > 6)");
  auto positive = [](double v, const char* field) {
    Require(std::isfinite(v) && v > 0.0, field, "must be finite and > 0");
  };
  positive(yaw_rate_std, "yaw_rate_std");
  positive(ay_std, "ay_std");
  positive(e1_frame_std, "e1_frame_std");
  positive(e3_frame_std, "e3_frame_std");
  positive(steering_std, "steering_std");
  auto nonneg = [](double v, const char* field) {
    Require(std::isfinite(v) && v >= 0.0, field, "must be finite and >= 0");
  };
  nonneg(d1_std, "process_noise.d1");
  nonneg(d2_std, "process_noise.d2");
  nonneg(force_std, "process_noise.force");
  nonneg(steering_accel_std, "process_noise.steering");
  positive(q_scale, "q_scale");
  positive(r_scale, "r_scale");
  for (double v : initial_std) positive(v, "initial_std");
  nonneg(speed_filter_s, "speed_filter_s");
  Require(std::isfinite(speed_min) && speed_min > 0.0, "speed_min", "must be finite and > 0");
  Require(std::isfinite(speed_max) && speed_max > speed_min, "speed_max",
          "must be finite and > speed_min");
  Require(std::isfinite(speed_step) && speed_step > 0.0 &&
              (speed_max - speed_min) / speed_step + 1.0 <= LateralKalman::kMaxGrid,
          "speed_step", "must be > 0, with at most 4096 grid speeds");
}

LateralKalman::LateralKalman(const LateralKalmanConfig& config) : config_(config) {
  config_.Validate();
  const LateralKalmanConfig& c = config_;
  const double T = c.period_s;
  grid_points_ = static_cast<int>(std::floor((c.speed_max - c.speed_min) / c.speed_step)) + 1;
  if (!c.follow_speed) grid_points_ = 1;
  grid_.assign(static_cast<size_t>(grid_points_) * kGridRow, 0.0);
  const std::array<double, LateralCoefficients::kCount> ref = c.model.Values();
  Mat Qc = Mat::Zero();
  Qc(1, 1) = c.d1_std * c.d1_std;
  Qc(3, 3) = c.d2_std * c.d2_std;
  Qc(4, 4) = c.force_std * c.force_std;
  for (int g = 0; g < grid_points_; ++g) {
    const double v = c.follow_speed ? c.speed_min + g * c.speed_step : c.model.vx;
    std::array<double, LateralCoefficients::kCount> coeff{};
    LateralCoefficientsAtSpeed(ref.data(), c.model.vx, v, coeff.data());
    Mat A;
    InMat B;
    Continuous(coeff.data(), c.brake_lag_s, &A, &B);
    // Zero-order hold: exp([[A, B], [0, 0]] T).
    Eigen::MatrixXd Z = Eigen::MatrixXd::Zero(N + U, N + U);
    Z.topLeftCorner(N, N) = A * T;
    Z.topRightCorner(N, U) = B * T;
    const Eigen::MatrixXd E = Z.exp();
    Mat Ad = E.topLeftCorner(N, N);
    InMat Bd = E.topRightCorner(N, U);
    if (!(c.brake_lag_s > 0.0)) {  // F holds the last command
      Ad.row(4).setZero();
      Bd.row(4).setZero();
      Bd(4, 2) = 1.0;
    }
    // Van Loan: exp([[−A, Qc], [0, Aᵀ]] T) = [[·, Φ⁻¹Q_d], [0, Φᵀ]], Q_d = Φ (Φ⁻¹Q_d).
    Eigen::MatrixXd V = Eigen::MatrixXd::Zero(2 * N, 2 * N);
    V.topLeftCorner(N, N) = -A * T;
    V.topRightCorner(N, N) = Qc * T;
    V.bottomRightCorner(N, N) = A.transpose() * T;
    const Eigen::MatrixXd W = V.exp();
    const Eigen::MatrixXd Phi_t = W.bottomRightCorner(N, N);
    Mat Qd = Phi_t.transpose() * W.topRightCorner(N, N);
    Qd = 0.5 * (Qd + Qd.transpose()).eval();
    double* row = &grid_[static_cast<size_t>(g) * kGridRow];
    Eigen::Map<Mat>{row} = Ad;
    Eigen::Map<InMat>{row + N* N} = Bd;
    Eigen::Map<Mat>{row + N* N + N* U} = Qd;
    if (!(Ad.allFinite() && Bd.allFinite() && Qd.allFinite())) {
      throw ConfigError("", "estimator",
                        "the discrete model is not finite at " + std::to_string(v) + " m/s");
    }
  }
  r_gyro_ = c.yaw_rate_std * c.yaw_rate_std;
  r_ay_ = c.ay_std * c.ay_std;
  r_steer_ = c.steering_std * c.steering_std;
  // The steering filter's discrete process noise: white δ̈ of density q over a period.
  const double q = c.steering_accel_std * c.steering_accel_std;
  steer_q_ = {q * T * T * T / 3.0, q * T * T / 2.0, q * T};
  reference_ = c.model.Values();
  r_frame_ = {c.e1_frame_std * c.e1_frame_std, c.e3_frame_std * c.e3_frame_std};
  speed_alpha_ = c.speed_filter_s > 0.0 ? 1.0 - std::exp(-T / c.speed_filter_s) : 1.0;
}

void LateralKalman::Reset(State* s) const noexcept {
  *s = State{};  // zeros, every pending frame slot free
  for (int i = 0; i < N; ++i) s->P[i * N + i] = config_.initial_std[i] * config_.initial_std[i];
  s->speed = config_.model.vx;
  s->q_scale = config_.q_scale;
  s->r_scale = config_.r_scale;
}

void LateralKalman::SetScales(State* s, double q_scale, double r_scale) noexcept {
  if (!std::isnan(q_scale)) s->q_scale = q_scale;
  if (!std::isnan(r_scale)) s->r_scale = r_scale;
}

void LateralKalman::ModelAt(double v, double* A, double* B, double* Q) const noexcept {
  Interpolate(v, A, B, Q);
  for (int i = 0; i < N * N; ++i) Q[i] *= config_.q_scale;
}

void LateralKalman::Interpolate(double v, double* A, double* B, double* Q) const noexcept {
  int g0 = 0;
  double f = 0.0;
  if (grid_points_ > 1) {
    const double pos = std::clamp((v - config_.speed_min) / config_.speed_step, 0.0,
                                  static_cast<double>(grid_points_ - 1));
    g0 = std::min(static_cast<int>(pos), grid_points_ - 2);
    f = pos - g0;
    if (!std::isfinite(f)) g0 = 0, f = 0.0;
  }
  const double* r0 = &grid_[static_cast<size_t>(g0) * kGridRow];
  const double* r1 = grid_points_ > 1 ? r0 + kGridRow : r0;
  for (int i = 0; i < N * N; ++i) A[i] = r0[i] + f * (r1[i] - r0[i]);
  for (int i = 0; i < N * U; ++i) B[i] = r0[N * N + i] + f * (r1[N * N + i] - r0[N * N + i]);
  const int q = N * N + N * U;
  for (int i = 0; i < N * N; ++i) Q[i] = r0[q + i] + f * (r1[q + i] - r0[q + i]);
}

void LateralKalman::AccelerometerRows(double v, double* h, double* d) const noexcept {
  using L = LateralCoefficients;
  std::array<double, L::kCount> c{};
  LateralCoefficientsAtSpeed(reference_.data(), config_.model.vx, v, c.data());
  h[0] = 0.0, h[1] = c[L::kA22], h[2] = c[L::kA23], h[3] = c[L::kA24], h[4] = 0.0;
  d[0] = c[L::kBd2], d[1] = c[L::kBw2] + v, d[2] = 0.0;
}

void LateralKalman::Step(const Sample& in, State* s, Estimate* out) const noexcept {
  const LateralKalmanConfig& c = config_;
  const double T = c.period_s;
  const double r_steer = s->r_scale * r_steer_;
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
      const double n00 = p00 + T * (2.0 * p01 + T * p11) + s->q_scale * steer_q_[0];
      const double n01 = p01 + T * p11 + s->q_scale * steer_q_[1];
      const double n11 = p11 + s->q_scale * steer_q_[2];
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
        ++s->updates_skipped;
      }
    }
  }
  const double delta = s->steer[0];
  Eigen::Map<Vec> x(s->x.data());
  Eigen::Map<Mat> P(s->P.data());
  if (s->k == 0) {
    if (std::isfinite(in.speed) && in.speed > 0.0) s->speed = in.speed;
  } else if (std::isfinite(in.speed)) {
    s->speed += speed_alpha_ * (in.speed - s->speed);
  }
  const double v = c.follow_speed ? std::clamp(s->speed, c.speed_min, c.speed_max) : c.model.vx;

  // Prediction over the period that ends now, with its held inputs.
  if (s->k > 0) {
    Mat A, Q;
    InMat B;
    Interpolate(v, A.data(), B.data(), Q.data());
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
      ++s->updates_skipped;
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
    update(Ph, Ph(3), x(3), in.yaw_rate - in.psi_dot_des, s->r_scale * r_gyro_,
           [](const Eigen::Map<Mat>& M) -> Eigen::Matrix<double, 1, N> { return M.row(3); });
  }
  Vec h_a;
  double d_a[U];
  AccelerometerRows(v, h_a.data(), d_a);
  {
    const Vec Ph = P * h_a;
    update(Ph, h_a.dot(Ph), h_a.dot(x), in.ay - d_a[0] * delta - d_a[1] * in.psi_dot_des,
           s->r_scale * r_ay_, [&](const Eigen::Map<Mat>& M) -> Eigen::Matrix<double, 1, N> {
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
      S << Ps(0, 0) + s->r_scale * r_frame_[0], Ps(0, 2), Ps(2, 0),
          Ps(2, 2) + s->r_scale * r_frame_[1];
      const double det = S.determinant();
      if (!(det > 0.0) || !std::isfinite(det) || !(S(0, 0) > 0.0)) {
        ++s->updates_skipped;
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

}  // namespace bstune

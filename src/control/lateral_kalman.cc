#include "bstune/control/lateral_kalman.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <unsupported/Eigen/MatrixFunctions>

#include "bstune/common.h"
#include "lateral_kalman_body.h"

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

// The continuous model at coefficients c (kNames order) and brake lag tau: eq. (83)'s matrices
// (LateralErrorMatrices), with F the fifth state (Ḟ = (F_cmd − F)/τ) where there is a lag.
void Continuous(const double* c, double tau, Mat* A, InMat* B) {
  double A4[16], B4[12];
  LateralErrorMatrices(c, A4, B4);
  A->setZero();
  B->setZero();
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) (*A)(i, j) = A4[4 * i + j];
    for (int j = 0; j < U; ++j) (*B)(i, j) = B4[3 * i + j];
  }
  if (tau > 0.0) {
    (*A)(3, 4) = (*B)(3, 2);  // b_F4 acts through F
    (*B)(3, 2) = 0.0;
    (*A)(4, 4) = -1.0 / tau;
    (*B)(4, 2) = 1.0 / tau;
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

namespace {

// The discrete model and process noise on the speed grid (kGridRow doubles a speed).
std::shared_ptr<const std::vector<double>> BuildGrid(const LateralKalmanConfig& c,
                                                     int grid_points) {
  constexpr int kGridRow = LateralKalman::kGridRow;
  const double T = c.period_s;
  auto grid =
      std::make_shared<std::vector<double>>(static_cast<size_t>(grid_points) * kGridRow, 0.0);
  const std::array<double, LateralCoefficients::kCount> ref = c.model.Values();
  Mat Qc = Mat::Zero();
  Qc(1, 1) = c.d1_std * c.d1_std;
  Qc(3, 3) = c.d2_std * c.d2_std;
  Qc(4, 4) = c.force_std * c.force_std;
  for (int g = 0; g < grid_points; ++g) {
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
    double* row = &(*grid)[static_cast<size_t>(g) * kGridRow];
    Eigen::Map<Mat>{row} = Ad;
    Eigen::Map<InMat>{row + N* N} = Bd;
    Eigen::Map<Mat>{row + N* N + N* U} = Qd;
    if (!(Ad.allFinite() && Bd.allFinite() && Qd.allFinite())) {
      throw ConfigError("", "estimator",
                        "the discrete model is not finite at " + std::to_string(v) + " m/s");
    }
  }
  return grid;
}

// What BuildGrid reads of the config, bit for bit: a grid store's key.
std::string GridKey(const LateralKalmanConfig& c) {
  std::string key;
  for (double v : c.model.Values()) AppendKeyBytes(&key, v);
  for (double v : {c.model.vx, c.brake_lag_s, c.period_s, c.d1_std, c.d2_std, c.force_std,
                   c.speed_min, c.speed_max, c.speed_step}) {
    AppendKeyBytes(&key, v);
  }
  AppendKeyBytes(&key, c.follow_speed);
  return key;
}

}  // namespace

LateralKalman::LateralKalman(const LateralKalmanConfig& config, LateralKalmanGridStore* grids)
    : config_(config) {
  config_.Validate();
  const LateralKalmanConfig& c = config_;
  const double T = c.period_s;
  grid_points_ = static_cast<int>(std::floor((c.speed_max - c.speed_min) / c.speed_step)) + 1;
  if (!c.follow_speed) grid_points_ = 1;
  grid_ = grids ? grids->Get(GridKey(c), [&] { return BuildGrid(c, grid_points_); })
                : BuildGrid(c, grid_points_);
  // What Step reads besides the grid, at q_scale = r_scale = 1.
  LateralKalmanConstantsT<double>& k = constants_;
  k.speed_min = c.speed_min;
  k.speed_max = c.speed_max;
  k.model_vx = c.model.vx;
  k.speed_alpha = c.speed_filter_s > 0.0 ? 1.0 - std::exp(-T / c.speed_filter_s) : 1.0;
  k.r_gyro = c.yaw_rate_std * c.yaw_rate_std;
  k.r_ay = c.ay_std * c.ay_std;
  k.r_steer = c.steering_std * c.steering_std;
  k.r_frame = {c.e1_frame_std * c.e1_frame_std, c.e3_frame_std * c.e3_frame_std};
  // The steering filter's discrete process noise: white δ̈ of density q over a period.
  const double q = c.steering_accel_std * c.steering_accel_std;
  k.steer_q = {q * T * T * T / 3.0, q * T * T / 2.0, q * T};
  k.reference = c.model.Values();
  k.period_s = T;
  k.frame_latency = c.frame_latency;
  k.follow_speed = c.follow_speed;
}

void LateralKalman::Reset(State* s) const noexcept {
  *s = State{};                                         // zeros
  for (State::Pending& p : s->pending) p.capture = -1;  // every pending frame slot free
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

void LateralKalman::InterpolationRows(double v, const double** r0, const double** r1,
                                      double* f_out) const noexcept {
  int g0 = 0;
  double f = 0.0;
  if (grid_points_ > 1) {
    const double pos = std::clamp((v - config_.speed_min) / config_.speed_step, 0.0,
                                  static_cast<double>(grid_points_ - 1));
    g0 = std::min(static_cast<int>(pos), grid_points_ - 2);
    f = pos - g0;
    if (!std::isfinite(f)) g0 = 0, f = 0.0;
  }
  *r0 = grid_->data() + static_cast<size_t>(g0) * kGridRow;
  *r1 = grid_points_ > 1 ? *r0 + kGridRow : *r0;
  *f_out = f;
}

void LateralKalman::Interpolate(double v, double* A, double* B, double* Q) const noexcept {
  const double *r0 = nullptr, *r1 = nullptr;
  double f = 0.0;
  InterpolationRows(v, &r0, &r1, &f);
  one_run::InterpolateGrid(
      r0, f, [&](int i) { return r1[i] - r0[i]; }, A, B, Q);
}

void LateralKalman::AccelerometerRows(double v, double* h, double* d) const noexcept {
  using L = LateralCoefficients;
  std::array<double, L::kCount> c{};
  LateralCoefficientsAtSpeed(constants_.reference.data(), config_.model.vx, v, c.data());
  h[0] = 0.0, h[1] = c[L::kA22], h[2] = c[L::kA23], h[3] = c[L::kA24], h[4] = 0.0;
  d[0] = c[L::kBd2], d[1] = c[L::kBw2] + v, d[2] = 0.0;
}

void LateralKalman::Step(const Sample& in, State* s, Estimate* out) const noexcept {
  one_run::LateralKalmanStep<ScalarLaneOps>(
      constants_, [this](double v, double* A, double* B, double* Q) { Interpolate(v, A, B, Q); },
      in, s, out);
}

}  // namespace bstune

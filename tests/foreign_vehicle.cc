#include "foreign_vehicle.h"

#include <Eigen/Dense>
#include <unsupported/Eigen/MatrixFunctions>

#include <cmath>
#include <random>
#include <vector>

namespace bstune::testing {

namespace {

constexpr double kG = 9.81;

// State w = (e1, v_y, e2, r, F): lateral offset, lateral velocity (body frame), heading error,
// yaw rate, applied brake force; inputs u = (δ, F command). Straight road: ė1 = v_y + v_x e2,
// ė2 = r.
using State = Eigen::Matrix<double, 5, 1>;

struct Car {
  ForeignCar p;
  double vx, tau;
  double Bf = 0.0, Br = 0.0, Df = 0.0, Dr = 0.0;  // magic formula

  Car(const ForeignCar& car, double vx_in, double tau_in) : p(car), vx(vx_in), tau(tau_in) {
    const double L = p.lf + p.lr;
    Df = p.mu * p.m * kG * p.lr / L;
    Dr = p.mu * p.m * kG * p.lf / L;
    Bf = p.Cf / (p.C * Df);
    Br = p.Cr / (p.C * Dr);
  }
  double Tyre(double alpha, double B, double D, double Ca) const {
    if (!p.magic_formula) return Ca * alpha;
    const double x = B * alpha;
    return D * std::sin(p.C * std::atan(x - p.E * (x - std::atan(x))));
  }
  State Rhs(const State& w, double delta, double F_cmd) const {
    const double vy = w[1], r = w[3], F = tau > 0.0 ? w[4] : F_cmd;
    const double alpha_f = delta - (vy + p.lf * r) / vx;
    const double alpha_r = -(vy - p.lr * r) / vx;
    const double Fyf = Tyre(alpha_f, Bf, Df, p.Cf), Fyr = Tyre(alpha_r, Br, Dr, p.Cr);
    State d;
    d[0] = vy + vx * w[2];
    d[1] = (Fyf + Fyr) / p.m - vx * r;
    d[2] = r;
    d[3] = (p.lf * Fyf - p.lr * Fyr + 0.5 * p.tw * F) / p.Iz;
    d[4] = tau > 0.0 ? (F_cmd - F) / tau : 0.0;
    return d;
  }
  // The linear car's matrices (tyres at their slope); without lag the force is the command.
  void Linear(Eigen::Matrix<double, 5, 5>* A, Eigen::Matrix<double, 5, 2>* B) const {
    A->setZero();
    B->setZero();
    const double Cf = p.Cf, Cr = p.Cr, m = p.m, Iz = p.Iz, lf = p.lf, lr = p.lr;
    (*A)(0, 1) = 1.0;
    (*A)(0, 2) = vx;
    (*A)(1, 1) = -(Cf + Cr) / (m * vx);
    (*A)(1, 3) = (Cr * lr - Cf * lf) / (m * vx) - vx;
    (*A)(2, 3) = 1.0;
    (*A)(3, 1) = (Cr * lr - Cf * lf) / (Iz * vx);
    (*A)(3, 3) = -(Cf * lf * lf + Cr * lr * lr) / (Iz * vx);
    (*B)(1, 0) = Cf / m;
    (*B)(3, 0) = Cf * lf / Iz;
    if (tau > 0.0) {
      (*A)(3, 4) = 0.5 * p.tw / Iz;
      (*A)(4, 4) = -1.0 / tau;
      (*B)(4, 1) = 1.0 / tau;
    } else {
      (*B)(3, 1) = 0.5 * p.tw / Iz;
    }
  }
};

double Steering(double t, double a) {
  return a * (std::sin(1.3 * t) + 0.7 * std::sin(3.7 * t + 0.5) + 0.5 * std::sin(8.9 * t + 1.2) +
              0.3 * std::sin(0.4 * t));
}

}  // namespace

VehicleLog ForeignLog(const ForeignCar& car, const ForeignLogOptions& o, const std::string& path) {
  const double vx = o.speed_kmh / 3.6, period = 1.0 / o.rate_hz;
  const Car c(car, vx, o.brake_lag_s);
  std::mt19937_64 pulses(o.seed), noise(o.noise_seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  // The sample times: even, or each moved by up to ± jitter periods.
  const size_t n = static_cast<size_t>(std::llround(o.duration_s * o.rate_hz)) + 1;
  std::vector<double> t(n);
  for (size_t k = 0; k < n; ++k) {
    const double shift = k > 0 && o.jitter > 0.0 ? (2.0 * uniform(noise) - 1.0) * o.jitter : 0.0;
    t[k] = (static_cast<double>(k) + shift) * period;
  }
  // The braking command: held pulses of ± amplitude with dwells of 0.2 … 0.8 s.
  std::vector<double> F_cmd(n);
  double level = 0.0, until = 0.5;
  for (size_t k = 0; k < n; ++k) {
    while (t[k] >= until) {
      level = o.force_amplitude * (uniform(pulses) < 0.5 ? -1.0 : 1.0);
      until += 0.2 + 0.6 * uniform(pulses);
    }
    F_cmd[k] = level;
  }
  VehicleLog log;
  log.path = path;
  State w = State::Zero();
  Eigen::Matrix<double, 5, 5> A;
  Eigen::Matrix<double, 5, 2> B;
  c.Linear(&A, &B);
  const bool exact = o.delta_held && !car.magic_formula;
  for (size_t k = 0; k < n; ++k) {
    const double delta_k = Steering(t[k], o.delta_amplitude);
    // The log's row: the state at t_k, the inputs applied from t_k.
    log.t.push_back(t[k]);
    log.vx.push_back(vx);
    log.delta.push_back(delta_k + (o.delta_held ? 0.0 : o.delta_noise_std * normal(noise)));
    log.psi_dot_des.push_back(0.0);
    log.F_bs.push_back(F_cmd[k]);
    const double x[4] = {w[0], w[1] + vx * w[2], w[2], w[3]};
    for (int i = 0; i < 4; ++i) log.e[i].push_back(x[i] + o.noise_std[i] * normal(noise));
    if (k + 1 == n) break;
    const double h = t[k + 1] - t[k];
    if (exact) {
      // The exact discretisation of the held inputs: exp([[A, B], [0, 0]] h).
      Eigen::Matrix<double, 7, 7> M = Eigen::Matrix<double, 7, 7>::Zero();
      M.topLeftCorner<5, 5>() = A * h;
      M.topRightCorner<5, 2>() = B * h;
      const Eigen::Matrix<double, 7, 7> E = M.exp();
      w = E.topLeftCorner<5, 5>() * w +
          E.topRightCorner<5, 2>() * Eigen::Vector2d(delta_k, F_cmd[k]);
      continue;
    }
    constexpr int kSub = 200;
    const double dt = h / kSub;
    for (int s = 0; s < kSub; ++s) {
      const double ts = t[k] + s * dt;
      auto d = [&](double tt) { return o.delta_held ? delta_k : Steering(tt, o.delta_amplitude); };
      const State k1 = c.Rhs(w, d(ts), F_cmd[k]);
      const State k2 = c.Rhs(w + 0.5 * dt * k1, d(ts + 0.5 * dt), F_cmd[k]);
      const State k3 = c.Rhs(w + 0.5 * dt * k2, d(ts + 0.5 * dt), F_cmd[k]);
      const State k4 = c.Rhs(w + dt * k3, d(ts + dt), F_cmd[k]);
      w += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
  }
  return log;
}

VehicleParams AsVehicle(const ForeignCar& car) {
  VehicleParams v;
  v.name = "foreign";
  v.m = car.m;
  v.Iz = car.Iz;
  v.lf = car.lf;
  v.lr = car.lr;
  v.Cf = car.Cf;
  v.Cr = car.Cr;
  v.tw = car.tw;
  return v;
}

LateralCoefficients ForeignTruth(const ForeignCar& car, double vx) {
  const Car c(car, vx, 0.0);
  Eigen::Matrix<double, 5, 5> A5;
  Eigen::Matrix<double, 5, 2> B5;
  c.Linear(&A5, &B5);
  // x = T z with z = (e1, v_y, e2, r): ė1 = v_y + v_x e2.
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T(1, 2) = vx;
  const Eigen::Matrix4d A = T * A5.topLeftCorner<4, 4>() * T.inverse();
  const Eigen::Matrix<double, 4, 2> B = T * B5.topRows<4>();
  // On a road that turns, r = ė2 + ψ̇_des: ψ̇_des enters where r does, in v̇_y (ë1 = v̇_y + v_x ė2,
  // and v_x ė2 = v_x (r − ψ̇_des) holds none) and in ṙ (ë2 = ṙ for a constant curvature).
  LateralCoefficients l;
  l.vx = vx;
  l.a22 = A(1, 1);
  l.a23 = A(1, 2);
  l.a24 = A(1, 3);
  l.a42 = A(3, 1);
  l.a43 = A(3, 2);
  l.a44 = A(3, 3);
  l.b_d2 = B(1, 0);
  l.b_d4 = B(3, 0);
  l.b_F4 = B(3, 1);
  l.b_w2 = A5(1, 3);
  l.b_w4 = A5(3, 3);
  return l;
}

}  // namespace bstune::testing

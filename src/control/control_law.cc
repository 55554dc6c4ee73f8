#include "bstune/control/control_law.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <unsupported/Eigen/MatrixFunctions>

namespace bstune {

const char* ToString(ControllerKind kind) {
  switch (kind) {
    case ControllerKind::kBackstepping:
      return "backstepping_dob_sta";
    case ControllerKind::kLqr:
      return "lqr";
    case ControllerKind::kPid:
      return "pid";
    case ControllerKind::kSmc:
      return "smc";
  }
  return "?";
}

ControllerKind ControllerKindFromString(const std::string& name) {
  for (ControllerKind k : {ControllerKind::kBackstepping, ControllerKind::kLqr,
                           ControllerKind::kPid, ControllerKind::kSmc}) {
    if (name == ToString(k)) return k;
  }
  throw ConfigError("\"" + name + "\" is not a controller (backstepping_dob_sta, lqr, pid, smc)");
}

std::string ControllerSpec::Name() const {
  if (kind == ControllerKind::kBackstepping) {
    return observer ? "backstepping_dob_sta" : "backstepping_no_dob";
  }
  return ToString(kind);
}

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

class BacksteppingLaw final : public ControlLaw {
 public:
  BacksteppingLaw(const CoupledModel& model, const Gains& gains, const ControllerOptions& options)
      : controller_(model, gains, options) {}
  void Reset(ControlLawState* s) const noexcept override { controller_.Reset(&s->bs); }
  void Step(const BacksteppingController::Input& in, ControlLawState* s,
            BacksteppingController::Output* out) const noexcept override {
    controller_.Step(in, &s->bs, out);
  }
  const BacksteppingController* backstepping() const override { return &controller_; }

 private:
  BacksteppingController controller_;
};

// The errors the baselines feed back: e_i = x_i − y_d^(i−1) for i ≤ r, x_i beyond.
void Errors(const BacksteppingController::Input& in, int n, int r, double* e) {
  for (int i = 0; i < n; ++i) e[i] = in.x[i] - (i < r ? in.y_d[i] : 0.0);
}

class BaselineLaw final : public ControlLaw {
 public:
  BaselineLaw(const CoupledModel& model, const ControllerSpec& spec,
              const ControllerOptions& options)
      : model_(&model), spec_(spec), options_(options), n_(model.n()), r_(model.r()) {
    if (!(options.period_s > 0.0) || !std::isfinite(options.period_s)) {
      throw ConfigError("period_s: must be finite and > 0");
    }
    double f_r, f_n, g;
    std::array<double, kMaxStates> zero{};
    std::array<double, kMaxExogenous> w0{};
    model.Evaluate(zero.data(), w0.data(), 0.0, &f_r, &f_n, &g);
    sign_ = (model.a_n() * g) >= 0.0 ? 1.0 : -1.0;
    const BaselineParams& p = spec.baseline;
    switch (spec.kind) {
      case ControllerKind::kLqr:
        DesignLqr(p);
        break;
      case ControllerKind::kPid:
        for (auto [v, name] : {std::pair{p.pid_kp, "pid_kp"}, std::pair{p.pid_ki, "pid_ki"},
                               std::pair{p.pid_kd, "pid_kd"}}) {
          if (!(v >= 0.0) || !std::isfinite(v)) {
            throw ConfigError(std::string(name) + ": must be finite and >= 0");
          }
        }
        break;
      case ControllerKind::kSmc:
        if (!(p.smc_k > 0.0) || !std::isfinite(p.smc_k)) {
          throw ConfigError("smc_k: must be finite and > 0");
        }
        if (!(p.smc_phi > 0.0) || !std::isfinite(p.smc_phi)) {
          throw ConfigError("smc_phi: must be finite and > 0");
        }
        for (int i = 0; i + 1 < n_; ++i) {
          if (!std::isfinite(p.smc_c[i])) throw ConfigError("smc_c: not finite");
        }
        break;
      case ControllerKind::kBackstepping:
        throw ConfigError("kind: backstepping is not a baseline");
    }
  }

  void Reset(ControlLawState* s) const noexcept override {
    s->started = false;
    s->e0 = 0.0;
    s->e1_prev = 0.0;
  }

  void Step(const BacksteppingController::Input& in, ControlLawState* s,
            BacksteppingController::Output* out) const noexcept override {
    const double T = options_.period_s;
    std::array<double, kMaxStates> e{};
    Errors(in, n_, r_, e.data());
    *out = BacksteppingController::Output{};
    out->s1 = out->s2 = out->s2d = out->s2d_dot = out->z2 = kNaN;
    out->phi1 = out->phi2 = out->d1_hat = out->d2_hat = kNaN;
    for (int i = 0; i < n_; ++i) {
      out->e[i + 1] = e[i];
      if (!std::isfinite(e[i])) out->finite = false;
    }
    out->e[0] = s->e0;
    const BaselineParams& p = spec_.baseline;
    double u = 0.0;
    switch (spec_.kind) {
      case ControllerKind::kLqr: {
        u = -k_[0] * s->e0;
        for (int i = 0; i < n_; ++i) u -= k_[i + 1] * e[i];
        break;
      }
      case ControllerKind::kPid: {
        const double e1_dot = r_ >= 2 ? e[1] : (s->started ? (e[0] - s->e1_prev) / T : 0.0);
        u = -sign_ * (p.pid_kp * e[0] + p.pid_ki * s->e0 + p.pid_kd * e1_dot);
        break;
      }
      case ControllerKind::kSmc: {
        double f_r, f_n, g;
        model_->Evaluate(in.x, in.w, in.t, &f_r, &f_n, &g);
        double s_value = e[n_ - 1];
        double drift = f_n;  // ė_n without u
        for (int i = 0; i + 1 < n_; ++i) {
          double e_dot;
          if (i + 1 < r_) {
            e_dot = e[i + 1];
          } else if (i + 1 == r_) {
            e_dot = f_r + model_->VirtualInput(in.x) - in.y_d[r_];
          } else {
            e_dot = e[i + 1];
          }
          s_value += p.smc_c[i] * e[i];
          drift += p.smc_c[i] * e_dot;
        }
        const double sat = std::clamp(s_value / p.smc_phi, -1.0, 1.0);
        u = (-drift - p.smc_k * sat) / g;
        out->s1 = s_value;
        break;
      }
      case ControllerKind::kBackstepping:
        break;
    }
    const double u_clamped = std::clamp(u, options_.u_min, options_.u_max);
    // Integral of e₁ by the trapezoidal rule, held while the input saturates (anti-windup).
    if (s->started && u_clamped == u) s->e0 += 0.5 * T * (s->e1_prev + e[0]);
    s->e1_prev = e[0];
    s->started = true;
    out->u = u_clamped;
    if (!std::isfinite(out->u)) out->finite = false;
    if (!out->finite) out->u = 0.0;
  }

 private:
  // u = −K [e₀; e]: the discrete LQR of the model linearised at 0, with integral action.
  void DesignLqr(const BaselineParams& p) {
    const int n = n_;
    const int m = n + 1;  // [e₀, x₁ … x_n]
    Eigen::MatrixXd A = Eigen::MatrixXd::Zero(m, m);
    Eigen::VectorXd B = Eigen::VectorXd::Zero(m);
    A(0, 1) = 1.0;  // ė₀ = e₁
    std::array<double, kMaxStates> x{};
    std::array<double, kMaxExogenous> w{};
    double f_r0, f_n0, g0;
    model_->Evaluate(x.data(), w.data(), 0.0, &f_r0, &f_n0, &g0);
    for (int i = 1; i <= n; ++i) {
      if (i != r_ && i != n) A(i, i + 1) = 1.0;  // ẋ_i = x_{i+1}
    }
    for (int j = 0; j < n; ++j) {  // columns: ∂/∂x_j by central differences
      const double h = 1e-6;
      double fp_r, fp_n, gp, fm_r, fm_n, gm;
      x[j] = h;
      model_->Evaluate(x.data(), w.data(), 0.0, &fp_r, &fp_n, &gp);
      x[j] = -h;
      model_->Evaluate(x.data(), w.data(), 0.0, &fm_r, &fm_n, &gm);
      x[j] = 0.0;
      A(r_, j + 1) += (fp_r - fm_r) / (2 * h);
      A(n, j + 1) += (fp_n - fm_n) / (2 * h);
    }
    for (int i = r_ + 1; i <= n; ++i) A(r_, i) += model_->a(i);
    B(n) = g0;
    // Zero-order hold at T: exp([[A, B], [0, 0]] T).
    Eigen::MatrixXd M = Eigen::MatrixXd::Zero(m + 1, m + 1);
    M.topLeftCorner(m, m) = A * options_.period_s;
    M.topRightCorner(m, 1) = B * options_.period_s;
    const Eigen::MatrixXd E = M.exp();
    const Eigen::MatrixXd Ad = E.topLeftCorner(m, m);
    const Eigen::VectorXd Bd = E.topRightCorner(m, 1);
    Eigen::MatrixXd Q = Eigen::MatrixXd::Zero(m, m);
    if (!(p.lqr_q_int >= 0.0) || !(p.lqr_r > 0.0)) {
      throw ConfigError("lqr: q_int must be >= 0 and r > 0");
    }
    Q(0, 0) = p.lqr_q_int;
    for (int i = 0; i < n; ++i) {
      if (!(p.lqr_q[i] >= 0.0)) throw ConfigError("lqr_q: weights must be >= 0");
      Q(i + 1, i + 1) = p.lqr_q[i];
    }
    // Discrete Riccati equation by the structured doubling algorithm (quadratic convergence).
    Eigen::MatrixXd Ak = Ad, G = Bd * Bd.transpose() / p.lqr_r, H = Q;
    const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(m, m);
    for (int k = 0; k < 100; ++k) {
      const Eigen::MatrixXd W = (I + G * H).partialPivLu().inverse();
      const Eigen::MatrixXd A1 = Ak * W * Ak;
      const Eigen::MatrixXd G1 = G + Ak * W * G * Ak.transpose();
      const Eigen::MatrixXd H1 = H + Ak.transpose() * H * W * Ak;
      const double change = (H1 - H).norm() / std::max(1.0, H1.norm());
      Ak = A1;
      G = G1;
      H = 0.5 * (H1 + H1.transpose());
      if (change < 1e-13) break;
    }
    const double denom = p.lqr_r + (Bd.transpose() * H * Bd)(0, 0);
    const Eigen::RowVectorXd K = (Bd.transpose() * H * Ad) / denom;
    const Eigen::MatrixXd closed = Ad - Bd * K;
    const double radius = closed.eigenvalues().cwiseAbs().maxCoeff();
    if (!K.allFinite() || !(radius < 1.0)) {
      throw ConfigError(
          "lqr: the Riccati equation has no stabilising solution for these weights "
          "(closed-loop spectral radius " +
          std::to_string(radius) + ")");
    }
    for (int i = 0; i < m; ++i) k_[i] = K(i);
  }

  const CoupledModel* model_;
  ControllerSpec spec_;
  ControllerOptions options_;
  int n_, r_;
  double sign_ = 1.0;
  std::array<double, kMaxStates + 1> k_{};  // LQR gains on [e₀, e₁ … e_n]
};

}  // namespace

std::unique_ptr<ControlLaw> MakeControlLaw(const CoupledModel& model, const ControllerSpec& spec,
                                           const ControllerOptions& options) {
  if (spec.kind == ControllerKind::kBackstepping) {
    ControllerOptions o = options;
    o.observer = spec.observer;
    return std::make_unique<BacksteppingLaw>(model, spec.gains, o);
  }
  return std::make_unique<BaselineLaw>(model, spec, options);
}

}  // namespace bstune

#include "baselines.h"

#include "bstune/control/riccati.h"
#include "bstune/model/speed_family.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <unsupported/Eigen/MatrixFunctions>

namespace bstune::internal {

std::string_view ErrorName(int i) {
  static constexpr std::string_view kNames[kMaxStates + 1] = {
      "e0", "e1",  "e2",  "e3",  "e4",  "e5",  "e6",  "e7", "e8",
      "e9", "e10", "e11", "e12", "e13", "e14", "e15", "e16"};
  return kNames[i];
}

namespace {

// The errors the baselines feed back: e_i = x_i − y_d^(i−1) for i ≤ r, x_i beyond.
void Errors(const ControlInput& in, int n, int r, double* e) {
  for (int i = 0; i < n; ++i) e[i] = in.x[i] - (i < r ? in.y_d[i] : 0.0);
}

// u = −K [e₀; e]: the discrete LQR of the model linearised at 0, with integral action. The
// linearisation is cheap (2n + 1 model evaluations); the design (matrix exponential, Riccati
// doubling) is looked up in `cache` by it, the weights and the period when there is one.
std::array<double, kMaxStates + 1> DesignLqrGains(const CoupledModel& model,
                                                  const BaselineParams& p, double period_s,
                                                  LqrDesignCache* cache) {
  const int n = model.n();
  const int r = model.r();
  const int m = n + 1;  // [e₀, x₁ … x_n]
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(m, m);
  Eigen::VectorXd B = Eigen::VectorXd::Zero(m);
  A(0, 1) = 1.0;  // ė₀ = e₁
  std::array<double, kMaxStates> x{};
  std::array<double, kMaxExogenous> w{};
  double f_r0, f_n0, g0;
  model.Evaluate(x.data(), w.data(), 0.0, &f_r0, &f_n0, &g0);
  for (int i = 1; i <= n; ++i) {
    if (i != r && i != n) A(i, i + 1) = 1.0;  // ẋ_i = x_{i+1}
  }
  for (int j = 0; j < n; ++j) {  // columns: ∂/∂x_j by central differences
    const double h = 1e-6;
    double fp_r, fp_n, gp, fm_r, fm_n, gm;
    x[j] = h;
    model.Evaluate(x.data(), w.data(), 0.0, &fp_r, &fp_n, &gp);
    x[j] = -h;
    model.Evaluate(x.data(), w.data(), 0.0, &fm_r, &fm_n, &gm);
    x[j] = 0.0;
    A(r, j + 1) += (fp_r - fm_r) / (2 * h);
    A(n, j + 1) += (fp_n - fm_n) / (2 * h);
  }
  for (int i = r + 1; i <= n; ++i) A(r, i) += model.a(i);
  B(n) = g0;
  LqrDesignCache::Key key;
  if (cache) {
    key.values.reserve(static_cast<size_t>(m * m + 2 * m + 3));
    key.values.assign(A.data(), A.data() + A.size());
    key.values.insert(key.values.end(), B.data(), B.data() + B.size());
    key.values.push_back(p.lqr_q_int);
    key.values.insert(key.values.end(), p.lqr_q.begin(), p.lqr_q.begin() + n);
    key.values.push_back(p.lqr_r);
    key.values.push_back(period_s);
    key.values.push_back(static_cast<double>(r));
    if (auto hit = cache->Find(key)) return *hit;
  }
  // Zero-order hold at T: exp([[A, B], [0, 0]] T).
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(m + 1, m + 1);
  M.topLeftCorner(m, m) = A * period_s;
  M.topRightCorner(m, 1) = B * period_s;
  const Eigen::MatrixXd E = M.exp();
  const Eigen::MatrixXd Ad = E.topLeftCorner(m, m);
  const Eigen::VectorXd Bd = E.topRightCorner(m, 1);
  Eigen::MatrixXd Q = Eigen::MatrixXd::Zero(m, m);
  Q(0, 0) = p.lqr_q_int;
  for (int i = 0; i < n; ++i) Q(i + 1, i + 1) = p.lqr_q[i];
  const Eigen::MatrixXd H = SolveDiscreteRiccati(Ad, Bd * Bd.transpose() / p.lqr_r, Q);
  const double denom = p.lqr_r + (Bd.transpose() * H * Bd)(0, 0);
  const Eigen::RowVectorXd K = (Bd.transpose() * H * Ad) / denom;
  const Eigen::MatrixXd closed = Ad - Bd * K;
  const double radius = closed.eigenvalues().cwiseAbs().maxCoeff();
  if (!K.allFinite() || !(radius < 1.0)) {
    throw ConfigError("", "",
                      "the LQR's Riccati equation has no stabilising solution for these weights "
                      "(closed-loop spectral radius " +
                          std::to_string(radius) + ")");
  }
  std::array<double, kMaxStates + 1> k{};
  for (int i = 0; i < m; ++i) k[i] = K(i);
  if (cache) cache->Insert(std::move(key), k);
  return k;
}

// Everything a baseline changes between steps.
struct BaselineState {
  bool started = false;
  double e0 = 0.0;       ///< ∫e₁
  double e1_prev = 0.0;  ///< previous e₁ (PID with r = 1)
  double u_prev = 0.0;   ///< previous output (the rate limit)
};

// Diagnostics: e₀ … e_r, then the SMC's surface s.
class BaselineLaw final : public ControlLaw {
 public:
  BaselineLaw(const CoupledModel& model, const ControllerSpec& spec,
              const ControllerOptions& options)
      : model_(&model), spec_(spec), options_(options), n_(model.n()), r_(model.r()) {
    if (!(options.period_s > 0.0) || !std::isfinite(options.period_s)) {
      throw ConfigError("", "period_s", "must be finite and > 0");
    }
    if (auto e = CheckParameters(spec, n_, r_)) throw *e;
    double f_r, f_n, g;
    std::array<double, kMaxStates> zero{};
    std::array<double, kMaxExogenous> w0{};
    model.Evaluate(zero.data(), w0.data(), 0.0, &f_r, &f_n, &g);
    sign_ = (model.a_n() * g) >= 0.0 ? 1.0 : -1.0;
    if (spec.kind == ControllerKind::kLqr) DesignLqr(spec.baseline);
    for (int i = 0; i <= r_; ++i) names_[static_cast<size_t>(num_names_++)] = ErrorName(i);
    if (spec.kind == ControllerKind::kSmc) names_[static_cast<size_t>(num_names_++)] = "s";
  }

  std::span<const std::string_view> DiagnosticNames() const override {
    return {names_.data(), static_cast<size_t>(num_names_)};
  }

  void Reset(ControlLawState* s) const noexcept override { s->Emplace<BaselineState>(); }

  // Mirrored by the tuner's lock-step kernel (src/tune/lockstep.cc): change both together.
  void Step(const ControlInput& in, ControlLawState* state,
            ControlOutput* out) const noexcept override {
    BaselineState* s = state->As<BaselineState>();
    const double T = options_.period_s;
    std::array<double, kMaxStates> e{};
    Errors(in, n_, r_, e.data());
    out->finite = true;
    for (int i = 0; i < n_; ++i) {
      if (!std::isfinite(e[i])) out->finite = false;
    }
    double* diag = out->diagnostics.data();
    diag[0] = s->e0;
    for (int i = 0; i < r_; ++i) diag[i + 1] = e[i];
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
        // The model of this sample: the family's at the measured speed, else the fixed one.
        ModelSample m;
        EvaluateModel(ModelAtSpeed(*model_, options_.model_family, in.speed), in.x, in.w, in.t, &m);
        const double f_r = m.f_r, f_n = m.f_n, g = m.g;
        double s_value = e[n_ - 1];
        double drift = f_n;  // ė_n without u
        for (int i = 0; i + 1 < n_; ++i) {
          double e_dot;
          if (i + 1 < r_) {
            e_dot = e[i + 1];
          } else if (i + 1 == r_) {
            e_dot = f_r + m.s2 - in.y_d[r_];
          } else {
            e_dot = e[i + 1];
          }
          s_value += p.smc_c[i] * e[i];
          drift += p.smc_c[i] * e_dot;
        }
        const double sat = std::clamp(s_value / p.smc_phi, -1.0, 1.0);
        u = (-drift - p.smc_k * sat) / g;
        diag[r_ + 1] = s_value;
        break;
      }
      case ControllerKind::kNone:
      case ControllerKind::kBackstepping:
      case ControllerKind::kBacksteppingNoDob:
        break;
    }
    double u_clamped = std::clamp(u, options_.u_min, options_.u_max);
    if (s->started && options_.rate_max < std::numeric_limits<double>::infinity()) {
      const double du = options_.rate_max * T;
      u_clamped = std::clamp(u_clamped, s->u_prev - du, s->u_prev + du);
    }
    // Integral of e₁ by the trapezoidal rule, held while the input saturates (anti-windup).
    if (s->started && u_clamped == u) s->e0 += 0.5 * T * (s->e1_prev + e[0]);
    s->e1_prev = e[0];
    s->started = true;
    s->u_prev = u_clamped;
    out->u = u_clamped;
    if (!std::isfinite(out->u)) out->finite = false;
    if (!out->finite) out->u = 0.0;
  }

 private:
  void DesignLqr(const BaselineParams& p) {
    k_ = DesignLqrGains(*model_, p, options_.period_s, options_.lqr_cache);
    options_.lqr_cache = nullptr;  // used while the law is built only
  }

  const CoupledModel* model_;
  ControllerSpec spec_;
  ControllerOptions options_;
  int n_, r_;
  double sign_ = 1.0;
  std::array<double, kMaxStates + 1> k_{};  // LQR gains on [e₀, e₁ … e_n]
  std::array<std::string_view, kMaxDiagnostics> names_{};
  int num_names_ = 0;
};

}  // namespace

std::unique_ptr<ControlLaw> MakeBaseline(const CoupledModel& model, const ControllerSpec& spec,
                                         const ControllerOptions& options) {
  return std::make_unique<BaselineLaw>(model, spec, options);
}

}  // namespace bstune::internal

namespace bstune {

std::array<double, kMaxStates + 1> LqrGains(const CoupledModel& model, const ControllerSpec& spec,
                                            const ControllerOptions& options) {
  try {
    return internal::DesignLqrGains(model, spec.baseline, options.period_s, options.lqr_cache);
  } catch (const ConfigError& e) {
    throw e.Within("params");
  }
}

bool LqrDesignCache::Key::operator==(const Key& other) const {
  // Bit for bit (a NaN weight never gets here: the parameters are checked first).
  return values.size() == other.values.size() &&
         std::memcmp(values.data(), other.values.data(), values.size() * sizeof(double)) == 0;
}

std::optional<std::array<double, kMaxStates + 1>> LqrDesignCache::Find(const Key& key) const {
  const std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& [k, gains] : entries_) {
    if (k == key) {
      ++hits_;
      return gains;
    }
  }
  return std::nullopt;
}

void LqrDesignCache::Insert(Key key, const std::array<double, kMaxStates + 1>& gains) {
  const std::lock_guard<std::mutex> lock(mutex_);
  ++solves_;
  for (const auto& entry : entries_) {
    if (entry.first == key) return;  // another thread designed it meanwhile
  }
  if (entries_.size() >= kCapacity) entries_.clear();
  entries_.emplace_back(std::move(key), gains);
}

std::size_t LqrDesignCache::hits() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return hits_;
}

std::size_t LqrDesignCache::solves() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return solves_;
}

}  // namespace bstune

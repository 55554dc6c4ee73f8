#include "baselines.h"

#include "baseline_step.h"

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

// u = −K [e₀; e]: the discrete LQR of the model linearised at 0, with integral action. The
// linearisation is cheap (2n + 1 model evaluations); the design (matrix exponential, Riccati
// doubling) is looked up in `cache` by it, the weights and the period when there is one.
std::array<double, kMaxStates + 1> DesignLqrGains(const CoupledModel& model,
                                                  const BaselineParams& p, double period_s,
                                                  LqrDesignStore* cache) {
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
  LqrDesignStore::Key key;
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
    sign_ = control_internal::InputSign(model);
    if (spec.kind == ControllerKind::kLqr) DesignLqr(spec.baseline);
    for (int i = 0; i <= r_; ++i) names_[static_cast<size_t>(num_names_++)] = ErrorName(i);
    if (spec.kind == ControllerKind::kSmc) names_[static_cast<size_t>(num_names_++)] = "s";
  }

  std::span<const std::string_view> DiagnosticNames() const override {
    return {names_.data(), static_cast<size_t>(num_names_)};
  }

  void Reset(ControlLawState* s) const noexcept override {
    s->Emplace<control_internal::BaselineStateT<double>>();
  }

  // The step is the body of baseline_step.h on double; the SMC's model is this sample's (the
  // family's at the measured speed, else the fixed one).
  void Step(const ControlInput& in, ControlLawState* state,
            ControlOutput* out) const noexcept override {
    const BaselineParams& p = spec_.baseline;
    control_internal::BaselineConstantsT<double> k;
    k.lqr_k = k_.data();
    k.pid_sign = sign_;
    k.smc_c = p.smc_c.data();
    k.u_min = options_.u_min;
    k.u_max = options_.u_max;
    k.kind = spec_.kind;
    k.pid_kp = p.pid_kp, k.pid_ki = p.pid_ki, k.pid_kd = p.pid_kd;
    k.smc_k = p.smc_k, k.smc_phi = p.smc_phi;
    k.period_s = options_.period_s;
    k.rate_max = options_.rate_max;
    const auto model = [&] {
      ModelSample m;
      EvaluateModel(ModelAtSpeed(*model_, options_.model_family, in.speed), in.x, in.w, in.t, &m);
      return m;
    };
    bool finite = true;
    out->u = one_run::BaselineStep<ScalarLaneOps, kMaxStates>(
        n_, r_, k, in.x, in.y_d, model, state->As<control_internal::BaselineStateT<double>>(),
        out->diagnostics.data(), &finite);
    out->finite = finite;
  }

 private:
  void DesignLqr(const BaselineParams& p) {
    k_ = DesignLqrGains(*model_, p, options_.period_s, options_.lqr_designs);
    options_.lqr_designs = nullptr;  // used while the law is built only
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
    return internal::DesignLqrGains(model, spec.baseline, options.period_s, options.lqr_designs);
  } catch (const ConfigError& e) {
    throw e.Within("params");
  }
}

bool LqrDesignStore::Key::operator==(const Key& other) const {
  // Bit for bit (a NaN weight never gets here: the parameters are checked first).
  return values.size() == other.values.size() &&
         std::memcmp(values.data(), other.values.data(), values.size() * sizeof(double)) == 0;
}

}  // namespace bstune

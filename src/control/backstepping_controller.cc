#include "bstune/control/backstepping_controller.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "bstune/model/speed_family.h"

namespace bstune {

struct BacksteppingController::Work {
  ModelSample m;                 // f_r, f_n, g, s₂ (eq. (18)) and a_i at the input
  double drift1 = 0.0;           // f_r + s₂: the model's ẋ_r without d₁
  const Rates* rates = nullptr;  // the gains of this sample
  // The model of this sample: the family's at the measured speed, else the fixed one.
  SpeedModelFamily::Bracket model;
};

BacksteppingController::Rates BacksteppingController::RatesOf(const double* sigma, double k_s1,
                                                              double k_z1, double k_z2, double eps1,
                                                              double eps2) const noexcept {
  const double T = options_.period_s;
  Rates r;
  for (int i = 0; i < r_; ++i) r.sigma[static_cast<size_t>(i)] = sigma[i];
  r.k_s1 = k_s1;
  r.k_z1 = k_z1;
  r.k_z2 = k_z2;
  r.alpha1 = std::exp(-T / eps1);
  r.alpha2 = std::exp(-T / eps2);
  r.beta1 = -std::expm1(-T / eps1) / T;
  r.beta2 = -std::expm1(-T / eps2) / T;
  return r;
}

BacksteppingController::Rates BacksteppingController::ScheduledRates(double v) const noexcept {
  const ScheduleBracket at = BracketSchedule(gains_.schedule, v);
  std::array<double, kMaxStates> sigma{};
  for (int k = 0; k < r_; ++k) sigma[static_cast<size_t>(k)] = at.LerpSigma(static_cast<size_t>(k));
  return RatesOf(sigma.data(), at.Lerp(&ScheduledGains::k_s1), at.Lerp(&ScheduledGains::k_z1),
                 at.Lerp(&ScheduledGains::k_z2), at.Lerp(&ScheduledGains::eps1),
                 at.Lerp(&ScheduledGains::eps2));
}

void BacksteppingController::EvaluateModel(const Input& in, Work* work) const noexcept {
  work->model = ModelAtSpeed(*model_, options_.model_family, in.speed);
  bstune::EvaluateModel(work->model, in.x, in.w, in.t, &work->m);
  work->drift1 = work->m.f_r + work->m.s2;
}

BacksteppingController::BacksteppingController(const CoupledModel& model, const Gains& gains,
                                               const ControllerOptions& options)
    : model_(&model), gains_(gains), options_(options), n_(model.n()), r_(model.r()) {
  if (auto e = gains.Check(r_)) throw *e;
  if (auto e = model.CheckAssumption2()) throw *e;
  if (!std::isfinite(options.period_s) || options.period_s <= 0.0) {
    throw ConfigError("", "period_s", "the controller period must be finite and > 0");
  }
  if (std::isnan(options.u_min) || std::isnan(options.u_max) || !(options.u_min < options.u_max)) {
    throw ConfigError("", "u_min/u_max", "need u_min < u_max");
  }
  if (!std::isfinite(options.d1_hat0) || !std::isfinite(options.d2_hat0)) {
    throw ConfigError("", "d_hat0", "initial disturbance estimates must be finite");
  }
  const double T = options.period_s;
  fixed_ = RatesOf(gains.sigma.data(), gains.k_s1, gains.k_z1, gains.k_z2, gains.eps1, gains.eps2);
  alpha_tau_ = gains.s2d.tau > 0.0 ? std::exp(-T / gains.s2d.tau) : 0.0;
}

void BacksteppingController::Reset(State* state) const { *state = State{}; }

// e₀…e_r, s₁, s₂, s₂d at the input, for given e₀ and d̂₁; work is EvaluateModel's.
void BacksteppingController::Surfaces(const Input& in, double e0, double d1_hat, Work* work,
                                      Output* out) const noexcept {
  const double* x = in.x;
  const double* y = in.y_d;
  out->e[0] = e0;
  for (int i = 1; i <= r_; ++i) out->e[i] = x[i - 1] - y[i - 1];  // eq. (13)
  double s1 = out->e[r_];
  const Rates& g = *work->rates;
  for (int i = 0; i < r_; ++i) s1 += g.sigma[static_cast<size_t>(i)] * out->e[i];  // eq. (16)
  out->s1 = s1;
  out->s2 = work->m.s2;
  double sigma_e = 0.0;
  for (int i = 0; i < r_; ++i) sigma_e += g.sigma[static_cast<size_t>(i)] * out->e[i + 1];
  out->s2d = -work->m.f_r + y[r_] - d1_hat - sigma_e - g.k_s1 * s1;  // eq. (45)
  out->z2 = out->s2 - out->s2d;
  out->d1_hat = d1_hat;
}

// ṡ₂d along the nominal model with d̂̇₁ = 0 (ERRATA, source `model`).
double BacksteppingController::ModelS2dDot(const Input& in, const Work& work,
                                           const Output& out) const noexcept {
  const double* x = in.x;
  const double* y = in.y_d;
  // Model velocity of x_a: ẋ_i = x_{i+1} (i < r), ẋ_r = f_r + s₂ + d̂₁.
  std::array<double, kMaxStates> dx_a;
  for (int i = 0; i < r_ - 1; ++i) dx_a[i] = x[i + 1];
  const double xr_dot = work.drift1 + out.d1_hat;
  dx_a[r_ - 1] = xr_dot;
  // ė_j = e_{j+1} (j < r), ė_r = ẋ_r − y_d^(r).
  std::array<double, kMaxStates + 1> e_dot;
  for (int j = 1; j < r_; ++j) e_dot[j] = out.e[j + 1];
  e_dot[r_] = xr_dot - y[r_];
  double sigma_e_dot = 0.0;  // d/dt Σ σ_i e_{i+1}
  double s1_dot = e_dot[r_];
  for (int i = 0; i < r_; ++i) {
    sigma_e_dot += work.rates->sigma[static_cast<size_t>(i)] * e_dot[i + 1];
    s1_dot += work.rates->sigma[static_cast<size_t>(i)] * out.e[i + 1];
  }
  std::array<double, kMaxExogenous> zero_w{};
  const double* w_dot = in.w_dot ? in.w_dot : zero_w.data();
  const double f_r_dot = FrDirectional(work.model, x, in.w, in.t, dx_a.data(), w_dot, 1.0);
  return -f_r_dot + y[r_ + 1] - sigma_e_dot - work.rates->k_s1 * s1_dot;
}

// eq. (45): u from ṡ₂d, φ₁(z₂), φ₂ and d̂₂; clamps to the known limits.
double BacksteppingController::ComputeInput(const Input& in, const Work& work,
                                            Output* out) const noexcept {
  const double* x = in.x;
  out->phi1 = work.rates->k_z1 * SqrtSgn(out->z2);
  double chain = 0.0;                                  // Σ_{i=r+1}^{n−1} a_i x_{i+1}
  const std::array<double, kMaxStates>& a = work.m.a;  // a_{r+1} … a_n of this sample
  for (int i = r_ + 1; i <= n_ - 1; ++i) chain += a[i - r_ - 1] * x[i];
  const double a_n = a[n_ - r_ - 1];
  double u = -(chain - out->s2d_dot + out->phi1 - out->phi2) / (a_n * work.m.g) -
             (work.m.f_n + out->d2_hat) / work.m.g;
  if (!std::isfinite(u)) {
    out->finite = false;
    u = 0.0;
  }
  if (u < options_.u_min) u = options_.u_min;
  if (u > options_.u_max) u = options_.u_max;
  out->u = u;
  return u;
}

// The tuner's lock-step kernel (src/tune/lockstep.cc) mirrors this step statement for statement;
// a change here must be made there too (tests/lockstep_test.cc compares the two bit for bit).
void BacksteppingController::Step(const Input& in, State* st, Output* out) const noexcept {
  const double T = options_.period_s;
  const double* x = in.x;
  out->finite = true;
  for (int i = 0; i < n_; ++i) {
    if (!std::isfinite(x[i])) out->finite = false;
  }
  const double xr = x[r_ - 1];
  const double xn = x[n_ - 1];
  const double e1 = x[0] - in.y_d[0];

  // e₀ = ∫e₁, eq. (14), trapezoidal.
  if (st->started) st->e0 += 0.5 * T * (st->e1_prev + e1);

  Work work;
  EvaluateModel(in, &work);
  // The gains of this sample: the schedule's at the measured speed, else the fixed ones.
  Rates scheduled;
  work.rates = &fixed_;
  if (!gains_.schedule.empty()) {
    const double v = std::isfinite(in.speed) ? in.speed : options_.speed_mps;
    if (std::isfinite(v)) {
      scheduled = ScheduledRates(v);
      work.rates = &scheduled;
    }
  }
  const Rates& g = *work.rates;
  const double drift1 = work.drift1;

  // DOB with auxiliary states, eqs. (7)–(8), discretised exactly in the error dynamics.
  if (!st->started) {
    st->xi1 = options_.d1_hat0 - g.beta1 * xr;
    st->xi2 = options_.d2_hat0 - g.beta2 * xn;
  } else {
    const double drift1_mean = 0.5 * (st->drift1_prev + drift1);
    const double drift2_mean =
        0.5 * (st->fn_prev + work.m.f_n) + 0.5 * (st->g_prev + work.m.g) * st->u_prev;
    st->xi1 = g.alpha1 * st->xi1 - (1.0 - g.alpha1) * (g.beta1 * st->xr_prev + drift1_mean);
    st->xi2 = g.alpha2 * st->xi2 - (1.0 - g.alpha2) * (g.beta2 * st->xn_prev + drift2_mean);
  }
  const double d1_hat = options_.observer ? st->xi1 + g.beta1 * xr : 0.0;  // eq. (7)
  const double d2_hat = options_.observer ? st->xi2 + g.beta2 * xn : 0.0;

  Surfaces(in, st->e0, d1_hat, &work, out);
  out->d2_hat = d2_hat;

  // ṡ₂d from the selected source.
  switch (gains_.s2d.kind) {
    case S2dSourceKind::kModel:
      out->s2d_dot = ModelS2dDot(in, work, *out);
      break;
    case S2dSourceKind::kDifference: {
      const double raw = st->started ? (out->s2d - st->s2d_prev) / T : 0.0;
      st->s2d_dot_filtered =
          st->started ? alpha_tau_ * st->s2d_dot_filtered + (1.0 - alpha_tau_) * raw : 0.0;
      st->s2d_prev = out->s2d;
      out->s2d_dot = st->s2d_dot_filtered;
      break;
    }
    case S2dSourceKind::kLevant: {
      const S2dSource& lv = gains_.s2d;
      const LevantDifferentiator diff{lv.L, lv.lambda0, lv.lambda1};
      out->s2d_dot = diff.Step(out->s2d, T, lv.substeps, &st->levant);
      break;
    }
  }

  out->phi2 = st->phi2;
  double u = ComputeInput(in, work, out);
  if (st->started && options_.rate_max < std::numeric_limits<double>::infinity()) {
    const double du = options_.rate_max * T;
    u = std::clamp(u, st->u_prev - du, st->u_prev + du);
    out->u = u;
  }
  st->phi2 -= T * g.k_z2 * Sgn(out->z2);  // φ̇₂ = −k_z2 sgn z₂

  st->e1_prev = e1;
  st->xr_prev = xr;
  st->xn_prev = xn;
  st->drift1_prev = drift1;
  st->fn_prev = work.m.f_n;
  st->g_prev = work.m.g;
  st->u_prev = u;
  st->started = true;
  if (!std::isfinite(out->s2d) || !std::isfinite(out->s2d_dot) || !std::isfinite(d1_hat) ||
      !std::isfinite(d2_hat)) {
    out->finite = false;
  }
  if (!out->finite) out->u = 0.0;
}

void BacksteppingController::ContinuousInitialState(const Input& in, double* z) const noexcept {
  z[0] = 0.0;                                            // e₀
  z[1] = options_.d1_hat0 - in.x[r_ - 1] / gains_.eps1;  // ξ₁, eq. (7)
  z[2] = options_.d2_hat0 - in.x[n_ - 1] / gains_.eps2;  // ξ₂
  z[3] = 0.0;                                            // φ₂
  Work work;
  work.rates = &fixed_;
  Output out;
  EvaluateModel(in, &work);
  Surfaces(in, 0.0, options_.observer ? options_.d1_hat0 : 0.0, &work, &out);
  if (gains_.s2d.kind != S2dSourceKind::kModel) z[4] = out.s2d;  // difference: filter; levant: z₀
  if (gains_.s2d.kind == S2dSourceKind::kLevant) z[5] = 0.0;     // levant: z₁
}

void BacksteppingController::ContinuousDerivatives(const Input& in, const double* z, Output* out,
                                                   double* z_dot) const noexcept {
  const double* x = in.x;
  const double e0 = z[0];
  const double xi1 = z[1];
  const double xi2 = z[2];
  out->finite = true;
  const double d1_hat = options_.observer ? xi1 + x[r_ - 1] / gains_.eps1 : 0.0;  // eq. (7)
  const double d2_hat = options_.observer ? xi2 + x[n_ - 1] / gains_.eps2 : 0.0;
  Work work;
  work.rates = &fixed_;  // the continuous form runs the fixed gains (no schedule)
  EvaluateModel(in, &work);
  const SpeedModelFamily::Bracket& b = work.model;
  out->model = b.hi == b.lo || b.f == 0.0 ? b.lo : nullptr;  // EvaluateModel's lo alone
  out->model_f_r = work.m.f_r;
  out->model_f_n = work.m.f_n;
  out->model_g = work.m.g;
  out->model_s2 = work.m.s2;
  Surfaces(in, e0, d1_hat, &work, out);
  out->d2_hat = d2_hat;
  out->phi2 = z[3];
  switch (gains_.s2d.kind) {
    case S2dSourceKind::kModel:
      out->s2d_dot = ModelS2dDot(in, work, *out);
      break;
    case S2dSourceKind::kDifference: {
      // Filtered derivative s/(τs + 1): ẏ = (s₂d − y)/τ, output ẏ.
      const double tau = gains_.s2d.tau > 0.0 ? gains_.s2d.tau : options_.period_s;
      out->s2d_dot = (out->s2d - z[4]) / tau;
      z_dot[4] = out->s2d_dot;
      break;
    }
    case S2dSourceKind::kLevant: {
      const S2dSource& lv = gains_.s2d;
      const LevantDifferentiator diff{lv.L, lv.lambda0, lv.lambda1};
      diff.Derivatives(out->s2d, {true, z[4], z[5]}, &z_dot[4], &z_dot[5]);
      out->s2d_dot = z[5];
      break;
    }
  }
  const double u = ComputeInput(in, work, out);
  z_dot[0] = x[0] - in.y_d[0];  // ė₀ = e₁
  // eq. (8)
  z_dot[1] = -(xi1 + x[r_ - 1] / gains_.eps1) / gains_.eps1 - work.drift1 / gains_.eps1;
  z_dot[2] =
      -(xi2 + x[n_ - 1] / gains_.eps2) / gains_.eps2 - (work.m.f_n + work.m.g * u) / gains_.eps2;
  z_dot[3] = -gains_.k_z2 * Sgn(out->z2);
}

}  // namespace bstune

#include "bstune/control/backstepping_controller.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "backstepping_step.h"
#include "bstune/model/speed_family.h"

namespace bstune {

namespace {

using control_internal::StepInputT;

// The model of one sample for the step's body (backstepping_step.h): the family's bracket at the
// measured speed, or the fixed model.
struct BracketModel {
  static constexpr int kMaxN = kMaxStates, kMaxR = kMaxStates;
  int n, r;
  SpeedModelFamily::Bracket bracket;
  ModelSample Sample(const double* x, const double* w, double t) const noexcept {
    ModelSample m;
    EvaluateModel(bracket, x, w, t, &m);
    return m;
  }
  double FrDot(const double* x, const double* w, double t, const double* dx_a,
               const double* w_dot) const noexcept {
    std::array<double, kMaxExogenous> zero_w{};
    return FrDirectional(bracket, x, w, t, dx_a, w_dot ? w_dot : zero_w.data(), 1.0);
  }
};

StepInputT<double> StepInput(const ControlInput& in) {
  return {in.t, in.x, in.w, in.w_dot, in.y_d};
}

}  // namespace

BacksteppingController::Rates BacksteppingController::ScheduledRates(double v) const noexcept {
  const ScheduleBracket at = BracketSchedule(gains_.schedule, v);
  std::array<double, kMaxStates> sigma{};
  for (int k = 0; k < r_; ++k) sigma[static_cast<size_t>(k)] = at.LerpSigma(static_cast<size_t>(k));
  return control_internal::MakeRates(options_.period_s, r_, sigma.data(),
                                     at.Lerp(&ScheduledGains::k_s1), at.Lerp(&ScheduledGains::k_z1),
                                     at.Lerp(&ScheduledGains::k_z2), at.Lerp(&ScheduledGains::eps1),
                                     at.Lerp(&ScheduledGains::eps2));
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
  fixed_ = control_internal::MakeRates(options.period_s, r_, gains.sigma.data(), gains.k_s1,
                                       gains.k_z1, gains.k_z2, gains.eps1, gains.eps2);
  alpha_tau_ = control_internal::DifferenceAlpha(options.period_s, gains.s2d.tau);
}

void BacksteppingController::Reset(State* state) const { *state = State{}; }

// The step is the body of backstepping_step.h on double, with this sample's model (the family's at
// the measured speed) and gains (the schedule's at the measured speed, else the fixed ones).
void BacksteppingController::Step(const Input& in, State* st, Output* out) const noexcept {
  const BracketModel model{n_, r_, ModelAtSpeed(*model_, options_.model_family, in.speed)};
  Rates scheduled;
  const Rates* rates = &fixed_;
  if (!gains_.schedule.empty()) {
    const double v = std::isfinite(in.speed) ? in.speed : options_.speed_mps;
    if (std::isfinite(v)) {
      scheduled = ScheduledRates(v);
      rates = &scheduled;
    }
  }
  control_internal::StepConstantsT<double> k;
  k.rates = rates;
  k.u_min = options_.u_min;
  k.u_max = options_.u_max;
  k.d1_hat0 = options_.d1_hat0;
  k.d2_hat0 = options_.d2_hat0;
  k.alpha_tau = alpha_tau_;
  k.period_s = options_.period_s;
  k.rate_max = options_.rate_max;
  k.observer = options_.observer;
  k.s2d = gains_.s2d.kind;
  const S2dSource& lv = gains_.s2d;
  one_run::Step<ScalarLaneOps>(model, k, StepInput(in), st, out, [&](double s2d) {
    const LevantDifferentiator diff{lv.L, lv.lambda0, lv.lambda1};
    return diff.Step(s2d, options_.period_s, lv.substeps, &st->levant);
  });
}

void BacksteppingController::ContinuousInitialState(const Input& in, double* z) const noexcept {
  z[0] = 0.0;                                            // e₀
  z[1] = options_.d1_hat0 - in.x[r_ - 1] / gains_.eps1;  // ξ₁, eq. (7)
  z[2] = options_.d2_hat0 - in.x[n_ - 1] / gains_.eps2;  // ξ₂
  z[3] = 0.0;                                            // φ₂
  const BracketModel model{n_, r_, ModelAtSpeed(*model_, options_.model_family, in.speed)};
  const ModelSample m = model.Sample(in.x, in.w, in.t);
  Output out;
  one_run::Surfaces<ScalarLaneOps>(model, StepInput(in), 0.0,
                                   options_.observer ? options_.d1_hat0 : 0.0, m, fixed_, &out);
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
  // The continuous form runs the fixed gains (no schedule).
  const BracketModel model{n_, r_, ModelAtSpeed(*model_, options_.model_family, in.speed)};
  const ModelSample m = model.Sample(in.x, in.w, in.t);
  const SpeedModelFamily::Bracket& b = model.bracket;
  out->model = b.hi == b.lo || b.f == 0.0 ? b.lo : nullptr;  // EvaluateModel's lo alone
  out->model_f_r = m.f_r;
  out->model_f_n = m.f_n;
  out->model_g = m.g;
  out->model_s2 = m.s2;
  one_run::Surfaces<ScalarLaneOps>(model, StepInput(in), e0, d1_hat, m, fixed_, out);
  out->d2_hat = d2_hat;
  out->phi2 = z[3];
  const double drift1 = m.f_r + m.s2;
  switch (gains_.s2d.kind) {
    case S2dSourceKind::kModel:
      out->s2d_dot =
          one_run::ModelS2dDot<ScalarLaneOps>(model, StepInput(in), drift1, fixed_, *out);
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
  bool finite = true;
  const double u = one_run::ComputeInput<ScalarLaneOps>(model, x, m, fixed_, options_.u_min,
                                                        options_.u_max, out, &finite);
  if (!finite) out->finite = false;
  z_dot[0] = x[0] - in.y_d[0];  // ė₀ = e₁
  // eq. (8)
  z_dot[1] = -(xi1 + x[r_ - 1] / gains_.eps1) / gains_.eps1 - drift1 / gains_.eps1;
  z_dot[2] = -(xi2 + x[n_ - 1] / gains_.eps2) / gains_.eps2 - (m.f_n + m.g * u) / gains_.eps2;
  z_dot[3] = -gains_.k_z2 * Sgn(out->z2);
}

}  // namespace bstune

// The controller's model over the forward speed (speed_family.h).
#include "bstune/model/speed_family.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace bstune {

SpeedModelFamily::SpeedModelFamily(double speed_min, double speed_step,
                                   std::vector<std::shared_ptr<const CoupledModel>> models)
    : speed_min_(speed_min), speed_step_(speed_step), models_(std::move(models)) {
  if (!(speed_min > 0.0) || !std::isfinite(speed_min) || !(speed_step > 0.0) ||
      !std::isfinite(speed_step)) {
    throw ConfigError("", "model", "a model family needs a speed and a step > 0");
  }
  if (models_.empty() || static_cast<int>(models_.size()) > kMaxModels) {
    throw ConfigError("", "model",
                      "a model family holds 1 to " + std::to_string(kMaxModels) + " models");
  }
  const CoupledModel& first = *models_.front();
  for (size_t k = 0; k < models_.size(); ++k) {
    const CoupledModel& m = *models_[k];
    const std::string at = " at " + std::to_string(speed_min + speed_step * k) + " m/s";
    if (m.n() != first.n() || m.r() != first.r() || m.num_w() != first.num_w()) {
      throw ConfigError("", "model", "the family's models differ in (n, r, num_w)" + at);
    }
    // Each a_{r+1} + … + a_n s^{n−r−1} Hurwitz; for n − r ≤ 3 (eq. (83): 2) that set is a convex
    // cone (same signs), so the interpolated models between two grid points satisfy it too.
    if (auto e = m.CheckAssumption2()) throw ConfigError("", "model", e->message() + at);
  }
  if (first.n() - first.r() > 3) {
    throw ConfigError("", "model",
                      "a model family needs n - r <= 3 (Assumption 2 holds between its points)");
  }
}

SpeedModelFamily::Bracket SpeedModelFamily::At(double v) const noexcept {
  const int n = size();
  Bracket b;
  b.lo = b.hi = models_.front().get();
  if (n == 1 || !std::isfinite(v)) return b;
  const double pos = std::clamp((v - speed_min_) / speed_step_, 0.0, static_cast<double>(n - 1));
  const int k = std::min(static_cast<int>(pos), n - 2);
  b.lo = models_[static_cast<size_t>(k)].get();
  b.hi = models_[static_cast<size_t>(k) + 1].get();
  b.f = pos - k;
  return b;
}

void EvaluateModel(const CoupledModel& model, const double* x, const double* w, double t,
                   ModelSample* out) noexcept {
  model.Evaluate(x, w, t, &out->f_r, &out->f_n, &out->g);
  out->s2 = model.VirtualInput(x);
  const std::span<const double> a = model.a_coefficients();
  std::copy(a.begin(), a.end(), out->a.begin());
}

SpeedModelFamily::Bracket ModelAtSpeed(const CoupledModel& fixed, const SpeedModelFamily* family,
                                       double speed) noexcept {
  if (family && std::isfinite(speed)) return family->At(speed);
  return {&fixed, &fixed, 0.0};
}

void EvaluateModel(const SpeedModelFamily::Bracket& b, const double* x, const double* w, double t,
                   ModelSample* out) noexcept {
  EvaluateModel(*b.lo, x, w, t, out);
  if (b.hi == b.lo || b.f == 0.0) return;
  ModelSample hi;
  EvaluateModel(*b.hi, x, w, t, &hi);
  const double f = b.f;
  out->f_r += f * (hi.f_r - out->f_r);
  out->f_n += f * (hi.f_n - out->f_n);
  out->g += f * (hi.g - out->g);
  out->s2 += f * (hi.s2 - out->s2);
  const int m = b.lo->n() - b.lo->r();
  for (int i = 0; i < m; ++i) out->a[i] += f * (hi.a[i] - out->a[i]);
}

double FrDirectional(const SpeedModelFamily::Bracket& b, const double* x, const double* w, double t,
                     const double* dx_a, const double* dw, double dt) noexcept {
  double d_lo = 0.0;
  b.lo->f_r_directional(x, w, t, dx_a, dw, dt, &d_lo);
  if (b.hi == b.lo || b.f == 0.0) return d_lo;
  double d_hi = 0.0;
  b.hi->f_r_directional(x, w, t, dx_a, dw, dt, &d_hi);
  return d_lo + b.f * (d_hi - d_lo);
}

}  // namespace bstune

// The controller's model over the forward speed: copies of one model on a uniform grid of speeds,
// evaluated at the two that bracket the measured v_x and interpolated linearly (eq. (83)'s
// coefficients scale with 1/v_x, so a model held at one speed is wrong once braking slows the
// car). Built once, const; evaluation allocates nothing
// (docs/equations.md#a-model-over-speed).
#pragma once

#include <array>
#include <memory>
#include <vector>

#include "bstune/common.h"
#include "bstune/model/coupled_model.h"

namespace bstune {

/// A model's outputs at one point (x, w, t).
struct ModelSample {
  double f_r = 0.0, f_n = 0.0, g = 0.0;
  double s2 = 0.0;                     ///< Σ a_i x_i, eq. (18)
  std::array<double, kMaxStates> a{};  ///< a_{r+1} … a_n
};

class SpeedModelFamily {
 public:
  static constexpr int kMaxModels = 4096;

  /// models[k] holds at speed_min + k·speed_step [m/s]; all of the same (n, r, num_w), each
  /// satisfying Assumption 2. Throws ConfigError (field "model") otherwise, or for more than
  /// kMaxModels, a non-positive step or speed.
  SpeedModelFamily(double speed_min, double speed_step,
                   std::vector<std::shared_ptr<const CoupledModel>> models);

  double speed_min() const { return speed_min_; }
  double speed_max() const { return speed_min_ + speed_step_ * (size() - 1); }
  double speed_step() const { return speed_step_; }
  int size() const { return static_cast<int>(models_.size()); }
  const CoupledModel& model(int k) const { return *models_[static_cast<size_t>(k)]; }

  /// The bracketing models at v (clamped at the ends) and the weight f of the upper one.
  struct Bracket {
    const CoupledModel* lo = nullptr;
    const CoupledModel* hi = nullptr;
    double f = 0.0;
  };
  Bracket At(double v) const noexcept;

 private:
  double speed_min_ = 0.0;
  double speed_step_ = 1.0;
  std::vector<std::shared_ptr<const CoupledModel>> models_;
};

/// The model of one controller sample: `family`'s bracket at a measured `speed`, else the
/// `fixed` model alone (lo = hi = fixed, f = 0), so a controller evaluates both the same way.
SpeedModelFamily::Bracket ModelAtSpeed(const CoupledModel& fixed, const SpeedModelFamily* family,
                                       double speed) noexcept;
/// One model's outputs.
void EvaluateModel(const CoupledModel& model, const double* x, const double* w, double t,
                   ModelSample* out) noexcept;
/// f_r, f_n, g, s₂ and a_i of a bracket, interpolated (one evaluation when lo = hi).
void EvaluateModel(const SpeedModelFamily::Bracket& b, const double* x, const double* w, double t,
                   ModelSample* out) noexcept;
/// f_r's directional derivative (CoupledModel::f_r_directional) of a bracket, interpolated.
double FrDirectional(const SpeedModelFamily::Bracket& b, const double* x, const double* w, double t,
                     const double* dx_a, const double* dw, double dt) noexcept;

}  // namespace bstune

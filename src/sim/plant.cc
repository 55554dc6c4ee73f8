#include "bstune/sim/plant.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "bstune/common.h"
#include "bstune/model/plants.h"
#include "plant_rhs.h"

namespace bstune {

CoupledTruthPlant::CoupledTruthPlant(std::shared_ptr<const CoupledModel> model, Disturbance d1,
                                     Disturbance d2)
    : model_(std::move(model)), d1_(std::move(d1)), d2_(std::move(d2)) {
  if (!model_) throw ConfigError("", "plant", "no model");
  if (d1_.MaxStateIndex() >= model_->n()) {
    throw ConfigError("", "disturbances.d1",
                      "refers to x" + std::to_string(d1_.MaxStateIndex() + 1) +
                          " but the plant has n = " + std::to_string(model_->n()));
  }
  if (d2_.MaxStateIndex() >= model_->n()) {
    throw ConfigError("", "disturbances.d2",
                      "refers to x" + std::to_string(d2_.MaxStateIndex() + 1) +
                          " but the plant has n = " + std::to_string(model_->n()));
  }
}

void CoupledTruthPlant::Derivative(double t, const double* x, double u, const double* w,
                                   double* x_dot) const {
  double f_r, f_n, g;
  model_->Evaluate(x, w, t, &f_r, &f_n, &g);
  DerivativeGiven(t, x, u, f_r, f_n, g, model_->VirtualInput(x), x_dot);
}

void CoupledTruthPlant::DerivativeGiven(double t, const double* x, double u, double f_r, double f_n,
                                        double g, double s2, double* x_dot) const {
  sim_internal::CoupledRhs(
      model_->n(), model_->r(), x, s2, [f_r] { return f_r; }, [f_n] { return f_n; },
      [g] { return g; }, u, d1_.Value(t, x), d2_.Value(t, x), x_dot);
}

void CoupledTruthPlant::Output(double /*t*/, const double* x, double* y) const {
  for (int i = 0; i < model_->n(); ++i) y[i] = x[i];
}

void CoupledTruthPlant::Disturbances(double t, const double* x, double* d1, double* d2) const {
  *d1 = d1_.Value(t, x);
  *d2 = d2_.Value(t, x);
}

void Plant::Integrate(const Rk4Segment& segment, double* x, Rk4Scratch* scratch) const {
  Rk4Integrate(segment, num_states(), x, scratch,
               [this](double t, const double* xs, double u, const double* w, double* x_dot) {
                 Derivative(t, xs, u, w, x_dot);
               });
}

namespace {

// The coupled plant with the model's functions known at compile time (its right-hand side is
// plant_rhs.h's, as the lock-step lanes have it).
template <class Functions>
class CoupledTruthPlantT final : public CoupledTruthPlant {
 public:
  CoupledTruthPlantT(std::shared_ptr<const CoupledModel> model, const Functions& functions,
                     Disturbance d1, Disturbance d2)
      : CoupledTruthPlant(std::move(model), std::move(d1), std::move(d2)), functions_(functions) {
    const auto a = model_->a_coefficients();
    for (size_t i = 0; i < a.size(); ++i) a_[i] = a[i];
  }

  void Integrate(const Rk4Segment& segment, double* x, Rk4Scratch* scratch) const override {
    const int n = model_->n();
    const int r = model_->r();
    // The time-only parts of d₁, d₂ depend on the stage time alone: RK4's two midpoint stages
    // share one, and a step's end is the next step's start, so cache the last time.
    double cached_t = std::numeric_limits<double>::quiet_NaN();
    double d1_time = 0.0, d2_time = 0.0;
    Rk4Integrate(
        segment, n, x, scratch,
        [&](double t, const double* xs, double u, const double* w, double* x_dot) {
          if (t != cached_t) {
            cached_t = t;
            d1_time = d1_.time_part().Value(t);
            d2_time = d2_.time_part().Value(t);
          }
          sim_internal::CoupledRhs(
              n, r, xs, VirtualInputOf(n, r, a_, xs), [&] { return functions_.f_r(xs, w, t); },
              [&] { return functions_.f_n(xs, w, t); }, [&] { return functions_.g(xs, w, t); }, u,
              sim_internal::DisturbanceParts{d1_time, [&] { return d1_.StateValue(xs); }},
              sim_internal::DisturbanceParts{d2_time, [&] { return d2_.StateValue(xs); }}, x_dot);
        });
  }

 private:
  Functions functions_;
  std::array<double, kMaxStates> a_{};
};

template <class Functions>
std::shared_ptr<const CoupledTruthPlant> TryInlined(const std::shared_ptr<const CoupledModel>& m,
                                                    Disturbance* d1, Disturbance* d2) {
  if (const auto* typed = dynamic_cast<const CoupledModelT<Functions>*>(m.get())) {
    return std::make_shared<CoupledTruthPlantT<Functions>>(m, typed->functions(), std::move(*d1),
                                                           std::move(*d2));
  }
  return nullptr;
}

}  // namespace

std::shared_ptr<const CoupledTruthPlant> MakeCoupledTruthPlant(
    std::shared_ptr<const CoupledModel> model, Disturbance d1, Disturbance d2) {
  if (auto p = TryInlined<PaperExample81Functions>(model, &d1, &d2)) return p;
  if (auto p = TryInlined<LinearCoupledFunctions>(model, &d1, &d2)) return p;
  return std::make_shared<CoupledTruthPlant>(std::move(model), std::move(d1), std::move(d2));
}

BrakingLateralPlant::BrakingLateralPlant(const LateralCoefficients& reference, double mass_kg)
    : reference_(reference), values_(reference.Values()), mass_kg_(mass_kg) {
  if (!(mass_kg > 0.0) || !std::isfinite(mass_kg)) {
    throw ConfigError("", "slows_under_braking", "needs the car's mass (> 0)");
  }
  if (!(reference.vx > 0.0) || !std::isfinite(reference.vx)) {
    throw ConfigError("", "speed_kmh", "the model's speed must be > 0");
  }
  for (double v : values_) {
    if (!std::isfinite(v)) throw ConfigError("", "plant", "a coefficient is not finite");
  }
}

void BrakingLateralPlant::Derivative(double /*t*/, const double* x, double u, const double* w,
                                     double* x_dot) const {
  one_run::BrakingLateralRhs<ScalarLaneOps>(values_.data(), reference_.vx, mass_kg_, x, u, w,
                                            x_dot);
}

void BrakingLateralPlant::Integrate(const Rk4Segment& segment, double* x,
                                    Rk4Scratch* scratch) const {
  Plant::Integrate(segment, x, scratch);
  x[4] = std::max(x[4], 0.0);
}

void BrakingLateralPlant::Output(double /*t*/, const double* x, double* y) const {
  for (int i = 0; i < 4; ++i) y[i] = x[i];
}

void BrakingLateralPlant::Disturbances(double /*t*/, const double* /*x*/, double* d1,
                                       double* d2) const {
  *d1 = *d2 = std::numeric_limits<double>::quiet_NaN();
}

std::string BrakingLateralPlant::Describe() const {
  return "lateral error model (83) from " + std::to_string(reference_.vx) +
         " m/s, slowed by the brakes (m = " + std::to_string(mass_kg_) + " kg)";
}

}  // namespace bstune

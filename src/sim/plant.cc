#include "bstune/sim/plant.h"

namespace bstune {

CoupledTruthPlant::CoupledTruthPlant(std::shared_ptr<const CoupledModel> model, Disturbance d1,
                                     Disturbance d2)
    : model_(std::move(model)), d1_(std::move(d1)), d2_(std::move(d2)) {
  if (!model_) throw ConfigError("plant: no model");
  if (d1_.MaxStateIndex() >= model_->n()) {
    throw ConfigError("disturbances.d1: refers to x" + std::to_string(d1_.MaxStateIndex() + 1) +
                      " but the plant has n = " + std::to_string(model_->n()));
  }
  if (d2_.MaxStateIndex() >= model_->n()) {
    throw ConfigError("disturbances.d2: refers to x" + std::to_string(d2_.MaxStateIndex() + 1) +
                      " but the plant has n = " + std::to_string(model_->n()));
  }
}

void CoupledTruthPlant::Derivative(double t, const double* x, double u, const double* w,
                                   double* x_dot) const {
  const int n = model_->n();
  const int r = model_->r();
  double f_r, f_n, g;
  model_->Evaluate(x, w, t, &f_r, &f_n, &g);
  for (int i = 0; i < n - 1; ++i) x_dot[i] = x[i + 1];  // chains of integrators, eq. (1)
  x_dot[r - 1] = f_r + model_->VirtualInput(x) + d1_.Value(t, x);
  x_dot[n - 1] = f_n + g * u + d2_.Value(t, x);
}

void CoupledTruthPlant::Output(double /*t*/, const double* x, double* y) const {
  for (int i = 0; i < model_->n(); ++i) y[i] = x[i];
}

void CoupledTruthPlant::Disturbances(double t, const double* x, double* d1, double* d2) const {
  *d1 = d1_.Value(t, x);
  *d2 = d2_.Value(t, x);
}

}  // namespace bstune

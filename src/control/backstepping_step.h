// Internal: the proposed controller's step, eqs. (7)–(8), (13)–(20) and (45), written once on any
// lane type (lane_ops.h), in backstepping_step.inc: BacksteppingController::Step instantiates it on
// double (one_run:: below), the lock-step kernel on its lane vectors. Here: what the step reads and
// writes, and the rates. The discretisation is in docs/discretisation.md.
#pragma once

#include <array>
#include <limits>

#include "bstune/control/backstepping_controller.h"
#include "lane_ops.h"

namespace bstune::control_internal {

template <class T>
using RatesT = BacksteppingRatesT<T>;

/// The rates of gains σ, k_s1, k_z1, k_z2, ε₁, ε₂ at period T (r of σ): the one place they are
/// computed, for the controller and for the lanes.
inline RatesT<double> MakeRates(double period_s, int r, const double* sigma, double k_s1,
                                double k_z1, double k_z2, double eps1, double eps2) noexcept {
  const double T = period_s;
  RatesT<double> g{};
  for (int i = 0; i < r; ++i) g.sigma[static_cast<size_t>(i)] = sigma[i];
  g.k_s1 = k_s1;
  g.k_z1 = k_z1;
  g.k_z2 = k_z2;
  g.alpha1 = std::exp(-T / eps1);
  g.alpha2 = std::exp(-T / eps2);
  g.beta1 = -std::expm1(-T / eps1) / T;
  g.beta2 = -std::expm1(-T / eps2) / T;
  return g;
}

/// exp(−T/τ) of the `difference` source's low-pass (0 without one).
inline double DifferenceAlpha(double period_s, double tau) noexcept {
  return tau > 0.0 ? std::exp(-period_s / tau) : 0.0;
}

/// What the step reads besides the model and the state.
template <class T>
struct StepConstantsT {
  const RatesT<T>* rates;
  T u_min, u_max;      ///< the known actuator limits
  T d1_hat0, d2_hat0;  ///< the DOB's initial estimates
  T alpha_tau;         ///< DifferenceAlpha
  // Shared.
  double period_s;
  double rate_max;  ///< [u/s]; infinite: none
  bool observer;
  S2dSourceKind s2d;
};

/// What the controller measures (ControlInput on lane type T): x and w, ẇ per lane, y_d … y_d^(r+1)
/// and t shared.
template <class T>
struct StepInputT {
  double t;
  const T* x;
  const T* w;
  const T* w_dot;
  const double* y_d;
};

/// What a lane's step gives (the fields of BacksteppingController::Output it writes), e₀ … e_r
/// for r < kMaxR.
template <class T, class Mk, int kMaxR>
struct StepOutputT {
  T u;
  std::array<T, kMaxR + 1> e;
  T s1, s2, s2d, s2d_dot, z2, phi1, phi2, d1_hat, d2_hat;
  Mk finite;
};
}  // namespace bstune::control_internal

// The body for one run (lane_ops.h's ScalarLaneOps).
namespace bstune::one_run {
using namespace control_internal;
#include "backstepping_step.inc"
}  // namespace bstune::one_run

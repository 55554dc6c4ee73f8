// Levant's first-order robust exact differentiator (Levant 1998; recursive form of 2003):
//   ż₀ = z₁ − λ₁ √L |z₀ − f|^½ sgn(z₀ − f),   ż₁ = −λ₀ L sgn(z₀ − f)
// with L a bound on |f̈|; z₁ → ḟ in finite time without noise, with accuracy ~ √(δL) for noise
// of size δ. Discretised by forward Euler with the input held over the period (optionally in
// sub-steps); in discrete time the accuracy is of order λ₀ L T.
#pragma once

#include "bstune/common.h"

namespace bstune {

struct LevantDifferentiator {
  double L = 1.0;
  double lambda0 = 1.1;
  double lambda1 = 1.5;

  struct State {
    bool started = false;
    double z0 = 0.0;  ///< estimate of f
    double z1 = 0.0;  ///< estimate of ḟ
  };

  /// Takes the sample f at the start of a period of `period_s` and returns the estimate of ḟ
  /// (z₁ after the update). The first call initialises z₀ = f, z₁ = 0.
  double Step(double f, double period_s, int substeps, State* s) const noexcept {
    if (!s->started) {
      s->z0 = f;
      s->z1 = 0.0;
      s->started = true;
    }
    const double dt = period_s / substeps;
    const double sqrt_gain = lambda1 * std::sqrt(L);
    const double sign_gain = lambda0 * L;
    for (int j = 0; j < substeps; ++j) {
      const double err = s->z0 - f;
      s->z0 += dt * (s->z1 - sqrt_gain * SqrtSgn(err));
      s->z1 -= dt * sign_gain * Sgn(err);
    }
    return s->z1;
  }

  /// Continuous-time right-hand side (for the continuous simulation mode).
  void Derivatives(double f, const State& s, double* z0_dot, double* z1_dot) const noexcept {
    const double err = s.z0 - f;
    *z0_dot = s.z1 - lambda1 * std::sqrt(L) * SqrtSgn(err);
    *z1_dot = -lambda0 * L * Sgn(err);
  }
};

}  // namespace bstune

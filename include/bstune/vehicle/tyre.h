// Magic-formula tyre with combined slip (theoretical-slip method).
//
//   pure slip:      F(σ) = D sin(C atan(Bσ − E(Bσ − atan Bσ))),   D = μ F_z
//   combined slip:  σ_x = κ/(1 + κ), σ_y = tan α/(1 + κ), σ = |(σ_x, σ_y)|,
//                   F_x = (σ_x/σ) F_x(σ), F_y = (σ_y/σ) F_y(σ)
// Both pure-slip curves peak at D, so |(F_x, F_y)| ≤ μ F_z for every slip (the friction ellipse
// is a circle). Small-slip stiffness: ∂F_y/∂α = B_y C_y D, ∂F_x/∂κ = B_x C_x D.
#pragma once

#include <cmath>

namespace bstune {

struct MagicFormulaTyre {
  double mu = 1.0;
  double B_x = 10.0, C_x = 1.65, E_x = 0.0;
  double B_y = 10.0, C_y = 1.9, E_y = 0.97;

  static double Curve(double B, double C, double E, double sigma) {
    const double bs = B * sigma;
    // E = 0 (a longitudinal curve without curvature factor): the same value without the inner
    // atan (bs − 0·(bs − atan bs) is bs exactly).
    if (E == 0.0) return std::sin(C * std::atan(bs));
    return std::sin(C * std::atan(bs - E * (bs - std::atan(bs))));
  }

  /// Forces in the wheel frame for longitudinal slip κ, slip angle α [rad] and load F_z ≥ 0.
  void Forces(double kappa, double alpha, double Fz, double* Fx, double* Fy) const {
    const double D = mu * (Fz > 0.0 ? Fz : 0.0);
    const double denom = 1.0 + (kappa > -0.99 ? kappa : -0.99);
    const double sx = kappa / denom;
    const double sy = std::tan(alpha) / denom;
    const double s = std::hypot(sx, sy);
    if (s < 1e-12) {  // the linear limit
      *Fx = B_x * C_x * D * sx;
      *Fy = B_y * C_y * D * sy;
      return;
    }
    *Fx = sx / s * D * Curve(B_x, C_x, E_x, s);
    *Fy = sy / s * D * Curve(B_y, C_y, E_y, s);
  }
};

}  // namespace bstune

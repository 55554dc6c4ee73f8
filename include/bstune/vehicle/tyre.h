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

  /// tan α for the wheel's lateral and (non-negative) longitudinal velocities, α =
  /// −atan2(v_lat, |v_long|), as their ratio, without the two calls (within a few ulp of
  /// tan∘atan2). Held at ∓tan of the double nearest π/2 (1.633e16), as tan∘atan2 is, where the
  /// wheel moves sideways only; ∓0 at rest; a NaN stays one.
  static double TanSlipAngle(double v_lat, double abs_long) {
    constexpr double kTanHalfPi = 16331239353195370.0;  // tan(atan2(1, 0)) in double
    const double t = -v_lat / abs_long;
    if (std::abs(t) > kTanHalfPi) return std::copysign(kTanHalfPi, t);
    if (std::isnan(t) && v_lat == 0.0 && abs_long == 0.0) return -v_lat;
    return t;
  }

  /// Forces in the wheel frame for longitudinal slip κ, slip angle α [rad] and load F_z ≥ 0.
  void Forces(double kappa, double alpha, double Fz, double* Fx, double* Fy) const {
    ForcesFromTan(kappa, std::tan(alpha), Fz, Fx, Fy);
  }

  /// The same from tan α, which the vehicle forms as the ratio of the wheel's velocities.
  void ForcesFromTan(double kappa, double tan_alpha, double Fz, double* Fx, double* Fy) const {
    const double D = mu * (Fz > 0.0 ? Fz : 0.0);
    const double denom = 1.0 + (kappa > -0.99 ? kappa : -0.99);
    const double sx = kappa / denom;
    const double sy = tan_alpha / denom;
    // |σ| without hypot's scaling: |σ_x| ≤ 99 and |σ_y| ≤ 1.7e18, far from overflow.
    const double s = std::sqrt(sx * sx + sy * sy);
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

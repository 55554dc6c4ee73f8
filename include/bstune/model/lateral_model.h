// The lateral error model of eq. (83): its 11 coefficients from a vehicle's parameters, their
// dependence on the speed, its right-hand side and its matrices, each written once on any scalar
// type (double for the vehicle and the scenarios, ceres::Jet for identification, the lock-step
// lanes). The equations and their mapping onto the coupled normal form:
// docs/equations.md#the-lateral-error-model-83.
#pragma once

#include <array>

namespace bstune {

/// The 11 coefficients of eq. (83) at one speed.
struct LateralCoefficients {
  double a22 = 0, a23 = 0, a24 = 0, a42 = 0, a43 = 0, a44 = 0;
  double b_d2 = 0, b_d4 = 0, b_w2 = 0, b_w4 = 0, b_F4 = 0;
  double vx = 0;  ///< the speed they hold at [m/s]

  /// Index of each coefficient in kNames and Values().
  enum Index : int { kA22 = 0, kA23, kA24, kA42, kA43, kA44, kBd2, kBd4, kBw2, kBw4, kBF4 };
  static constexpr int kCount = 11;
  static constexpr std::array<const char*, kCount> kNames = {
      "a22", "a23", "a24", "a42", "a43", "a44", "b_d2", "b_d4", "b_w2", "b_w4", "b_F4"};
  std::array<double, kCount> Values() const {
    return {a22, a23, a24, a42, a43, a44, b_d2, b_d4, b_w2, b_w4, b_F4};
  }
  /// From values in kNames order.
  static LateralCoefficients FromValues(const double* c, double vx) {
    LateralCoefficients l;
    l.a22 = c[kA22], l.a23 = c[kA23], l.a24 = c[kA24], l.a42 = c[kA42], l.a43 = c[kA43];
    l.a44 = c[kA44], l.b_d2 = c[kBd2], l.b_d4 = c[kBd4], l.b_w2 = c[kBw2], l.b_w4 = c[kBw4];
    l.b_F4 = c[kBF4];
    l.vx = vx;
    return l;
  }
};

/// eq. (83): the coefficients in kNames order from C_f, C_r, I_z (any scalar type) with the
/// known m, l_f, l_r, t_w, at speed vx [m/s].
template <class T>
void LateralCoefficientsOf(const T& Cf, const T& Cr, const T& Iz, double m, double lf, double lr,
                           double tw, double vx, T* c) {
  using L = LateralCoefficients;
  c[L::kA22] = -(Cf + Cr) / (m * vx);
  c[L::kA23] = (Cf + Cr) / m;
  c[L::kA24] = (Cr * lr - Cf * lf) / (m * vx);
  c[L::kA42] = (Cr * lr - Cf * lf) / (Iz * vx);
  c[L::kA43] = (Cf * lf - Cr * lr) / Iz;
  c[L::kA44] = -(Cf * lf * lf + Cr * lr * lr) / (Iz * vx);
  c[L::kBd2] = Cf / m;
  c[L::kBd4] = Cf * lf / Iz;
  c[L::kBw2] = (Cr * lr - Cf * lf) / (m * vx) - T(vx);
  c[L::kBw4] = -(Cf * lf * lf + Cr * lr * lr) / (Iz * vx);
  c[L::kBF4] = T(tw) / (2.0 * Iz);
}

/// eq. (83)'s dependence on the speed: the coefficients at vx from those `ref` at vx_ref (a22,
/// a24, a42, a44, b_w4 ∝ 1/vx; b_w2 + vx ∝ 1/vx; a23, a43, b_d2, b_d4, b_F4 do not depend on vx).
/// T: the coefficients' type (double, ceres::Jet, a lane vector), S: the speeds'.
template <class T, class S>
void LateralCoefficientsAtSpeed(const T* ref, const S& vx_ref, const S& vx, T* c) {
  using L = LateralCoefficients;
  const S s = vx_ref / vx;
  for (int i = 0; i < L::kCount; ++i) c[i] = ref[i];
  for (int i : {L::kA22, L::kA24, L::kA42, L::kA44, L::kBw4}) c[i] = ref[i] * s;
  c[L::kBw2] = (ref[L::kBw2] + vx_ref) * s - vx;
}

/// No offset on a row of LateralErrorRhs.
struct NoOffset {};
template <class T>
const T& WithOffset(const T& v, NoOffset) {
  return v;
}
template <class T, class O>
auto WithOffset(const T& v, const O& offset) {
  return v + offset;
}

/// eq. (83)'s right-hand side, the one definition: ė from the coefficients c (kNames order), the
/// state e = (e₁ … e₄), δ, ψ̇_des and the brake force F, on any number types (the braked plant,
/// identification's model with its per-log offsets added last to rows 2 and 4, the lock-step
/// lanes). Each row sums left to right in the order of the equation above.
template <class C, class T, class D, class P, class F, class O = NoOffset>
inline __attribute__((always_inline)) void LateralErrorRhs(const C* c, const T* e, const D& delta,
                                                           const P& psi_dot_des, const F& force,
                                                           T* e_dot, const O& offset2 = {},
                                                           const O& offset4 = {}) {
  using L = LateralCoefficients;
  e_dot[0] = e[1];
  e_dot[1] = WithOffset(c[L::kA22] * e[1] + c[L::kA23] * e[2] + c[L::kA24] * e[3] +
                            c[L::kBd2] * delta + c[L::kBw2] * psi_dot_des,
                        offset2);
  e_dot[2] = e[3];
  e_dot[3] = WithOffset(c[L::kA42] * e[1] + c[L::kA43] * e[2] + c[L::kA44] * e[3] +
                            c[L::kBd4] * delta + c[L::kBw4] * psi_dot_des + c[L::kBF4] * force,
                        offset4);
}

/// eq. (83) as matrices: ė = A e + B (δ, ψ̇_des, F), A 4×4 and B 4×3 row-major, from the
/// coefficients c (kNames order); what LateralErrorRhs evaluates.
inline void LateralErrorMatrices(const double* c, double* A, double* B) {
  using L = LateralCoefficients;
  for (int i = 0; i < 16; ++i) A[i] = 0.0;
  for (int i = 0; i < 12; ++i) B[i] = 0.0;
  A[0 * 4 + 1] = 1.0;
  A[1 * 4 + 1] = c[L::kA22], A[1 * 4 + 2] = c[L::kA23], A[1 * 4 + 3] = c[L::kA24];
  A[2 * 4 + 3] = 1.0;
  A[3 * 4 + 1] = c[L::kA42], A[3 * 4 + 2] = c[L::kA43], A[3 * 4 + 3] = c[L::kA44];
  B[1 * 3 + 0] = c[L::kBd2], B[1 * 3 + 1] = c[L::kBw2];
  B[3 * 3 + 0] = c[L::kBd4], B[3 * 3 + 1] = c[L::kBw4], B[3 * 3 + 2] = c[L::kBF4];
}

}  // namespace bstune

// BrakingLateralPlant's right-hand side on any lane type (plant_rhs.h), without an include guard
// or a namespace: plant_rhs.h includes it for one run, the lock-step kernel once in each
// instruction-set region.

/// BrakingLateralPlant on (e₁ … e₄, v_x): eq. (83) (LateralErrorRhs) at the coefficients of
/// max(v_x, kMinSpeed) from `ref` at vx_ref, and v̇_x = −|F_bs| / m while v_x > 0.
template <class Ops, class T, class U, class W>
BSTUNE_LANES void BrakingLateralRhs(const T* ref, const T& vx_ref, const T& mass, const T* x,
                                    const U& u, const W* w, T* x_dot) {
  constexpr double kMin = BrakingLateralPlant::kMinSpeed;
  const T v = Ops::Select(x[4] < kMin, Ops::Splat(kMin), x[4]);  // std::max(v_x, kMin)
  T c[LateralCoefficients::kCount];
  bstune::LateralCoefficientsAtSpeed(ref, vx_ref, v, c);
  bstune::LateralErrorRhs(c, x, w[0], w[1], u, x_dot);
  x_dot[4] = Ops::Select(x[4] > 0.0, -Ops::Abs(u) / mass, Ops::Splat(0.0));  // F_bs on one side
}

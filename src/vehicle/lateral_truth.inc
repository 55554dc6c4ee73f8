// What the vehicle's sensors read of a lateral error plant, on any lane type (lateral_truth.h),
// without an include guard or a namespace: lateral_truth.h includes it for one run, the lock-step
// kernel once in each instruction-set region.

/// The truth at x = (e₁ … e₄), w = (δ, ψ̇_des), with ė₂ from the plant (at u = 0) and the speed
/// vx: e_y = e₁, e_ψ = e₃, κ = ψ̇_des / max(v_x, the braked plant's lowest speed), κ' = 0,
/// r = e₄ + ψ̇_des, a_y = ė₂ + v_x ψ̇_des, δ = w₁. `out` has those fields (SensorTruth's names).
template <class Ops, class T, class W, class Out>
BSTUNE_LANES void LateralTruth(const T* x, const W* w, const T& e2_dot, const T& vx, Out* out) {
  constexpr double kMin = BrakingLateralPlant::kMinSpeed;
  out->e_y = x[0];
  out->e_psi = x[2];
  // A stopped car (the braked plant at v_x = 0) sees the curvature at the plant's lowest speed.
  out->kappa = w[1] / Ops::Select(vx < kMin, Ops::Splat(kMin), vx);
  out->kappa_rate = Ops::Splat(0.0);
  out->yaw_rate = x[3] + w[1];
  out->vx = vx;
  out->ay = e2_dot + vx * w[1];
  out->delta = w[0];
}

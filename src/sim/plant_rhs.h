// Internal: the plants' right-hand sides, written once on any lane type
// (lane_ops.h): the simulator's plants instantiate them on double, the lock-step kernel on its
// lane vectors.
#pragma once

#include "bstune/model/lateral_model.h"
#include "bstune/sim/plant.h"
#include "lane_ops.h"

namespace bstune::sim_internal {

/// A disturbance's time part and state part (state(): called when the row adds it), added to a
/// row in that order (the inlined plants: the time part cached over a step's stages); a plain
/// value is added as one.
template <class StateFn>
struct DisturbanceParts {
  double time;
  StateFn state;
};
template <class StateFn>
DisturbanceParts(double, StateFn) -> DisturbanceParts<StateFn>;  // clang 14: no aggregate CTAD
template <class T>
BSTUNE_LANES T WithDisturbance(const T& v, double d) {
  return v + d;
}
template <class T, class StateFn>
BSTUNE_LANES T WithDisturbance(const T& v, const DisturbanceParts<StateFn>& d) {
  return v + d.time + d.state();
}
/// No disturbance, as the inlined plants add one without terms (+ 0 + 0).
inline constexpr auto kNoDisturbance = DisturbanceParts{0.0, [] { return 0.0; }};

/// eq. (1): ẋ_i = x_{i+1}, ẋ_r = f_r + s₂ + d₁, ẋ_n = f_n + g u + d₂, with s₂ (eq. (18)) given and
/// the model's f_r(), f_n(), g() at (x, w, t) called as the rows need them.
template <class T, class Fr, class Fn, class G, class U, class D1, class D2>
BSTUNE_LANES void CoupledRhs(int n, int r, const T* x, const T& s2, const Fr& f_r, const Fn& f_n,
                             const G& g, const U& u, const D1& d1, const D2& d2, T* x_dot) {
  for (int i = 0; i < n - 1; ++i) x_dot[i] = x[i + 1];  // chains of integrators
  x_dot[r - 1] = WithDisturbance(f_r() + s2, d1);
  x_dot[n - 1] = WithDisturbance(f_n() + g() * u, d2);
}

}  // namespace bstune::sim_internal

// BrakingLateralRhs (masks: braking_rhs.inc) for one run.
namespace bstune::one_run {
#include "braking_rhs.inc"
}  // namespace bstune::one_run

// Fixed-step classical Runge–Kutta (RK4) integration of a plant over part of a controller period.
//
// Contract (as Drake's integrators): on return x holds the state at t0 + steps·h. The plant input
// over the segment is the actuator's exact first-order lag response to a held command,
// u(τ) = u_target + (u_start − u_target) e^{−τ/lag} (τ since the period's start; lag = 0: held),
// or with a rate limit R, u̇ = clamp((u_target − u)/lag, −R, R): a ramp at ±R until the lag's own
// rate falls below R, then the exponential (lag = 0: the ramp up to the target); and the
// exogenous signals w are evaluated at each stage time.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "bstune/sim/signals.h"

namespace bstune {

/// The actuator's first-order lag from u_start toward a held u_target, with decay = e^{−τ/lag} at
/// the time τ since the period's start, on any number types (the lock-step lanes too).
template <class T, class D>
inline __attribute__((always_inline)) T LaggedInput(const T& u_target, const T& u_start,
                                                    const D& decay) {
  return u_target + (u_start - u_target) * decay;
}

/// e^{−τ/lag}: how much of the gap to the target is left τ after the period's start.
inline double LagDecay(double tau, double lag_s) { return std::exp(-tau / lag_s); }

struct HeldInput {
  double u_target = 0.0;
  double u_start = 0.0;
  double lag_s = 0.0;
  double rate_max = std::numeric_limits<double>::infinity();  ///< |u̇| ≤ rate_max [1/s]
  double At(double tau) const {
    if (!(rate_max < std::numeric_limits<double>::infinity())) {
      return lag_s > 0.0 ? LaggedInput(u_target, u_start, LagDecay(tau, lag_s)) : u_target;
    }
    const double gap = u_target - u_start;
    const double dir = gap >= 0.0 ? 1.0 : -1.0;
    const double band = rate_max * lag_s;  // below this gap the lag's rate is under R
    const double ramp = std::abs(gap) > band ? (std::abs(gap) - band) / rate_max : 0.0;
    if (tau <= ramp) return u_start + dir * rate_max * tau;
    if (!(lag_s > 0.0)) return u_target;
    const double left = std::min(std::abs(gap), band);  // the gap when the ramp ends
    return u_target - dir * left * std::exp(-(tau - ramp) / lag_s);
  }
};

struct Rk4Segment {
  double t0 = 0.0;    ///< start time [s]
  double tau0 = 0.0;  ///< time since the start of the controller period [s]
  double h = 0.0;     ///< step [s]
  int steps = 1;
  HeldInput input;
  const std::vector<TimeSignal>* w = nullptr;  ///< exogenous signals (may be null or empty)
  /// The signals' values at this segment's stage times, precomputed (SignalTable): per step j,
  /// w at its start, midpoint and end (3 × num_w); null: evaluated here.
  const double* w_table = nullptr;
};

/// The stage times of step j of a segment: its start, midpoint and end (a step's end is
/// bitwise the next step's start; plants cache time-only terms on it). The one place they are
/// computed, so a table of the signals at them (SignalTable) holds the same values.
inline void Rk4StageTimes(const Rk4Segment& seg, int j, double* t, double* t_mid, double* t_end) {
  *t = seg.t0 + j * seg.h;
  *t_end = seg.t0 + (j + 1) * seg.h;
  *t_mid = *t + 0.5 * seg.h;
}

/// Scratch vectors, sized once by Resize (no allocation while integrating).
/// Sets v to n zeros with room for a cache line more: the small scratch buffers of workspaces
/// that different threads write are then never in one cache line (no false sharing).
inline void AssignPadded(std::vector<double>* v, size_t n) {
  constexpr size_t kCacheLineDoubles = 64 / sizeof(double);
  v->clear();
  v->reserve(n + kCacheLineDoubles);
  v->assign(n, 0.0);
}

struct Rk4Scratch {
  std::vector<double> k1, k2, k3, k4, tmp, w;
  void Resize(int num_states, int num_w) {
    for (auto* v : {&k1, &k2, &k3, &k4, &tmp}) AssignPadded(v, static_cast<size_t>(num_states));
    AssignPadded(&w, static_cast<size_t>(num_w > 0 ? num_w : 1));
  }
};

/// One classical RK4 step of ẋ = f(x) over h, for any scalar type T (double, ceres::Jet); the
/// one RK4 of bstune (the simulator's plant and closed loop, identification's model).
/// rhs(stage, x, dx) evaluates f at stage 0 (the step's start), 1 and 2 (its midpoint, with the
/// two midpoint states) and 3 (its end); the caller knows what time and inputs each stage
/// means. k1 … k4 and tmp are scratch of n entries; with `k1_ready` the caller has already put
/// f at the start into k1. On return x holds the state at the step's end.
template <class T, class Rhs>
inline __attribute__((always_inline)) void Rk4Step(int n, double h, T* x, T* k1, T* k2, T* k3,
                                                   T* k4, T* tmp, Rhs&& rhs,
                                                   bool k1_ready = false) {
  if (!k1_ready) rhs(0, static_cast<const T*>(x), k1);
  for (int i = 0; i < n; ++i) tmp[i] = x[i] + 0.5 * h * k1[i];
  rhs(1, static_cast<const T*>(tmp), k2);
  for (int i = 0; i < n; ++i) tmp[i] = x[i] + 0.5 * h * k2[i];
  rhs(2, static_cast<const T*>(tmp), k3);
  for (int i = 0; i < n; ++i) tmp[i] = x[i] + h * k3[i];
  rhs(3, static_cast<const T*>(tmp), k4);
  for (int i = 0; i < n; ++i) x[i] += (h / 6.0) * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
}

/// The segment's num_w exogenous signals into w at step `step`'s stage `stage` (0 its start,
/// 1 its midpoint, 2 its end), time t: from the segment's table, or evaluated.
inline void SegmentW(const Rk4Segment& seg, int num_w, int step, int stage, double t, double* w) {
  if (seg.w_table) {
    const double* v = seg.w_table + (3 * step + stage) * num_w;
    for (int i = 0; i < num_w; ++i) w[i] = v[i];
    return;
  }
  for (int i = 0; i < num_w; ++i) w[i] = (*seg.w)[static_cast<size_t>(i)].Value(t);
}

/// RK4 over the segment for rhs(t, x, u, w, x_dot); n states. Inlined into each plant type.
template <class Rhs>
inline void Rk4Integrate(const Rk4Segment& seg, int n, double* x, Rk4Scratch* s, Rhs&& rhs) {
  double* w = s->w.data();
  const int num_w = seg.w ? static_cast<int>(seg.w->size()) : 0;
  int step = 0;  // the step the stages below belong to
  auto eval_w = [&](double t, int stage) { SegmentW(seg, num_w, step, stage, t, w); };
  const double h = seg.h;
  for (int j = 0; j < seg.steps; ++j) {
    step = j;
    double t, t_mid, t_end;
    Rk4StageTimes(seg, j, &t, &t_mid, &t_end);
    const double tau = seg.tau0 + j * h;
    const double ua = seg.input.At(tau);
    const double um = seg.input.At(tau + 0.5 * h);
    const double ub = seg.input.At(tau + h);
    Rk4Step(n, h, x, s->k1.data(), s->k2.data(), s->k3.data(), s->k4.data(), s->tmp.data(),
            [&](int stage, const double* xs, double* dx) {
              switch (stage) {
                case 0:
                  eval_w(t, 0);
                  rhs(t, xs, ua, w, dx);
                  break;
                case 1:
                  eval_w(t_mid, 1);
                  rhs(t_mid, xs, um, w, dx);
                  break;
                case 2:
                  rhs(t_mid, xs, um, w, dx);
                  break;
                default:
                  eval_w(t_end, 2);
                  rhs(t_end, xs, ub, w, dx);
              }
            });
  }
}

}  // namespace bstune

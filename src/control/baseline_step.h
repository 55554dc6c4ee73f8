// Internal: the baselines' step (the LQR with integral action, the PID, the first-order SMC;
// controller_spec.h), written once on any lane type (lane_ops.h) in baseline_step.inc:
// BaselineLaw::Step instantiates it on double (one_run:: below), the lock-step kernel on its lane
// vectors. Here: what the step reads and keeps.
//
// The errors fed back are e_i = x_i − y_d^(i−1) for i ≤ r and x_i beyond; e₀ = ∫e₁ by the
// trapezoidal rule, held while the input saturates (anti-windup). The SMC reads the model through
// `model()` (f_r, f_n, g, s2 at the input), called only by it.
#pragma once

#include <array>
#include <limits>

#include "bstune/control/controller_spec.h"
#include "bstune/model/coupled_model.h"
#include "lane_ops.h"

namespace bstune::control_internal {

/// The sign of the input's effect, a_n g at x = 0, w = 0 (the PID's).
inline double InputSign(const CoupledModel& model) {
  double f_r, f_n, g;
  std::array<double, kMaxStates> zero{};
  std::array<double, kMaxExogenous> w0{};
  model.Evaluate(zero.data(), w0.data(), 0.0, &f_r, &f_n, &g);
  return (model.a_n() * g) >= 0.0 ? 1.0 : -1.0;
}

/// A baseline's state on lane type T.
template <class T>
struct BaselineStateT {
  bool started;
  T e0;       ///< ∫e₁
  T e1_prev;  ///< previous e₁ (PID with r = 1)
  T u_prev;   ///< previous output (the rate limit)
};

/// What a baseline's step reads: per lane (T) its LQR gains on [e₀, e₁ … e_n], the sign of the
/// input's effect a_n g at x = 0 (the PID's), the SMC's surface c₁ … c_{n−1} and the limits; shared
/// the kind, the PID's gains, the SMC's k and φ, the period and the rate limit.
template <class T>
struct BaselineConstantsT {
  const T* lqr_k;
  T pid_sign;
  const T* smc_c;
  T u_min, u_max;
  ControllerKind kind;
  double pid_kp, pid_ki, pid_kd, smc_k, smc_phi;
  double period_s;
  double rate_max;  ///< [u/s]; infinite: none
};

}  // namespace bstune::control_internal

// The body for one run.
namespace bstune::one_run {
using namespace control_internal;
#include "baseline_step.inc"
}  // namespace bstune::one_run

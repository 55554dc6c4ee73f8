// The baselines' step on any lane type (baseline_step.h), without an include guard or a
// namespace: baseline_step.h includes it for one run, the lock-step kernel once in each
// instruction-set region.

/// One sample of the baseline `k.kind` with n ≤ kMaxN states, r of them in the first subsystem,
/// measured x and the reference y_d … y_d^(r+1) (shared). Writes e₀ … e_r to diag[0 … r] and the
/// SMC's surface to diag[r + 1]; returns u (0 where an error or u is not finite, *finite false
/// then).
template <class Ops, int kMaxN, class ModelFn>
BSTUNE_LANES typename Ops::T BaselineStep(int n, int r,
                                          const BaselineConstantsT<typename Ops::T>& k,
                                          const typename Ops::T* x, const double* y_d,
                                          ModelFn&& model, BaselineStateT<typename Ops::T>* s,
                                          typename Ops::T* diag, typename Ops::Mask* finite) {
  using T = typename Ops::T;
  const double Tp = k.period_s;
  std::array<T, kMaxN> e{};
  for (int i = 0; i < n; ++i) e[i] = x[i] - (i < r ? y_d[i] : 0.0);
  typename Ops::Mask ok = Ops::Finite(e[0]);
  for (int i = 1; i < n; ++i) ok = Ops::And(ok, Ops::Finite(e[i]));
  diag[0] = s->e0;
  for (int i = 0; i < r; ++i) diag[i + 1] = e[i];
  T u = Ops::Splat(0.0);
  switch (k.kind) {
    case ControllerKind::kLqr:
      u = -k.lqr_k[0] * s->e0;
      for (int i = 0; i < n; ++i) u -= k.lqr_k[i + 1] * e[i];
      break;
    case ControllerKind::kPid: {
      const T e1_dot = r >= 2 ? e[1] : (s->started ? (e[0] - s->e1_prev) / Tp : Ops::Splat(0.0));
      u = -k.pid_sign * (k.pid_kp * e[0] + k.pid_ki * s->e0 + k.pid_kd * e1_dot);
      break;
    }
    case ControllerKind::kSmc: {
      const auto m = model();
      T s_value = e[n - 1];
      T drift = m.f_n;  // ė_n without u
      for (int i = 0; i + 1 < n; ++i) {
        const T e_dot = i + 1 == r ? m.f_r + m.s2 - y_d[r] : e[i + 1];
        s_value += k.smc_c[i] * e[i];
        drift += k.smc_c[i] * e_dot;
      }
      const T sat = Ops::Clamp(s_value / k.smc_phi, Ops::Splat(-1.0), Ops::Splat(1.0));
      u = (-drift - k.smc_k * sat) / m.g;
      diag[r + 1] = s_value;
      break;
    }
    case ControllerKind::kNone:
    case ControllerKind::kBackstepping:
    case ControllerKind::kBacksteppingNoDob:
      break;
  }
  T u_clamped = Ops::Clamp(u, k.u_min, k.u_max);
  if (s->started && k.rate_max < std::numeric_limits<double>::infinity()) {
    const double du = k.rate_max * Tp;
    u_clamped = Ops::Clamp(u_clamped, s->u_prev - du, s->u_prev + du);
  }
  // The integral of e₁, held while the input saturates (anti-windup).
  if (s->started)
    s->e0 = Ops::Select(u_clamped == u, s->e0 + 0.5 * Tp * (s->e1_prev + e[0]), s->e0);
  s->e1_prev = e[0];
  s->started = true;
  s->u_prev = u_clamped;
  ok = Ops::And(ok, Ops::Finite(u_clamped));
  *finite = ok;
  return Ops::Select(ok, u_clamped, Ops::Splat(0.0));
}

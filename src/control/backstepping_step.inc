// The proposed controller's step on any lane type (backstepping_step.h), without an include
// guard or a namespace: backstepping_step.h includes it for one run, the lock-step kernel once in
// each instruction-set region (lockstep_kernel.cc), so that each copy is compiled for its set.
//
// The body knows the model only through `Model`, which gives at the input
//   Sample(x, w, t) -> {f_r, f_n, g, s2, a}   (a[i]: a_{r+1+i})
//   FrDot(x, w, t, dx_a, w_dot) -> T         f_r's derivative along (ẋ_a, ẇ, ṫ = 1)
// and the dimensions n, r with their capacities kMaxN, kMaxR (the sizes of the step's arrays:
// kMaxStates for one run, the batch's own for the lanes). Rates and limits are per lane (T); the
// period, the rate limit, the ṡ₂d source and whether the observer runs are shared.

/// e₀ … e_r, s₁, s₂, s₂d and z₂ at the input, for given e₀ and d̂₁; m is the model's sample.
template <class Ops, class Model, class Sample, class Out>
BSTUNE_LANES void Surfaces(const Model& model, const StepInputT<typename Ops::T>& in,
                           const typename Ops::T& e0, const typename Ops::T& d1_hat,
                           const Sample& m, const RatesT<typename Ops::T>& g, Out* out) {
  using T = typename Ops::T;
  const int r = model.r;
  const T* x = in.x;
  const double* y = in.y_d;
  out->e[0] = e0;
  for (int i = 1; i <= r; ++i) out->e[i] = x[i - 1] - y[i - 1];  // eq. (13)
  T s1 = out->e[r];
  for (int i = 0; i < r; ++i) s1 += g.sigma[i] * out->e[i];  // eq. (16)
  out->s1 = s1;
  out->s2 = m.s2;
  T sigma_e = Ops::Splat(0.0);
  for (int i = 0; i < r; ++i) sigma_e += g.sigma[i] * out->e[i + 1];
  out->s2d = -m.f_r + y[r] - d1_hat - sigma_e - g.k_s1 * s1;  // eq. (45)
  out->z2 = out->s2 - out->s2d;
  out->d1_hat = d1_hat;
}

/// ṡ₂d along the nominal model with d̂̇₁ = 0 (ERRATA, source `model`); drift1 = f_r + s₂.
template <class Ops, class Model, class Out>
BSTUNE_LANES typename Ops::T ModelS2dDot(const Model& model, const StepInputT<typename Ops::T>& in,
                                         const typename Ops::T& drift1,
                                         const RatesT<typename Ops::T>& g, const Out& out) {
  using T = typename Ops::T;
  const int r = model.r;
  const T* x = in.x;
  const double* y = in.y_d;
  // Model velocity of x_a: ẋ_i = x_{i+1} (i < r), ẋ_r = f_r + s₂ + d̂₁.
  std::array<T, Model::kMaxR> dx_a;
  for (int i = 0; i < r - 1; ++i) dx_a[i] = x[i + 1];
  const T xr_dot = drift1 + out.d1_hat;
  dx_a[r - 1] = xr_dot;
  // ė_j = e_{j+1} (j < r), ė_r = ẋ_r − y_d^(r).
  std::array<T, Model::kMaxR + 1> e_dot;
  for (int j = 1; j < r; ++j) e_dot[j] = out.e[j + 1];
  e_dot[r] = xr_dot - y[r];
  T sigma_e_dot = Ops::Splat(0.0);  // d/dt Σ σ_i e_{i+1}
  T s1_dot = e_dot[r];
  for (int i = 0; i < r; ++i) {
    sigma_e_dot += g.sigma[i] * e_dot[i + 1];
    s1_dot += g.sigma[i] * out.e[i + 1];
  }
  const T f_r_dot = model.FrDot(x, in.w, in.t, dx_a.data(), in.w_dot);
  return -f_r_dot + y[r + 1] - sigma_e_dot - g.k_s1 * s1_dot;
}

/// eq. (45): u from ṡ₂d, φ₁(z₂), φ₂ and d̂₂ (out's), clamped to the known limits; a u that is not
/// finite clears *finite and is 0.
template <class Ops, class Model, class Sample, class Out>
BSTUNE_LANES typename Ops::T ComputeInput(const Model& model, const typename Ops::T* x,
                                          const Sample& m, const RatesT<typename Ops::T>& g,
                                          const typename Ops::T& u_min,
                                          const typename Ops::T& u_max, Out* out,
                                          typename Ops::Mask* finite) {
  using T = typename Ops::T;
  const int n = model.n, r = model.r;
  out->phi1 = g.k_z1 * Ops::SqrtSgn(out->z2);
  T chain = Ops::Splat(0.0);  // Σ_{i=r+1}^{n−1} a_i x_{i+1}
  for (int i = r + 1; i <= n - 1; ++i) chain += m.a[i - r - 1] * x[i];
  const T a_n = m.a[n - r - 1];
  T u = -(chain - out->s2d_dot + out->phi1 - out->phi2) / (a_n * m.g) - (m.f_n + out->d2_hat) / m.g;
  const typename Ops::Mask u_finite = Ops::Finite(u);
  *finite = Ops::And(*finite, u_finite);
  u = Ops::Select(u_finite, u, Ops::Splat(0.0));
  u = Ops::Select(u < u_min, u_min, u);
  u = Ops::Select(u > u_max, u_max, u);
  out->u = u;
  return u;
}

/// One sample: the observer's update, then eq. (45) (see BacksteppingController::Step). `levant`
/// gives ṡ₂d from s₂d for the `levant` source (the one-run controller's; the lanes have none).
template <class Ops, class Model, class State, class Out, class Levant>
BSTUNE_LANES void Step(const Model& model, const StepConstantsT<typename Ops::T>& k,
                       const StepInputT<typename Ops::T>& in, State* st, Out* out,
                       Levant&& levant) {
  using T = typename Ops::T;
  using Mk = typename Ops::Mask;
  const double Tp = k.period_s;
  const int n = model.n, r = model.r;
  const T* x = in.x;
  Mk finite = Ops::Finite(x[0]);
  for (int i = 1; i < n; ++i) finite = Ops::And(finite, Ops::Finite(x[i]));
  const T xr = x[r - 1];
  const T xn = x[n - 1];
  const T e1 = x[0] - in.y_d[0];

  // e₀ = ∫e₁, eq. (14), trapezoidal.
  if (st->started) st->e0 += 0.5 * Tp * (st->e1_prev + e1);

  const auto m = model.Sample(x, in.w, in.t);
  const RatesT<T>& g = *k.rates;
  const T drift1 = m.f_r + m.s2;

  // DOB with auxiliary states, eqs. (7)–(8), discretised exactly in the error dynamics.
  if (!st->started) {
    st->xi1 = k.d1_hat0 - g.beta1 * xr;
    st->xi2 = k.d2_hat0 - g.beta2 * xn;
  } else {
    const T drift1_mean = 0.5 * (st->drift1_prev + drift1);
    const T drift2_mean = 0.5 * (st->fn_prev + m.f_n) + 0.5 * (st->g_prev + m.g) * st->u_prev;
    st->xi1 = g.alpha1 * st->xi1 - (1.0 - g.alpha1) * (g.beta1 * st->xr_prev + drift1_mean);
    st->xi2 = g.alpha2 * st->xi2 - (1.0 - g.alpha2) * (g.beta2 * st->xn_prev + drift2_mean);
  }
  const T zero = Ops::Splat(0.0);
  const T d1_hat = k.observer ? st->xi1 + g.beta1 * xr : zero;  // eq. (7)
  const T d2_hat = k.observer ? st->xi2 + g.beta2 * xn : zero;

  Surfaces<Ops>(model, in, st->e0, d1_hat, m, g, out);
  out->d2_hat = d2_hat;

  // ṡ₂d from the selected source.
  out->s2d_dot = zero;
  switch (k.s2d) {
    case S2dSourceKind::kModel:
      out->s2d_dot = ModelS2dDot<Ops>(model, in, drift1, g, *out);
      break;
    case S2dSourceKind::kDifference: {
      const T raw = st->started ? (out->s2d - st->s2d_prev) / Tp : zero;
      st->s2d_dot_filtered =
          st->started ? k.alpha_tau * st->s2d_dot_filtered + (1.0 - k.alpha_tau) * raw : zero;
      st->s2d_prev = out->s2d;
      out->s2d_dot = st->s2d_dot_filtered;
      break;
    }
    case S2dSourceKind::kLevant:
      out->s2d_dot = levant(out->s2d);
      break;
  }

  out->phi2 = st->phi2;
  T u = ComputeInput<Ops>(model, x, m, g, k.u_min, k.u_max, out, &finite);
  if (st->started && k.rate_max < std::numeric_limits<double>::infinity()) {
    const double du = k.rate_max * Tp;
    u = Ops::Clamp(u, st->u_prev - du, st->u_prev + du);
    out->u = u;
  }
  st->phi2 -= Tp * g.k_z2 * Ops::Sgn(out->z2);  // φ̇₂ = −k_z2 sgn z₂

  st->e1_prev = e1;
  st->xr_prev = xr;
  st->xn_prev = xn;
  st->drift1_prev = drift1;
  st->fn_prev = m.f_n;
  st->g_prev = m.g;
  st->u_prev = u;
  st->started = true;
  finite = Ops::And(finite, Ops::And(Ops::And(Ops::Finite(out->s2d), Ops::Finite(out->s2d_dot)),
                                     Ops::And(Ops::Finite(d1_hat), Ops::Finite(d2_hat))));
  out->finite = finite;
  out->u = Ops::Select(finite, out->u, zero);
}

// LateralKalman's step on any lane type (lateral_kalman_body.h), without an include guard or a
// namespace: lateral_kalman_body.h includes it for one run, the lock-step kernel once in each
// instruction-set region.

/// The discrete model at a speed from its grid rows: r0 + f (r1 − r0) for each entry of A, B and
/// Q (kGridRow: A, then B, then Q), with diff(i) = r1[i] − r0[i].
template <class T, class F, class Diff>
BSTUNE_LANES void InterpolateGrid(const T* r0, const F& f, Diff&& diff, T* A, T* B, T* Q) {
  constexpr int NA = kLateralKalmanStates * kLateralKalmanStates;
  constexpr int NB = kLateralKalmanStates * kLateralKalmanInputs;
  for (int i = 0; i < NA; ++i) A[i] = r0[i] + f * diff(i);
  for (int i = 0; i < NB; ++i) B[i] = r0[NA + i] + f * diff(NA + i);
  for (int i = 0; i < NA; ++i) Q[i] = r0[NA + NB + i] + f * diff(NA + NB + i);
}

namespace kalman_detail {

constexpr int N = kLateralKalmanStates;

// a·b over 5 contiguous entries, as Eigen's vectorised reduction orders it.
template <class T>
BSTUNE_LANES T Dot5(const T* a, const T* b) {
  return ((a[0] * b[0] + a[2] * b[2]) + (a[1] * b[1] + a[3] * b[3])) + a[4] * b[4];
}
// Σ_k a[k] b[k·stride], left to right (Eigen's packet path of a product).
template <class T>
BSTUNE_LANES T Sum5Strided(const T* a, const T* b, int stride) {
  T s = a[0] * b[0];
  for (int k = 1; k < N; ++k) s = s + a[k] * b[k * stride];
  return s;
}
// The same sum as Eigen's unrolled scalar reduction orders it (its coefficient path):
// (t₀ + t₁) + (t₂ + (t₃ + t₄)).
template <class T>
BSTUNE_LANES T Halves5Strided(const T* a, const T* b, int stride) {
  return (a[0] * b[0] + a[1] * b[stride]) +
         (a[2] * b[2 * stride] + (a[3] * b[3 * stride] + a[4] * b[4 * stride]));
}

}  // namespace kalman_detail

/// One sample: prediction from the last one (interpolate(v, A, B, Q) gives the discrete model at
/// each lane's speed, q_scale 1), the gyro and accelerometer updates, a frame captured or
/// delivered. Allocation-free, exception-free.
template <class Ops, class Interpolate>
BSTUNE_LANES void LateralKalmanStep(
    const LateralKalmanConstantsT<typename Ops::T>& c, Interpolate&& interpolate,
    const LateralKalmanInputT<typename Ops::T, typename Ops::Mask>& in,
    LateralKalmanStateT<typename Ops::T>* s, LateralKalmanOutputT<typename Ops::T>* out) {
  using T = typename Ops::T;
  using Mk = typename Ops::Mask;
  using kalman_detail::Dot5;
  using kalman_detail::Halves5Strided;
  using kalman_detail::N;
  using kalman_detail::Sum5Strided;
  using State = LateralKalmanStateT<T>;
  const double Tp = c.period_s;
  const T zero = Ops::Splat(0.0), one = Ops::Splat(1.0);
  const T r_steer = s->r_scale * c.r_steer;
  // The steering filter: δ, δ̇ with white δ̈ (density q), δ measured.
  {
    T& d = s->steer[0];
    T& dd = s->steer[1];
    T& p00 = s->steer_P[0];
    T& p01 = s->steer_P[1];
    T& p11 = s->steer_P[2];
    if (s->k == 0) {
      d = Ops::Select(Ops::Finite(in.delta), in.delta, zero);
      dd = zero;
      p00 = r_steer, p01 = zero, p11 = Ops::Splat(0.01);
    } else {
      d = d + Tp * dd;
      const T n00 = p00 + Tp * (2.0 * p01 + Tp * p11) + s->q_scale * c.steer_q[0];
      const T n01 = p01 + Tp * p11 + s->q_scale * c.steer_q[1];
      const T n11 = p11 + s->q_scale * c.steer_q[2];
      p00 = n00, p01 = n01, p11 = n11;
      const T S = p00 + r_steer;
      const T nu = in.delta - d;
      const Mk ok = Ops::And(Ops::And(S > 0.0, Ops::Finite(S)), Ops::Finite(nu));
      const T k0 = p00 / S, k1 = p01 / S;
      d = Ops::Select(ok, d + k0 * nu, d);
      dd = Ops::Select(ok, dd + k1 * nu, dd);
      p11 = Ops::Select(ok, p11 - k1 * p01, p11);
      p01 = Ops::Select(ok, p01 - k0 * p01, p01);
      p00 = Ops::Select(ok, p00 - k0 * p00, p00);
      s->updates_skipped = s->updates_skipped + Ops::Select(ok, zero, one);
    }
  }
  const T delta = s->steer[0];
  T* x = s->x.data();
  T* P = s->P.data();
  if (s->k == 0) {
    s->speed = Ops::Select(Ops::And(Ops::Finite(in.speed), in.speed > 0.0), in.speed, s->speed);
  } else {
    s->speed = Ops::Select(Ops::Finite(in.speed), s->speed + c.speed_alpha * (in.speed - s->speed),
                           s->speed);
  }
  // std::clamp(speed, min, max).
  const T v = c.follow_speed
                  ? Ops::Select(s->speed < c.speed_min, c.speed_min,
                                Ops::Select(c.speed_max < s->speed, c.speed_max, s->speed))
                  : c.model_vx;

  // Prediction over the period that ends now, with its held inputs.
  if (s->k > 0) {
    T A[N * N], B[N * 3], Q[N * N];
    interpolate(v, A, B, Q);
    const T u[3] = {s->u_prev[0], s->u_prev[1], in.force_cmd_prev};
    T xn[N];
    for (int i = 0; i < N; ++i) {
      xn[i] = Dot5(A + N * i, x) + ((B[3 * i] * u[0] + B[3 * i + 1] * u[1]) + B[3 * i + 2] * u[2]);
    }
    for (int i = 0; i < N; ++i) x[i] = xn[i];
    // P = A P Aᵀ + q Q: (A P) by the reduction, then its rows against A's (rows 0 … 3 on the
    // packet path, row 4 by the reduction).
    T AP[N * N];
    for (int i = 0; i < N; ++i) {
      for (int j = 0; j < N; ++j) AP[N * i + j] = Halves5Strided(A + N * i, P + j, N);
    }
    for (int i = 0; i < N; ++i) {
      for (int j = 0; j < N; ++j) {
        const T APAt = i < N - 1 ? Sum5Strided(AP + N * i, A + N * j, 1)
                                 : Halves5Strided(AP + N * i, A + N * j, 1);
        P[N * i + j] = APAt + s->q_scale * Q[N * i + j];
      }
    }
    for (typename State::Pending& p : s->pending) {
      if (p.capture < 0) continue;
      T AM[N * N];
      for (int i = 0; i < N; ++i) {
        for (int j = 0; j < N; ++j) AM[N * i + j] = Halves5Strided(A + N * i, p.M.data() + j, N);
      }
      for (int i = 0; i < N * N; ++i) p.M[i] = AM[i];
    }
  }

  // A scalar measurement y = hᵀx + noise of variance r, with Ph = P h, hᵀPh, hᵀx and each
  // pending frame's hᵀM given (hM(M, row) fills the row).
  auto update = [&](const T* Ph, const T& hP_h, const T& hx, const T& y, const T& r, auto&& hM)
      __attribute__((always_inline)) {
    const T S = hP_h + r;
    const T nu = y - hx;
    const Mk ok = Ops::And(Ops::And(S > 0.0, Ops::Finite(S)), Ops::Finite(nu));
    s->updates_skipped = s->updates_skipped + Ops::Select(ok, zero, one);
    T K[N];
    for (int i = 0; i < N; ++i) K[i] = Ph[i] / S;
    for (int i = 0; i < N; ++i) x[i] = Ops::Select(ok, x[i] + K[i] * nu, x[i]);
    for (int i = 0; i < N; ++i) {
      for (int j = 0; j < N; ++j) {
        P[N * i + j] = Ops::Select(ok, P[N * i + j] - K[i] * Ph[j], P[N * i + j]);
      }
    }
    for (typename State::Pending& p : s->pending) {
      if (p.capture < 0) continue;
      T row[N];
      hM(p.M.data(), row);
      for (int i = 0; i < N; ++i) {
        for (int j = 0; j < N; ++j) {
          p.M[N * i + j] = Ops::Select(ok, p.M[N * i + j] - K[i] * row[j], p.M[N * i + j]);
        }
      }
    }
  };
  // The gyro measures e₄ alone (h = unit vector 4): P h is P's column, hᵀM M's row.
  {
    T Ph[N];
    for (int i = 0; i < N; ++i) Ph[i] = P[N * i + 3];
    update(
        Ph, Ph[3], x[3], in.yaw_rate - in.psi_dot_des, s->r_scale * c.r_gyro,
        [](const T* M, T* row) __attribute__((always_inline)) {
          for (int j = 0; j < N; ++j) row[j] = M[N * 3 + j];
        });
  }
  // The accelerometer: h = (0, a22, a23, a24, 0) and its input row (b_d2, b_w2 + v, 0) at v
  // (LateralCoefficientsAtSpeed).
  {
    const T sv = c.model_vx / v;
    const T h[N] = {zero, c.reference[0] * sv, c.reference[1], c.reference[2] * sv, zero};
    const T d0 = c.reference[6];
    const T d1 = ((c.reference[8] + c.model_vx) * sv - v) + v;
    T Ph[N];
    for (int i = 0; i < N; ++i) Ph[i] = Dot5(P + N * i, h);
    update(
        Ph, Dot5(h, Ph), Dot5(h, x), in.ay - d0 * delta - d1 * in.psi_dot_des,
        s->r_scale * c.r_ay, [&](const T* M, T* row) __attribute__((always_inline)) {
          // hᵀM: columns 0 … 3 on the packet path, column 4 by the reduction.
          for (int j = 0; j < N - 1; ++j) row[j] = Sum5Strided(h, M + j, N);
          row[N - 1] = Halves5Strided(h, M + N - 1, N);
        });
  }

  auto capture = [&]() __attribute__((always_inline)) {
    typename State::Pending* slot = nullptr;
    for (typename State::Pending& p : s->pending) {
      if (p.capture < 0 && !slot) slot = &p;
    }
    if (!slot) {  // every slot in flight (cannot happen within Validate's bound): the oldest
      slot = &s->pending[0];
      for (typename State::Pending& p : s->pending) {
        if (p.capture < slot->capture) slot = &p;
      }
    }
    slot->capture = s->k;
    slot->x = s->x;
    slot->P = s->P;
    for (int i = 0; i < N * N; ++i) slot->M[i] = i % (N + 1) == 0 ? one : zero;
  };
  auto deliver = [&]() __attribute__((always_inline)) {
    const long captured = s->k - c.frame_latency;
    for (typename State::Pending& p : s->pending) {
      if (p.capture != captured) continue;
      p.capture = -1;
      const Mk valid =
          Ops::And(in.frame_valid, Ops::And(Ops::Finite(in.e1_frame), Ops::Finite(in.e3_frame)));
      const T* Ps = p.P.data();
      const T* M = p.M.data();
      // S = H P_s Hᵀ + R with H the rows of e₁ and e₃.
      const T S00 = Ps[0] + s->r_scale * c.r_frame[0], S01 = Ps[2], S10 = Ps[N * 2];
      const T S11 = Ps[N * 2 + 2] + s->r_scale * c.r_frame[1];
      const T det = S00 * S11 - S10 * S01;
      const Mk ok = Ops::And(Ops::And(det > 0.0, Ops::Finite(det)), S00 > 0.0);
      s->updates_skipped =
          s->updates_skipped + Ops::Select(Ops::And(valid, Ops::Not(ok)), one, zero);
      const Mk apply = Ops::And(valid, ok);
      const T nu0 = in.e1_frame - p.x[0], nu1 = in.e3_frame - p.x[2];
      // M P_s Hᵀ (5 × 2), then K = (M P_s Hᵀ) S⁻¹ (Eigen's 2 × 2 inverse).
      T MPsH[N][2];
      const T col0[N] = {Ps[0], Ps[N], Ps[2 * N], Ps[3 * N], Ps[4 * N]};
      const T col2[N] = {Ps[2], Ps[N + 2], Ps[2 * N + 2], Ps[3 * N + 2], Ps[4 * N + 2]};
      for (int i = 0; i < N; ++i) {
        MPsH[i][0] = Dot5(M + N * i, col0);
        MPsH[i][1] = Dot5(M + N * i, col2);
      }
      const T invdet = 1.0 / det;
      const T Si00 = S11 * invdet, Si10 = -S10 * invdet, Si01 = -S01 * invdet, Si11 = S00 * invdet;
      T K[N][2];
      for (int i = 0; i < N; ++i) {
        K[i][0] = MPsH[i][0] * Si00 + MPsH[i][1] * Si10;
        K[i][1] = MPsH[i][0] * Si01 + MPsH[i][1] * Si11;
      }
      for (int i = 0; i < N; ++i) {
        x[i] = Ops::Select(apply, x[i] + (K[i][0] * nu0 + K[i][1] * nu1), x[i]);
      }
      for (int i = 0; i < N; ++i) {
        for (int j = 0; j < N; ++j) {
          P[N * i + j] = Ops::Select(
              apply, P[N * i + j] - (K[i][0] * MPsH[j][0] + K[i][1] * MPsH[j][1]), P[N * i + j]);
        }
      }
      return;
    }
  };
  if (c.frame_latency == 0) {
    if (in.capture) capture();
    if (in.deliver) deliver();
  } else {
    if (in.deliver) deliver();
    if (in.capture) capture();
  }
  {
    T sym[N * N];
    for (int i = 0; i < N; ++i) {
      for (int j = 0; j < N; ++j) sym[N * i + j] = 0.5 * (P[N * i + j] + P[N * j + i]);
    }
    for (int i = 0; i < N * N; ++i) P[i] = sym[i];
  }

  s->u_prev[0] = delta;
  s->u_prev[1] = in.psi_dot_des;
  ++s->k;
  for (int i = 0; i < N; ++i) out->x[i] = x[i];
  out->delta = delta;
  out->delta_dot = s->steer[1];
  out->psi_ddot_des = Ops::Select(Ops::Finite(in.kappa_rate), v * v * in.kappa_rate, zero);
}

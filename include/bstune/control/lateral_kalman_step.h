// LateralKalman's step (lateral_kalman.h) written once on any lane type: `double` for one run
// (LateralKalman::Step), or a SIMD vector of doubles for several runs side by side (the
// lock-step kernel, tune/lockstep.cc). Each lane does the same IEEE operations in the same order,
// so a lane's estimate equals the one-run filter's bit for bit: the branches on the data (an
// innovation covariance that is not positive, a dropped frame, a non-finite reading) are masks;
// the branches on time (the first sample, a frame captured or delivered) are shared.
//
// The order of every sum is the order Eigen 3.4 gave it in the filter's first form, found by
// experiment on its fixed-size products (SSE2 packets of 2): a 5-term dot product of two
// contiguous rows is reduced pairwise, ((t₀ + t₂) + (t₁ + t₃)) + t₄; a product's packet path sums
// left to right; its coefficient path reduces (t₀ + t₁) + (t₂ + (t₃ + t₄))) — so that rewriting
// the filter out of Eigen changed no result. tests/estimator_test.cc checks the step against a copy
// of that Eigen form; tests/lockstep_test.cc checks the lanes against one run.
//
// The state, input and output structures have no member initialisers: LateralKalman::Reset sets
// a state (every caller must call it before the first step).
//
// Ops supplies the lane type T, its mask type Mask and Select(mask, a, b), Finite(a) (per lane
// std::isfinite), And(a, b), Not(a), Splat(double); T has + − × ÷ with T and double, and < >
// giving a Mask. ScalarLaneOps below is the one-run set.
#pragma once

#include <array>
#include <cmath>

// Inlined into its caller. The lock-step kernel includes lateral_kalman_step.inc again inside
// each of its instruction-set regions, so that its copy is compiled for that set from the start.
#define BSTUNE_KALMAN_INLINE inline __attribute__((always_inline))

namespace bstune {

inline constexpr int kLateralKalmanStates = 5;   ///< e₁, e₂, e₃, e₄, F
inline constexpr int kLateralKalmanInputs = 3;   ///< δ, ψ̇_des, F_cmd
inline constexpr int kLateralKalmanPending = 6;  ///< frames in flight (latency / frame_every + 2)

// The structures below leave their members uninitialised (LateralKalman::Reset sets a state), so
// that on a vector lane type they have no constructor code: that code would be one function for
// every instruction set the lock-step kernel is compiled for.

/// The filter's per-run state on lane type T. Plain data, owned by the caller.
template <class T>
struct LateralKalmanStateT {
  static constexpr int N = kLateralKalmanStates;
  std::array<T, N> x;
  std::array<T, N * N> P;   // row-major
  std::array<T, 2> u_prev;  // δ, ψ̇_des of the last sample (F_cmd comes in)
  T speed;                  // the filter's speed
  long k;                   // samples taken
  struct Pending {
    long capture;  // −1: free (shared by the lanes: frames are captured on a shared clock)
    std::array<T, N> x;
    std::array<T, N * N> P, M;
  };
  std::array<Pending, kLateralKalmanPending> pending;
  T updates_skipped;         // updates whose innovation covariance was not positive
  std::array<T, 2> steer;    // δ̂, δ̂̇
  std::array<T, 3> steer_P;  // its covariance: p00, p01, p11
  T q_scale, r_scale;        // this run's scales
};

/// What the filter gets at one sample, on lane type T (mask type Mk).
template <class T, class Mk>
struct LateralKalmanInputT {
  T speed;        ///< measured v_x [m/s]
  T delta;        ///< measured road-wheel angle δ [rad]
  T psi_dot_des;  ///< ψ̇_des = v_x κ̂ [rad/s]
  T yaw_rate;     ///< gyro [rad/s]
  T ay;           ///< lateral accelerometer [m/s²]
  T kappa_rate;   ///< dκ/ds of the latest frame [1/m²] (6 c₃)
  /// The force command applied over the period that ends now (the actuator's clamped input).
  T force_cmd_prev;
  T e1_frame, e3_frame;  ///< a delivered frame's e₁, e₃ at its capture
  /// A frame is captured at this sample (the camera's clock; its values come later). Shared.
  bool capture;
  /// A frame captured `frame_latency` samples ago is delivered now. Shared.
  bool deliver;
  Mk frame_valid;  ///< false: the delivered frame was dropped
};

/// What it gives.
template <class T>
struct LateralKalmanOutputT {
  std::array<T, kLateralKalmanStates> x;  ///< ê₁ … ê₄, F̂
  T delta;                                ///< δ̂ (the controller's w₁)
  T delta_dot;                            ///< δ̂̇ (ẇ₁)
  T psi_ddot_des;                         ///< v̂_x² dκ/ds (ẇ₂)
};

/// The constants the step reads (LateralKalman's, at r_scale = q_scale = 1), per lane.
template <class T>
struct LateralKalmanConstantsT {
  T speed_min, speed_max, model_vx, speed_alpha;
  T r_gyro, r_ay, r_steer;
  std::array<T, 2> r_frame;
  std::array<T, 3> steer_q;
  /// (83)'s coefficients at model_vx (kNames order), for the accelerometer's row.
  std::array<T, 11> reference;
  // Shared by the lanes.
  double period_s;
  int frame_latency;
  bool follow_speed;
};

/// The one-run lane set.
struct ScalarLaneOps {
  using T = double;
  using Mask = bool;
  static T Splat(double v) { return v; }
  static T Select(Mask m, T a, T b) { return m ? a : b; }
  static Mask Finite(T a) { return std::isfinite(a); }
  static Mask And(Mask a, Mask b) { return a && b; }
  static Mask Not(Mask a) { return !a; }
};

}  // namespace bstune

namespace bstune {
#include "bstune/control/lateral_kalman_step.inc"
}  // namespace bstune

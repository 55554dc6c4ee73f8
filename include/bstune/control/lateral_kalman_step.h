// The lateral Kalman filter's state, input, output and constants on a lane type T (double for
// one run; a vector of doubles in the tuner's lock-step kernel), for LateralKalman
// (lateral_kalman.h). The step itself is one body for both (src/control/lateral_kalman_step.inc;
// docs/estimation.md has its summation order). The structures have no member initialisers:
// LateralKalman::Reset sets a state, and on a vector lane type they have no constructor code.
#pragma once

#include <array>

namespace bstune {

inline constexpr int kLateralKalmanStates = 5;   ///< e₁, e₂, e₃, e₄, F
inline constexpr int kLateralKalmanInputs = 3;   ///< δ, ψ̇_des, F_cmd
inline constexpr int kLateralKalmanPending = 6;  ///< frames in flight (latency / frame_every + 2)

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

}  // namespace bstune

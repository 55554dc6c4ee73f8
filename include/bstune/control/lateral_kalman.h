// A Kalman filter on the controller's own lateral model (83), for the lane-keeping loop: it
// estimates e₁ … e₄ and the applied brake force from the lane camera's delayed frames, the gyro,
// the accelerometer, the steering angle and the commanded F_bs. Deployable: Step() is
// allocation-free and exception-free, its state plain data. The model, the measurements, the
// fusion of delayed frames and the speed grid: docs/equations.md#the-lateral-kalman-filter.
#pragma once

#include <array>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "bstune/control/lateral_kalman_step.h"
#include "bstune/model/lateral_model.h"

namespace bstune {

struct LateralKalmanConfig {
  LateralCoefficients model;  ///< (83) at model.vx (> 0)
  double brake_lag_s = 0.0;   ///< τ_b [s], ≥ 0
  double period_s = 1e-3;     ///< controller period T [s]
  int frame_every = 50;       ///< controller samples per camera frame, ≥ 1
  int frame_latency = 50;     ///< samples from a frame's capture to its delivery, ≥ 0
  // Measurement noise (standard deviations).
  double yaw_rate_std = 0.002;  ///< gyro and ψ̇_des together [rad/s]
  double ay_std = 0.05;         ///< [m/s²]
  double e1_frame_std = 0.02;   ///< [m]
  double e3_frame_std = 0.002;  ///< [rad]
  double steering_std = 2e-4;   ///< road-wheel angle sensor [rad]
  // Process noise: spectral densities as standard deviations per √Hz.
  double d1_std = 0.01;              ///< on ė₂ [m/s² /√Hz]
  double d2_std = 0.001;             ///< on ė₄ [rad/s² /√Hz]
  double force_std = 100.0;          ///< on Ḟ [N/s /√Hz] (the brake's own error)
  double steering_accel_std = 0.01;  ///< δ̈ of the steering filter [rad/s² /√Hz]
  /// Scale factors (tunable): Q × q_scale, R × r_scale.
  double q_scale = 1.0;
  double r_scale = 1.0;
  /// Initial standard deviations of e₁ … e₄, F (large: the first frame decides).
  std::array<double, 5> initial_std = {1.0, 1.0, 0.1, 0.1, 100.0};
  bool follow_speed = true;
  double speed_filter_s = 0.2;  ///< time constant of the speed's low-pass [s]
  /// The speed grid of the precomputed models [m/s]; outside it the end's model holds.
  double speed_min = 2.0, speed_max = 70.0, speed_step = 0.25;

  /// Throws ConfigError naming the field (relative to the "estimator" block).
  void Validate() const;
};

/// Where filters whose speed grids have the same inputs share one (a bench builds a filter per
/// run; 131 kB and 1.3 ms a grid on the default): bstune::control keeps none (it holds no mutex);
/// the vehicle's sensors share theirs through SharedKalmanGrids() (vehicle/sensors.h).
class LateralKalmanGridStore {
 public:
  using Grid = std::shared_ptr<const std::vector<double>>;
  virtual ~LateralKalmanGridStore() = default;
  /// The grid of `key` (the bytes it is built from), made by `build` where the store holds none.
  virtual Grid Get(const std::string& key, const std::function<Grid()>& build) = 0;
};

class LateralKalman {
 public:
  static constexpr int kStates = kLateralKalmanStates;    ///< e₁, e₂, e₃, e₄, F
  static constexpr int kInputs = kLateralKalmanInputs;    ///< δ, ψ̇_des, F_cmd
  static constexpr int kPending = kLateralKalmanPending;  ///< frames in flight at once
  static constexpr int kMaxGrid = 4096;

  /// What the filter gets at one controller sample (the fields: lateral_kalman_step.h), zeros
  /// and false unless set.
  struct Sample : LateralKalmanInputT<double, bool> {
    Sample() : LateralKalmanInputT<double, bool>{} {}
  };
  /// Plain data, owned by the caller (lateral_kalman_step.h).
  using State = LateralKalmanStateT<double>;
  /// What the filter gives at one sample (lateral_kalman_step.h), zeros until a step.
  struct Estimate : LateralKalmanOutputT<double> {
    Estimate() : LateralKalmanOutputT<double>{} {}
  };

  /// Builds the speed grid (or takes it from `grids`, which must outlive the filter's build
  /// only); throws ConfigError naming the field.
  explicit LateralKalman(const LateralKalmanConfig& config,
                         LateralKalmanGridStore* grids = nullptr);

  const LateralKalmanConfig& config() const { return config_; }
  /// A fresh run with the config's q_scale and r_scale.
  void Reset(State* state) const noexcept;
  /// This run's scales instead (after Reset, before the first Step; a NaN keeps the config's).
  /// Q_d and R are linear in them, so the grid is not rebuilt.
  static void SetScales(State* state, double q_scale, double r_scale) noexcept;
  /// One sample: prediction from the last one, the gyro and accelerometer, a delivered frame.
  /// Allocation-free, exception-free.
  void Step(const Sample& in, State* state, Estimate* out) const noexcept;

  /// The discrete model at speed v (interpolated on the grid): x⁺ = A x + B u, and Q_d.
  void ModelAt(double v, double* A, double* B, double* Q) const noexcept;
  /// The discrete model at speed v at q_scale 1 (what Step interpolates).
  void Interpolate(double v, double* A, double* B, double* Q) const noexcept;
  /// Interpolate's grid rows at v and its weight: row r (A, B, Q in kGridRow doubles) is
  /// r0[r] + f (r1[r] − r0[r]).
  void InterpolationRows(double v, const double** r0, const double** r1, double* f) const noexcept;
  static constexpr int kGridRow = kStates * kStates + kStates * kInputs + kStates * kStates;
  /// What Step reads besides the grid (the lane step's constants, at q_scale = r_scale = 1).
  const LateralKalmanConstantsT<double>& constants() const { return constants_; }
  /// The measurement rows: gyro h_r, accelerometer h_a (and the accelerometer's input row d_a at
  /// v), the frame rows (e₁, e₃).
  void AccelerometerRows(double v, double* h, double* d) const noexcept;
  /// R of the gyro, the accelerometer and the frame (e₁, e₃) after the config's r_scale.
  double gyro_variance() const { return constants_.r_gyro * config_.r_scale; }
  double ay_variance() const { return constants_.r_ay * config_.r_scale; }
  double steering_variance() const { return constants_.r_steer * config_.r_scale; }
  std::array<double, 2> frame_variance() const {
    return {constants_.r_frame[0] * config_.r_scale, constants_.r_frame[1] * config_.r_scale};
  }

 private:
  LateralKalmanConfig config_;
  int grid_points_ = 0;
  // Per grid speed: A (25), B (15), Q (25) at q_scale 1; shared by the filters whose grid has
  // the same inputs.
  std::shared_ptr<const std::vector<double>> grid_;
  // The rest of what Step reads (variances at r_scale 1, the steering filter's Q, (83) at the
  // model's speed, the speed low-pass's step).
  LateralKalmanConstantsT<double> constants_{};
};

}  // namespace bstune

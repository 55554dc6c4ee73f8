// The nonlinear "truth" vehicle: a double-track model with magic-formula tyres (combined slip),
// load transfer, per-wheel brake torques and steering through lags, drag, rolling resistance, on a
// lane with curvature, bank and crosswind. Input u = F_bs (> 0 brakes the left wheels), w[0] the
// steering-wheel angle; Output() gives e₁ … e₄ of eq. (83). Its frames and state layout:
// docs/equations.md#the-truth-vehicle.
#pragma once

#include <limits>
#include <memory>
#include <string>

#include "bstune/sim/plant.h"
#include "bstune/sim/signals.h"
#include "bstune/vehicle/tyre.h"
#include "bstune/vehicle/vehicle.h"

namespace bstune {

struct RoadConfig {
  /// Lane-centre curvature κ(s) [1/m] as a function of arc length s (TimeSignal with s as its
  /// argument; derivatives give dκ/ds). Empty = straight.
  TimeSignal curvature;
  /// Road bank angle [rad] as a function of time (> 0 lowers the right side: gravity pulls the
  /// car to the right). Empty = flat.
  TimeSignal bank;
  /// Crosswind lateral force [N] as a function of time (> 0 pushes to the left), acting at
  /// crosswind_arm_m ahead of the c.g.
  TimeSignal crosswind;
  double crosswind_arm_m = 0.3;
  double mu_scale = 1.0;  ///< road friction relative to the tyre's μ
  /// Split friction (ISO 14512): the left and the right wheels' μ scale; NaN = mu_scale.
  double mu_scale_left = std::numeric_limits<double>::quiet_NaN();
  double mu_scale_right = std::numeric_limits<double>::quiet_NaN();
};

/// A simple human driver on top of the steering-wheel input w[0]: a slow lane-keeping loop
/// (steering-wheel angle −k_e1 e_y − k_e3 e_ψ) and a speed hold (extra drive force
/// m · speed_gain · (target − v_x) on the driven axle, both wheels alike). Off by default.
struct DriverConfig {
  double k_e1 = 0.0;              ///< [rad/m]
  double k_e3 = 0.0;              ///< [rad/rad]
  double target_speed_mps = 0.0;  ///< 0: no speed hold
  double speed_gain = 0.5;        ///< [1/s]
  /// The steering fails at this time [s]: from then on the road wheels hold the angle they had
  /// (a locked steer-by-wire actuator), whatever the driver and w[0] ask. ∞ = never.
  double steering_fails_s = std::numeric_limits<double>::infinity();
  /// The driver's braking as a deceleration demand [m/s²] against time: m·a·R of brake torque,
  /// split front/rear by brakes.front_share, equal left and right (added to the DBC's, each wheel
  /// at most brakes.torque_max). Empty = none.
  TimeSignal brake_decel;
};

class VehicleTruthPlant final : public Plant {
 public:
  static constexpr int kNumStates = 20;
  enum Index {
    kX = 0,
    kY,
    kPsi,
    kVx,
    kVy,
    kR,
    kOmega0,
    kBrake0 = 10,
    kDelta = 14,
    kAx,
    kAy,
    kS,
    kEy,
    kEpsi
  };

  VehicleTruthPlant(VehicleParams vehicle, RoadConfig road, DriverConfig driver = {});

  int num_states() const override { return kNumStates; }
  int num_outputs() const override { return 4; }
  int num_w() const override { return 1; }
  void Derivative(double t, const double* x, double u, const double* w,
                  double* x_dot) const override;
  void Output(double t, const double* x, double* y) const override;
  void Disturbances(double t, const double* x, double* d1, double* d2) const override;
  std::string Describe() const override { return "vehicle truth plant (" + vehicle_.name + ")"; }
  std::vector<std::string> StateNames() const override;
  double ForwardSpeed(const double* x) const override { return x[kVx]; }
  void Integrate(const Rk4Segment& segment, double* x, Rk4Scratch* scratch) const override;

  const VehicleParams& vehicle() const { return vehicle_; }
  const RoadConfig& road() const { return road_; }
  const DriverConfig& driver() const { return driver_; }
  /// The steering wheel's angle [rad]: the driver's input `w0` (the scenario's steering_wheel
  /// signal) with the driver's lane holding, −k_e1 e_y − k_e3 e_ψ (what a wheel-angle sensor
  /// reads).
  double SteeringWheelAngle(double w0, double ey, double epsi) const {
    return w0 - driver_.k_e1 * ey - driver_.k_e3 * epsi;
  }
  /// The tyre of a wheel (0 front left, 1 front right, 2 rear left, 3 rear right).
  const MagicFormulaTyre& tyre(int wheel) const { return tyres_[wheel]; }

  /// Straight-line state at speed vx on the lane centre (wheels free rolling, actuators idle).
  void InitialState(double vx, double* x) const;

  /// Diagnostics of one evaluation: tyre loads and forces (wheel frame), for tests and logs.
  struct Forces {
    double Fz[4], Fx[4], Fy[4], kappa[4], alpha[4];
    double sum_Fx, sum_Fy, Mz;  ///< body frame
  };
  void EvaluateForces(double t, const double* x, Forces* f) const;

 private:
  template <bool kWithForces>
  void Rhs(double t, const double* x, double u, const double* w, double* x_dot, Forces* f) const;

  VehicleParams vehicle_;
  RoadConfig road_;
  DriverConfig driver_;
  MagicFormulaTyre tyres_[4];  // per wheel: fl, fr, rl, rr (split μ)
  double static_fz_[2];        // per wheel
  int drive_axle_ = 1;         // 0 front, 1 rear, −1 none
};

}  // namespace bstune

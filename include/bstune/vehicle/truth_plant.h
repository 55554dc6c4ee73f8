// The nonlinear "truth" vehicle: a double-track model with magic-formula tyres (combined slip),
// load transfer, per-wheel brake torques and steering through lags, drag, rolling resistance, on a
// lane with curvature, bank and crosswind. Input u = F_bs (> 0 brakes the left wheels), w[0] the
// steering-wheel angle; Output() gives e₁ … e₄ of eq. (83). Its frames and state layout:
// docs/equations.md#the-truth-vehicle.
#pragma once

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
};

/// A simple human driver on top of the steering-wheel input w[0]: a slow lane-keeping loop
/// (steering-wheel angle −k_e1 e_y − k_e3 e_ψ) and a speed hold (extra drive force
/// m · speed_gain · (target − v_x) on the driven axle, both wheels alike). Off by default.
struct DriverConfig {
  double k_e1 = 0.0;              ///< [rad/m]
  double k_e3 = 0.0;              ///< [rad/rad]
  double target_speed_mps = 0.0;  ///< 0: no speed hold
  double speed_gain = 0.5;        ///< [1/s]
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
  const MagicFormulaTyre& tyre(int axle) const { return tyres_[axle]; }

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
  MagicFormulaTyre tyres_[2];  // front, rear
  double static_fz_[2];        // per wheel
  int drive_axle_ = 1;         // 0 front, 1 rear, −1 none
};

}  // namespace bstune

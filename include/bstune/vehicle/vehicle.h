// Vehicle parameters (VEHICLE.json; read by io/vehicle_io.h) and the lateral error model of
// eq. (83) built from them (the coefficients: model/lateral_model.h).
#pragma once

#include <array>
#include <memory>
#include <string>

#include "bstune/model/coupled_model.h"
#include "bstune/model/lateral_model.h"

namespace bstune {

/// Magic-formula tyre data, per tyre; the stiffness factors follow from the vehicle's axle
/// cornering stiffness (see VehicleTruthPlant).
struct TyreParams {
  double mu = 1.0;    ///< peak friction coefficient μ (D = μ F_z)
  double C_y = 1.9;   ///< lateral shape factor (Pacejka, dry road)
  double E_y = 0.97;  ///< lateral curvature factor
  double C_x = 1.65;  ///< longitudinal shape factor
  double E_x = 0.0;   ///< longitudinal curvature factor
  /// Longitudinal slip stiffness per unit load, C_κ / F_z [1].
  double slip_stiffness_per_load = 16.0;
};

struct VehicleParams {
  std::string name;
  // All that eq. (83) needs (top level of VEHICLE.json).
  double m = 0.0;   ///< total mass [kg]
  double Iz = 0.0;  ///< yaw moment of inertia [kg m²]
  double lf = 0.0;  ///< c.g. to front axle [m]
  double lr = 0.0;  ///< c.g. to rear axle [m]
  double tw = 0.0;  ///< track width [m]
  double Cf = 0.0;  ///< front axle cornering stiffness [N/rad]
  double Cr = 0.0;  ///< rear axle cornering stiffness [N/rad]
  // Truth-plant data (sub-objects of VEHICLE.json).
  TyreParams tyre;
  double h_cg = 0.55;                  ///< c.g. height [m]
  double roll_stiffness_front = 0.55;  ///< front share of the lateral load transfer [0, 1]
  double load_transfer_lag_s = 0.05;   ///< suspension lag of the dynamic load transfer [s]
  double wheel_radius = 0.31;          ///< [m]
  double wheel_inertia = 1.0;          ///< per wheel [kg m²]
  double steering_ratio = 16.0;        ///< steering-wheel angle / road-wheel angle
  double steering_lag_s = 0.05;        ///< [s]
  double brake_lag_s = 0.08;           ///< first-order brake actuator lag [s]
  double brake_torque_max = 3000.0;    ///< per wheel [N m]
  double brake_front_share = 0.6;      ///< front share of a side's differential brake torque
  double rho_air = 1.2;                ///< [kg/m³]
  double CdA = 0.65;                   ///< drag coefficient × frontal area [m²]
  double rolling_resistance = 0.012;   ///< f_r
  /// Axle whose drive torque compensates drag and rolling resistance ("rear", "front", "none").
  std::string drive = "rear";

  double L() const { return lf + lr; }
  /// Checks ranges; throws ConfigError naming the field.
  void Validate() const;
};

/// eq. (83) from physical parameters at speed vx [m/s] (> 0).
LateralCoefficients LateralErrorCoefficients(const VehicleParams& v, double vx);

/// Assumption 2 for (83): a24 s + a23 Hurwitz ⇔ a24 > 0 (understeer). margin = a23/a24 [1/s],
/// the root's distance from the imaginary axis; ≤ 0 or NaN when it fails.
struct Assumption2Report {
  bool holds = false;
  double margin = 0.0;
  std::string message;
};
Assumption2Report CheckAssumption2(const LateralCoefficients& c);

/// The coupled-normal-form model of eq. (83) (n = 4, r = 2, w = (δ, ψ̇_des)). Throws ConfigError
/// if the coefficients are not finite or b_F4 = 0.
std::unique_ptr<CoupledModel> MakeLateralErrorModel(const LateralCoefficients& c);

/// The understeer gradient K = m/L (l_r/C_f − l_f/C_r) [rad/(m/s²)] of the single-track model:
/// steady-state δ = L/R + K a_y.
double UndersteerGradient(const VehicleParams& v);

}  // namespace bstune

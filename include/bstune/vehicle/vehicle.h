// Vehicle parameters (VEHICLE.json) and the lateral error model of eq. (83).
//
// Lateral error dynamics (Rajamani, lane keeping), with C_f, C_r the cornering stiffness of a whole
// axle [N/rad], e₁ the lateral offset of the c.g. from the lane centre (positive left), e₂ = ė₁,
// e₃ the yaw error ψ − ψ_des, e₄ = ė₃, V_x the speed:
//   ė₂ = a22 e₂ + a23 e₃ + a24 e₄ + b_d2 δ + b_w2 ψ̇_des (+ d₁)
//   ė₄ = a42 e₂ + a43 e₃ + a44 e₄ + b_d4 δ + b_w4 ψ̇_des + b_F4 F_bs (+ d₂)
//   a22 = −(C_f + C_r)/(m V_x)          a23 = (C_f + C_r)/m      a24 = (C_r l_r − C_f l_f)/(m V_x)
//   a42 = (C_r l_r − C_f l_f)/(I_z V_x)  a43 = (C_f l_f − C_r l_r)/I_z
//   a44 = −(C_f l_f² + C_r l_r²)/(I_z V_x)
//   b_d2 = C_f/m   b_d4 = C_f l_f/I_z   b_w2 = (C_r l_r − C_f l_f)/(m V_x) − V_x
//   b_w4 = −(C_f l_f² + C_r l_r²)/(I_z V_x)   b_F4 = t_w/(2 I_z)
// (ERRATA's a₂₃ = 2(C_f + C_r)/m is the same with the stiffness of one tyre.) F_bs > 0 brakes the
// left side and yaws the car to the left. In the coupled normal form: n = 4, r = 2,
// w = (δ, ψ̇_des), a₃ = a23, a₄ = a24, f_r = a22 e₂ + b_d2 δ + b_w2 ψ̇_des,
// f_n = a42 e₂ + a43 e₃ + a44 e₄ + b_d4 δ + b_w4 ψ̇_des, g = b_F4.
#pragma once

#include <array>
#include <memory>
#include <string>

#include "bstune/model/coupled_model.h"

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

/// Reads VEHICLE.json; errors name file and field.
VehicleParams LoadVehicle(const std::string& path);
VehicleParams ParseVehicle(const std::string& text, const std::string& origin);

/// The 11 coefficients of eq. (83) at one speed.
struct LateralCoefficients {
  double a22 = 0, a23 = 0, a24 = 0, a42 = 0, a43 = 0, a44 = 0;
  double b_d2 = 0, b_d4 = 0, b_w2 = 0, b_w4 = 0, b_F4 = 0;
  double vx = 0;  ///< the speed they hold at [m/s]

  static constexpr std::array<const char*, 11> kNames = {
      "a22", "a23", "a24", "a42", "a43", "a44", "b_d2", "b_d4", "b_w2", "b_w4", "b_F4"};
  std::array<double, 11> Values() const {
    return {a22, a23, a24, a42, a43, a44, b_d2, b_d4, b_w2, b_w4, b_F4};
  }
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

// Logs that the project's own simulator did not make: another car, written from the physics in
// other coordinates (lateral velocity and yaw rate, not eq. (83)'s error states), integrated
// another way (the exact zero-order-hold discretisation by a matrix exponential for held
// inputs and linear tyres; many small RK4 steps for continuous steering or magic-formula tyres),
// with the inputs applied as a data-acquisition or by-wire system applies a command: held for a
// sample. Used to test identification on data it was not made with (issue 13).
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "bstune/identify/vehicle_log.h"
#include "bstune/model/lateral_model.h"
#include "bstune/vehicle/vehicle.h"

namespace bstune::testing {

/// The other car (m, I_z, l_f, l_r, C_f, C_r per axle as the issue measured; t_w ours).
struct ForeignCar {
  double m = 1412.0, Iz = 1537.0, lf = 1.06, lr = 1.85, Cf = 128916.0, Cr = 85944.0, tw = 1.55;
  /// Magic-formula tyres (Pacejka, Fy = D sin(C atan(Bα − E(Bα − atan Bα)))), with B set so that
  /// the slope at α = 0 is C_f or C_r, D = μ F_z of the axle.
  bool magic_formula = false;
  double mu = 1.0, C = 1.3, E = -0.5;
};

struct ForeignLogOptions {
  double speed_kmh = 80.0;
  double duration_s = 60.0;
  double rate_hz = 100.0;
  bool delta_held = true;          ///< δ a command held for a sample; else continuous in time
  double delta_amplitude = 0.01;   ///< rad, of the largest of the steering's sines
  double force_amplitude = 400.0;  ///< N, of the held pseudo-random braking pulses
  double brake_lag_s = 0.0;        ///< first-order lag between the command and the force
  /// Sensor noise std on e1 … e4 (white) and on the logged δ (white, of a continuous δ only).
  std::array<double, 4> noise_std{};
  double delta_noise_std = 0.0;
  double jitter = 0.0;  ///< each sample time moved by up to ± jitter × the period (uniform)
  uint64_t seed = 1;    ///< of the braking pulses
  uint64_t noise_seed = 1;
};

/// The car as a VEHICLE.json would give it (grey-box identification's known m, l_f, l_r, t_w).
VehicleParams AsVehicle(const ForeignCar& car);

/// The coefficients a straight-road log excites (all but b_w2, b_w4).
inline constexpr int kStraightRoadCoefficients[] = {
    LateralCoefficients::kA22, LateralCoefficients::kA23, LateralCoefficients::kA24,
    LateralCoefficients::kA42, LateralCoefficients::kA43, LateralCoefficients::kA44,
    LateralCoefficients::kBd2, LateralCoefficients::kBd4, LateralCoefficients::kBF4};

/// A straight-road log (ψ̇_des = 0) of the car at a constant speed.
VehicleLog ForeignLog(const ForeignCar& car, const ForeignLogOptions& options,
                      const std::string& path = "foreign.csv");

/// Eq. (83)'s coefficients of the linear car at vx, from its matrices in (e1, v_y, e2, r)
/// transformed to (e1, ė1, e2, ė2): not from the project's formula.
LateralCoefficients ForeignTruth(const ForeignCar& car, double vx);

}  // namespace bstune::testing

// Internal: the amplitude check of stage 0 — a per-log estimate of the lateral acceleration and
// (with the vehicle's l_f, l_r) the front and rear slip angles, the warning when the logs go
// beyond the tyres' linear range, and the samples IdentifyOptions::max_lateral_acceleration
// leaves out.
#pragma once

#include <numbers>
#include <string>
#include <vector>

#include "bstune/identify/vehicle_log.h"
#include "bstune/vehicle/vehicle.h"
#include "log_checks.h"

namespace bstune::identify_internal {

/// Beyond these a tyre's force is no longer proportional to its slip (eq. (83)'s C_f, C_r).
inline constexpr double kLinearLateralAcceleration = 4.0;                   // [m/s²]
inline constexpr double kLinearSlipAngle = 3.0 * std::numbers::pi / 180.0;  // [rad]
/// A share of samples beyond the linear range above this draws the warning.
inline constexpr double kSaturatedShare = 0.05;

struct LogAmplitude {
  /// a_y per sample [m/s²]: the log's `ay` column (an accelerometer) when it has one, else
  /// ë₁ + v_x ψ̇_des from the slope of the measured ė₁ over 0.1 s.
  std::vector<double> ay;
  bool from_accelerometer = false;
  /// Front and rear slip angles [rad] from the measured states (empty without a vehicle).
  std::vector<double> alpha_f, alpha_r;
  bool Beyond(size_t k) const;  ///< sample k is beyond the linear range
};
LogAmplitude EstimateAmplitude(const VehicleLog& log, const VehicleParams* vehicle);

/// The pieces of one log with the samples whose |a_y| exceeds `max_lateral_acceleration`
/// left out (each run between them a piece of its own, as at a gap; infinite: none left out),
/// and the warning when more than kSaturatedShare of what remains is beyond the linear range.
std::vector<VehicleLog> LimitAmplitude(std::vector<VehicleLog> pieces, const VehicleParams* vehicle,
                                       double max_lateral_acceleration,
                                       std::vector<std::string>* warnings);

}  // namespace bstune::identify_internal

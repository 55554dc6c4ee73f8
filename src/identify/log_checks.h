// Internal: what a log must satisfy before identification uses it (stage 0). Each refusal is a
// ConfigError naming the log, the line and the column; what is only doubtful is a warning.
#pragma once

#include <string>
#include <vector>

#include "bstune/identify/identify.h"
#include "bstune/identify/vehicle_log.h"

namespace bstune::identify_internal {

/// The bounds of a log that identification accepts (the schema's SI units).
struct LogLimits {
  /// Eq. (83) divides by v_x: slower rows are refused [m/s].
  static constexpr double kMinSpeed = 1.0;
  static constexpr double kMaxSpeed = 100.0;         ///< 360 km/h [m/s]
  static constexpr double kMaxSteer = 1.0;           ///< road-wheel angle δ, 57° [rad]
  static constexpr double kMaxForce = 1e5;           ///< F_bs [N]
  static constexpr double kMaxYawRate = 5.0;         ///< ψ̇_des and e4 [rad/s]
  static constexpr double kMaxOffset = 1e3;          ///< e1 [m]
  static constexpr double kMaxLateralSpeed = 100.0;  ///< e2 = ė₁ [m/s]
  static constexpr double kMaxHeading = 3.2;         ///< e3, about π [rad]
  /// A median sample period above this is taken as time in the wrong unit [s].
  static constexpr double kMaxPeriod = 1.0;
  /// A step longer than this many median periods is a gap.
  static constexpr double kGapPeriods = 2.5;
  /// Sample periods spread wider than this (relative to the median) draw a warning.
  static constexpr double kIrregularSpread = 0.01;
};

/// Refuses a log whose rows identification cannot use: speeds below LogLimits::kMinSpeed,
/// values no car logs in these units. (The time column's unit is SplitAtGaps's check, from the
/// median period it needs anyway.)
void CheckLog(const VehicleLog& log);

/// A δ beyond 0.3 rad (17°) above 10 m/s is a steering-wheel angle more likely than a road wheel's
/// (at 15.5:1, 0.3 rad of wheel is 0.02 rad at the road): warned about, naming the column to map.
void WarnOfASteeringWheelAngle(const VehicleLog& log, const VehicleParams* vehicle,
                               std::vector<std::string>* warnings);

/// A checked log as identification uses it: a median sample period above LogLimits::kMaxPeriod
/// refused (time in the wrong unit), then split at its gaps (a step above
/// LogLimits::kGapPeriods median periods) into pieces without continuity across them, pieces
/// of fewer than kMinPieceSamples dropped; periods that spread beyond
/// LogLimits::kIrregularSpread draw a warning (each step is integrated over its own period).
/// Each step is said in `warnings`, naming the log and the lines.
std::vector<VehicleLog> SplitAtGaps(const VehicleLog& log, std::vector<std::string>* warnings);
inline constexpr size_t kMinPieceSamples = 10;

/// Refuses the same data given twice among the estimation logs (it would shrink the stated
/// std as if it were independent); warns on a validation log equal to an estimation log.
void CheckDistinctLogs(const std::vector<VehicleLog>& logs,
                       const std::vector<VehicleLog>& validation,
                       std::vector<std::string>* warnings);

/// One drive given twice but not as an exact copy (rounded, a cell changed, cropped by a few
/// samples): two logs of one sample period whose δ, F_bs and e1 … e4 agree, at the shift of at
/// most kMaxDuplicateShift samples that fits best, over 90 % of the shorter, to within
/// kDuplicateTolerance of each signal's noise (NoiseStd; at least 1e-5 of its spread, for
/// noise-free logs). Independent drives of one maneuver differ by √2 noise and are not one. The
/// indices of the estimation logs to leave out (the later of each pair; the std is then one
/// drive's), with a warning each; a validation log that is an estimation log's drive is warned
/// about. At most kMaxDuplicateWork sample comparisons in all (the rest is said, not checked).
inline constexpr size_t kMaxDuplicateShift = 200;
inline constexpr double kDuplicateTolerance = 0.3;
inline constexpr double kMaxDuplicateWork = 5e8;
std::vector<size_t> NearDuplicateLogs(const std::vector<VehicleLog>& logs,
                                      const std::vector<VehicleLog>& validation,
                                      std::vector<std::string>* warnings);

}  // namespace bstune::identify_internal

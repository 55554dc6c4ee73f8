// Internal: statistics of logged signals, and which inputs of the estimation logs excite the
// model (stage 1 of identification).
#pragma once

#include <string>
#include <vector>

#include "bstune/identify/vehicle_log.h"

namespace bstune::identify_internal {

/// Robust noise estimate from second differences: σ ≈ MAD(Δ²y)/(0.6745 √6).
double NoiseStd(const std::vector<const std::vector<double>*>& series);
/// Standard deviation over the samples of all series.
double StdOf(const std::vector<const std::vector<double>*>& series);
/// NoiseStd of the distinct samples only (a 20 Hz camera logged at 100 Hz holds its samples).
double DistinctNoiseStd(const std::vector<const std::vector<double>*>& u);

/// Which inputs vary clearly above their own sample-to-sample noise in the estimation logs.
struct Excitation {
  bool delta = false;  ///< the steering angle δ
  bool psid = false;   ///< ψ̇_des, with a low-frequency part (real curvature, not camera noise)
  bool force = false;  ///< F_bs (a command: no sensor noise)
  /// Nothing to identify: δ and F_bs both constant.
  bool none() const { return !delta && !force; }
};

/// The excitation of the logs, with a warning for every input that is not excited (and, in free
/// mode, for logs whose speeds differ by more than 5 %). `vx` is the logs' mean speed.
Excitation AnalyseExcitation(const std::vector<VehicleLog>& logs, bool grey_box, double vx,
                             std::vector<std::string>* warnings);

}  // namespace bstune::identify_internal

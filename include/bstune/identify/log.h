// Reading vehicle logs in the DESIGN log schema (what `bstune log` writes and `identify` reads).
//
// CSV with a header row; `#` lines are comments (metadata). SI units, angles in rad. Required:
// t (strictly increasing), vx, delta, psi_dot_des, F_bs, e1, e2, e3, e4. The optional columns
// of the schema (yaw_rate, ay, c0 … c3, bank, e1_true … e4_true, steering_wheel) are kept by
// name; unknown columns are ignored, whatever they hold. Every error names the file, the line
// and the column.
#pragma once

#include <array>
#include <map>
#include <string>
#include <vector>

namespace bstune {

struct VehicleLog {
  std::string path;
  std::vector<std::string> comments;  ///< the `#` lines, without the '#'
  std::vector<double> t, vx, delta, psi_dot_des, F_bs;
  std::array<std::vector<double>, 4> e;                 ///< measured e1 … e4
  std::map<std::string, std::vector<double>> optional;  ///< optional schema columns by name

  size_t size() const { return t.size(); }
  /// Mean of vx over the log [m/s].
  double MeanSpeed() const;
};

inline constexpr std::array<const char*, 9> kRequiredLogColumns = {
    "t", "vx", "delta", "psi_dot_des", "F_bs", "e1", "e2", "e3", "e4"};

/// Reads a log; throws ConfigError "FILE:LINE: column 'NAME': …" on any defect (missing column,
/// non-number, NaN or infinity, time not increasing, wrong number of fields, no data).
VehicleLog ReadVehicleLog(const std::string& path);
VehicleLog ParseVehicleLog(const std::string& text, const std::string& origin);

}  // namespace bstune

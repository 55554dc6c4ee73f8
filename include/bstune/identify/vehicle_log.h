// A vehicle log in the DESIGN log schema, as identification uses it (read by io/log_io.h, written
// by `bstune log`): SI units, angles in rad. Required: t (strictly increasing), vx, delta,
// psi_dot_des, F_bs, e1, e2, e3, e4. The optional columns of the schema (yaw_rate, ay, c0 … c3,
// bank, e1_true … e4_true, steering_wheel) are kept by name.
#pragma once

#include <array>
#include <map>
#include <numeric>
#include <string>
#include <vector>

namespace bstune {

struct VehicleLog {
  std::string path;
  std::vector<std::string> comments;  ///< the `#` lines, without the '#'
  std::vector<double> t, vx, delta, psi_dot_des, F_bs;
  std::array<std::vector<double>, 4> e;                 ///< measured e1 … e4
  std::map<std::string, std::vector<double>> optional;  ///< optional schema columns by name
  /// The file line of each row, for messages (empty when the log was not read from a file).
  std::vector<size_t> line;
  /// A log split at its gaps is identified as `pieces` independent pieces; this is piece
  /// number `piece` (1-based; 0 = the whole log).
  int piece = 0;
  int pieces = 1;

  /// The path, and the piece when the log was split: "drive.csv (piece 2 of 3)".
  std::string Name() const {
    if (pieces <= 1) return path;
    return path + " (piece " + std::to_string(piece) + " of " + std::to_string(pieces) + ")";
  }

  size_t size() const { return t.size(); }
  /// Mean of vx over the log [m/s].
  double MeanSpeed() const {
    if (vx.empty()) return 0.0;
    return std::accumulate(vx.begin(), vx.end(), 0.0) / static_cast<double>(vx.size());
  }
};

inline constexpr std::array<const char*, 9> kRequiredLogColumns = {
    "t", "vx", "delta", "psi_dot_des", "F_bs", "e1", "e2", "e3", "e4"};

}  // namespace bstune

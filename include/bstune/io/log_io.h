// Reading vehicle logs in the DESIGN log schema (what `bstune log` writes and `identify` reads).
//
// CSV with a header row; `#` lines are comments (metadata). SI units, angles in rad. Required:
// t (strictly increasing), vx, delta, psi_dot_des, F_bs, e1, e2, e3, e4. The optional columns
// of the schema (yaw_rate, ay, c0 … c3, bank, e1_true … e4_true, steering_wheel) are kept by
// name; unknown columns are ignored, whatever they hold. A comment `# intersample: delta=zoh,
// F_bs=zoh` declares how inputs behaved between samples. Every error names the file, the line
// and the column.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include "bstune/identify/vehicle_log.h"

namespace bstune {

/// The bounds of a log file: its size, one line, and the rows (5.5 h at 100 Hz).
inline constexpr size_t kMaxLogBytes = size_t{512} << 20;
inline constexpr size_t kMaxLogLineBytes = size_t{64} << 10;
inline constexpr size_t kMaxLogRows = 2000000;

/// Where a schema column is in a user's own CSV, and in what unit: `delta=steer_angle_deg:deg`.
/// A schema column the map does not name is read from the column of its own name, in SI.
struct LogColumn {
  std::string schema;  ///< t, vx, delta, psi_dot_des, F_bs, e1 … e4, or an optional column
  std::string source;  ///< the file's column
  std::string unit;    ///< as written ("" = SI)
  double scale = 1.0;  ///< SI value = file value × scale
};
struct LogColumnMap {
  std::vector<LogColumn> columns;
  bool empty() const { return columns.empty(); }
  const LogColumn* Find(const std::string& schema) const;
};
/// `delta=steer_angle_deg:deg, vx=speed_kmh:km/h, t=time_ms:ms` (SOURCE may be left out:
/// `delta=:deg`, the column of the schema's name in degrees). Units: s, ms, us (time); m, cm
/// (length); rad, deg (angle); m/s, km/h (speed); rad/s, deg/s (rate); N, kN (force); m/s^2, g
/// (acceleration); each checked against what the schema column measures. Throws ConfigError
/// naming `origin` and the entry.
LogColumnMap ParseLogColumnMap(const std::string& spec, const std::string& origin);
/// LOGMAP.json: {"delta": "steer_angle_deg:deg", "t": {"column": "time_ms", "unit": "ms"}, …}.
LogColumnMap LoadLogColumnMap(const std::string& path);

/// An intersample declaration, `delta=zoh, F_bs=zoh` (inputs delta, psi_dot_des, F_bs; values
/// zoh, foh, cubic, and with `allow_auto` auto), merged into `*out`; an input already declared
/// there is an error, not an override. A log's `# intersample:` lines are read so (without
/// auto); `identify --intersample` too. Returns "" or what is wrong, naming the entry.
std::string ParseIntersampleDeclaration(std::string_view spec, bool allow_auto,
                                        IntersampleDeclaration* out);

/// Reads a log; throws ConfigError "FILE:LINE: column 'NAME': …" on any defect (missing column,
/// non-number, NaN or infinity, time not increasing, wrong number of fields, no data, a bound
/// above exceeded). With a column map, the columns are found and converted by it. A time that
/// counts from a clock's epoch (|t| ≥ 10⁵ s at the first row, as UNIX time) is read relative to
/// its first row without losing digits (integer and fraction apart), and a comment records the
/// offset. A log without a delta column but with a steering_wheel one is read with the wheel
/// required in delta's place and `delta` empty (VehicleLog::delta_from_steering_wheel):
/// WithRoadWheelAngle (identify.h) fills it with the steering ratio, as identify does.
VehicleLog ReadVehicleLog(const std::string& path, const LogColumnMap& map = {});
VehicleLog ParseVehicleLog(const std::string& text, const std::string& origin,
                           const LogColumnMap& map = {});

}  // namespace bstune

// Reading vehicle logs in the DESIGN log schema (what `bstune log` writes and `identify` reads).
//
// CSV with a header row; `#` lines are comments (metadata). SI units, angles in rad. Required:
// t (strictly increasing), vx, delta, psi_dot_des, F_bs, e1, e2, e3, e4. The optional columns
// of the schema (yaw_rate, ay, c0 … c3, bank, e1_true … e4_true, steering_wheel) are kept by
// name; unknown columns are ignored, whatever they hold. Every error names the file, the line
// and the column.
#pragma once

#include <cstddef>
#include <string>

#include "bstune/identify/vehicle_log.h"

namespace bstune {

/// The bounds of a log file: its size, one line, and the rows (5.5 h at 100 Hz).
inline constexpr size_t kMaxLogBytes = size_t{512} << 20;
inline constexpr size_t kMaxLogLineBytes = size_t{64} << 10;
inline constexpr size_t kMaxLogRows = 2000000;

/// Reads a log; throws ConfigError "FILE:LINE: column 'NAME': …" on any defect (missing column,
/// non-number, NaN or infinity, time not increasing, wrong number of fields, no data, a bound
/// above exceeded).
VehicleLog ReadVehicleLog(const std::string& path);
VehicleLog ParseVehicleLog(const std::string& text, const std::string& origin);

}  // namespace bstune

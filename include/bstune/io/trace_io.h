// Writing a run's results: trace.csv, summary.json, and a maneuver's log in the DESIGN schema.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "bstune/io/scenario_io.h"
#include "bstune/sim/simulator.h"
#include "bstune/sim/trace.h"
#include "bstune/version.h"

namespace bstune {

/// CSV with a header row; numbers with 17 significant digits (round-trips doubles exactly).
std::string TraceToCsv(const Trace& trace);

/// A maneuver's trace in the DESIGN log schema (decimated to its log rate): `#` metadata lines,
/// then t, vx, delta, psi_dot_des, F_bs, e1 … e4 (measured), e1_true … e4_true, yaw_rate, ay,
/// c0 … c3, bank, steering_wheel.
std::string ManeuverLogCsv(const Maneuver& maneuver, const Trace& trace);

/// summary.json: status, timing, gains, Assumption 2 and the metrics (NaN written as null).
std::string SummaryJson(const Simulator& simulator, const RunResult& result, uint64_t seed);

}  // namespace bstune

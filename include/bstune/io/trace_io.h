// Writing a run's results: trace.csv, summary.json, and a maneuver's log in the DESIGN schema.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "bstune/io/scenario_io.h"
#include "bstune/sim/simulator.h"
#include "bstune/sim/substeps.h"
#include "bstune/sim/trace.h"
#include "bstune/version.h"

namespace bstune {

/// CSV with a header row; every number in the shortest digits that read back as the same double
/// (std::to_chars), a non-finite one as nan, inf or -inf.
std::string TraceToCsv(const Trace& trace);
/// The same CSV written to `path` atomically as it is formatted, a block of rows at a time: the
/// text is never held whole (a 4 GiB trace needs no 10 GB string).
void WriteTraceCsv(const std::filesystem::path& path, const Trace& trace);

/// A maneuver's trace in the DESIGN log schema (decimated to its log rate): `#` metadata lines,
/// then t, vx, delta, psi_dot_des, F_bs, e1 … e4 (measured), e1_true … e4_true, yaw_rate, ay,
/// c0 … c3, bank, steering_wheel.
std::string ManeuverLogCsv(const Maneuver& maneuver, const Trace& trace);

/// summary.json: status, timing, gains, Assumption 2 and the metrics (NaN written as null).
std::string SummaryJson(const Simulator& simulator, const RunResult& result, uint64_t seed,
                        const SubstepsChoice* substeps = nullptr);

}  // namespace bstune

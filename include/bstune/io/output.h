// Writing a run's results: trace.csv, summary.json and the paper-style figures.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "bstune/io/scenario_io.h"
#include "bstune/sim/simulator.h"
#include "bstune/sim/trace.h"

namespace bstune {

inline constexpr const char* kVersion = "0.1.0";

/// CSV with a header row; numbers with 17 significant digits (round-trips doubles exactly).
std::string TraceToCsv(const Trace& trace);

/// A maneuver's trace in the DESIGN log schema (decimated to its log rate): `#` metadata lines,
/// then t, vx, delta, psi_dot_des, F_bs, e1 … e4 (measured), e1_true … e4_true, yaw_rate, ay,
/// c0 … c3, bank, steering_wheel.
std::string ManeuverLogCsv(const Maneuver& maneuver, const Trace& trace);

/// summary.json: status, timing, gains, Assumption 2 and the metrics (NaN written as null).
std::string SummaryJson(const Simulator& simulator, const RunResult& result, uint64_t seed);

/// Draws Figures 1–5 of the paper from `dir`/trace.csv into `dir` with gnuplot:
/// fig1_disturbances.png, fig2_s1_s2.png, fig3_tracking.png, fig4_states.png, fig5_input.png.
/// Returns the files written. Throws std::runtime_error if gnuplot is missing or fails.
std::vector<std::string> PlotPaperFigures(const std::filesystem::path& dir, const Trace& trace,
                                          int n, int r, const std::string& title);

/// Draws Figures 7–9 of the paper from `dir`/trace.csv (and `dir`/trace_no_dbc.csv when
/// `with_no_dbc`): fig7_steering.png (steering-wheel angle), fig8_offset_and_input.png (e₁ with
/// and without DBC, and F_bs), fig9_disturbances.png (the DOB estimates). Returns the files.
std::vector<std::string> PlotVehicleFigures(const std::filesystem::path& dir, const Trace& trace,
                                            bool with_no_dbc, const std::string& title);

/// A gnuplot string literal that holds `s` exactly and that gnuplot cannot execute: a
/// double-quoted string with every byte outside [A-Za-z0-9 ._+-/,:=()[]] as an octal escape
/// (gnuplot runs `...` even inside double quotes). Every name in a script goes through it.
std::string GnuplotQuote(const std::string& s);

/// Runs gnuplot on `script` with `dir` as the working directory, then renames every
/// "NAME.png.tmp" it produced to "NAME.png" (atomic outputs). Throws on failure.
void RunGnuplot(const std::filesystem::path& dir, const std::string& script,
                const std::vector<std::string>& outputs);

}  // namespace bstune

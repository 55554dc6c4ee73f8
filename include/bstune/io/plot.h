// Figures with gnuplot: the script runs in the output directory with every name in it quoted
// by GnuplotQuote; gnuplot draws each figure into a temporary that bstune opened (the atomic
// writer's) and that is renamed into place. The figures of each workflow draw data they are
// given; none of them simulates.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "bstune/sim/trace.h"

namespace bstune {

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

/// The line of a script that sends what follows to figure `index` of RunGnuplot's `outputs`
/// (a descriptor bstune opened: a script names no output file).
std::string GnuplotOutput(size_t index);

/// For a signal handler: kills (SIGKILL) every gnuplot that RunGnuplot is waiting for. gnuplot
/// runs in a process group of its own, so a Ctrl-C does not reach it; a command that ends at once
/// calls this first. Async-signal-safe.
void StopLivePlots() noexcept;

/// Runs gnuplot on `script` (given on its standard input, never as a file) with `dir` as the
/// working directory. Figure i of `outputs` is a temporary opened by AtomicFileWriter and given
/// to gnuplot as a descriptor (GnuplotOutput(i)); it is renamed into place when gnuplot succeeds
/// and removed otherwise. Throws on failure.
void RunGnuplot(const std::filesystem::path& dir, const std::string& script,
                const std::vector<std::string>& outputs);

}  // namespace bstune

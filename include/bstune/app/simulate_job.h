// `bstune simulate`: one closed-loop run of a scenario, with its trace, summary and figures.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "bstune/sim/simulator.h"
#include "bstune/sim/substeps.h"

namespace bstune {

struct SimulateOptions {
  std::string scenario;  ///< SCENARIO.json (with scenario_text: the name its messages give)
  /// The scenario's JSON itself, read instead of the file `scenario` when not empty (the Python
  /// module's dicts); relative paths in it are relative to the working directory.
  std::string scenario_text;
  /// The output directory. Empty: nothing is written (no figures either); the trace (when
  /// trace_csv) and summary.json's text are returned in the summary.
  std::filesystem::path out;
  /// A GAINS.json replacing the scenario's gains (or its controller, for a tuned baseline).
  std::string gains;
  uint64_t seed = 0;  ///< measurement-noise seed replacing the scenario's (0 = keep)
  std::optional<SimulationMode> mode;  ///< replaces timing.mode
  bool plots = true;
  bool no_limit = false;  ///< run beyond kMaxPlantSteps
  /// trace.csv, trace.h5 (HDF5: TraceHdf5Available()) or both. The figures read trace.csv, so
  /// they are skipped, with a warning, without it.
  bool trace_csv = true;
  bool trace_hdf5 = false;
  /// Threads for the run (0 = all cores): with 2 or more (3 with trace.csv, whose writer has one
  /// of its own), a continuous run with an adaptive integrator records beside its integration
  /// (RunOptions::record_beside; the same results).
  int threads = 0;
};

struct SimulateSummary {
  std::string scenario;    ///< its name
  std::string controller;  ///< "backstepping_dob_sta, s2d source model", "lqr", "no controller"
  SimulationMode mode = SimulationMode::kSampled;
  double z2_after_s = 0.0;  ///< the window of the max |z₂| metric
  RunResult result;
  /// With timing.plant_substeps "auto": the sub-steps chosen, and how well they agree.
  std::optional<SubstepsChoice> substeps;
  double run_time_in_seconds = 0.0;  ///< the run itself (with its clean twin for noise)
  std::vector<std::string> files;    ///< written: the trace(s), summary.json, then the rest
  std::vector<std::string> warnings;
  Trace trace;               ///< the run's (trace.csv's columns and rows)
  std::string summary_json;  ///< summary.json's text
};

/// Loads the scenario, checks every output location (none with `out` empty), runs it (with a clean
/// run first when it has noise), writes DIR/trace.csv (and/or DIR/trace.h5) and DIR/summary.json,
/// on the vehicle also the run without DBC (trace_no_dbc.csv), and the figures. A diverged run is a
/// result (its outputs are written), not an error. Throws ConfigError for invalid input,
/// std::runtime_error for a failed write.
SimulateSummary RunSimulate(const SimulateOptions& options);

}  // namespace bstune

// Writing a run's results: trace.csv, summary.json, and a maneuver's log in the DESIGN schema.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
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
/// The same while another thread's run records `trace` (RunOptions::trace_progress = `progress`):
/// each block of rows is formatted as soon as the run has recorded it, on this thread, and the
/// rest on several once the run is done; the same bytes. Returns when the run is done and the
/// file written. Reads only the rows `progress` has published.
void WriteTraceCsv(const std::filesystem::path& path, const Trace& trace,
                   const TraceProgress& progress);

/// Whose units a trace's columns carry in trace.h5: the lateral-error scenarios' (the model (83)
/// and the truth vehicle: SI units by column), or a model's own (only t in s; the others "").
enum class TraceUnits { kModel, kLateral };

/// What trace.h5 records beside the columns.
struct TraceHdf5Info {
  std::string scenario;  ///< the scenario's name (attribute "scenario")
  TraceUnits units = TraceUnits::kModel;
};

/// Whether this build writes HDF5 (CMake found Debian's libhdf5-dev).
bool TraceHdf5Available();
/// A column's unit in trace.h5 ("" when the column has no stated unit).
std::string TraceColumnUnit(std::string_view column, TraceUnits units);
/// The dataset name of a column: the CSV's name, with '%' and '/' written %25 and %2F (HDF5
/// reads '/' as a path).
std::string Hdf5DatasetName(std::string_view column);
/// trace.h5: one 1-D float64 dataset per column, named as in the CSV (Hdf5DatasetName), each
/// with a "units" attribute; file attributes "creator", "scenario" and "columns" (the names in
/// the CSV's order, one a line). Written atomically; throws std::runtime_error naming the file
/// (also when this build has no HDF5).
void WriteTraceHdf5(const std::filesystem::path& path, const Trace& trace,
                    const TraceHdf5Info& info);

/// A maneuver's trace in the DESIGN log schema (decimated to its log rate): `#` metadata lines,
/// then t, vx, delta, psi_dot_des, F_bs, e1 … e4 (measured), e1_true … e4_true, yaw_rate, ay,
/// c0 … c3, bank, steering_wheel.
std::string ManeuverLogCsv(const Maneuver& maneuver, const Trace& trace);

/// summary.json: status, timing, gains, Assumption 2 and the metrics (NaN written as null).
std::string SummaryJson(const Simulator& simulator, const RunResult& result, uint64_t seed,
                        const SubstepsChoice* substeps = nullptr);

}  // namespace bstune

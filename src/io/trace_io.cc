#include <nlohmann/json.hpp>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <thread>
#include <utility>
#include <vector>

#include "bstune/format.h"
#include "bstune/io/atomic_file.h"
#include "bstune/io/scenario_io.h"
#include "bstune/io/trace_io.h"
#include "bstune/sim/parallel.h"
#include "bstune/vehicle/truth_plant.h"
#include "json_config.h"

namespace bstune {

namespace {

void FormatHeader(const Trace& trace, std::string* out) {
  for (int c = 0; c < trace.cols(); ++c) {
    if (c) *out += ',';
    *out += trace.columns()[static_cast<size_t>(c)];
  }
  *out += '\n';
}

// Appends rows [begin, end) to `out`: shortest round-trip digits (std::to_chars).
void FormatRows(const Trace& trace, int begin, int end, std::string* out) {
  // A row: at most 24 characters a number (shortest round trip of a double) and its comma.
  const size_t row_bytes = static_cast<size_t>(trace.cols()) * 25 + 1;
  size_t used = out->size();
  out->resize(used + row_bytes * static_cast<size_t>(std::max(0, end - begin)));
  for (int k = begin; k < end; ++k) {
    char* p = out->data() + used;
    char* const limit = p + row_bytes;
    for (int c = 0; c < trace.cols(); ++c) {
      if (c) *p++ = ',';
      p = std::to_chars(p, limit, trace(k, c)).ptr;
    }
    *p++ = '\n';
    used = static_cast<size_t>(p - out->data());
  }
  out->resize(used);
}

// Rows per formatted block: about 190 kB of a 30-column trace (larger blocks cost more page
// faults on their first touch than they save in batches: docs/performance.md).
constexpr int kTraceBlockRows = 256;
// The most threads the trace writer takes (formatting is what it spends its time on).
constexpr int kTraceWriterThreads = 4;

}  // namespace

std::string TraceToCsv(const Trace& trace) {
  std::string all;
  FormatHeader(trace, &all);
  FormatRows(trace, 0, trace.rows(), &all);
  return all;
}

namespace {

// WriteTraceCsv's loop: `available()` gives the rows that may be read and whether they are all of
// them; a batch of blocks is formatted once whole blocks are there (or the last, once all are),
// on one thread while the trace grows and on the pool after.
template <class Available>
void WriteBlocks(const std::filesystem::path& path, const Trace& trace, int threads,
                 Available available) {
  AtomicFileWriter writer(path);
  std::string header;
  FormatHeader(trace, &header);
  writer.Append(header);
  // Blocks of rows formatted on several threads, a batch at a time, and written in order: the
  // same bytes as one thread, at most 2 × threads blocks in memory.
  ParallelFor pool(threads);
  std::vector<std::string> batch(static_cast<size_t>(2 * threads));
  int next = 0;  // the first row not written
  for (;;) {
    const auto [rows, all] = available();
    const int whole = all ? rows : rows - rows % kTraceBlockRows;  // rows ready in whole blocks
    if (next >= whole) {
      if (all) break;
      // A block takes the run about half a millisecond on the paper example.
      std::this_thread::sleep_for(std::chrono::microseconds(200));
      continue;
    }
    const int blocks = (whole - next + kTraceBlockRows - 1) / kTraceBlockRows;
    const int n = std::min(all ? static_cast<int>(batch.size()) : 1, blocks);
    std::vector<std::exception_ptr> failed(static_cast<size_t>(n));
    pool.Run(n, [&](int task, int /*worker*/) {
      try {
        std::string& out = batch[static_cast<size_t>(task)];
        out.clear();
        const int begin = next + task * kTraceBlockRows;
        FormatRows(trace, begin, std::min(whole, begin + kTraceBlockRows), &out);
      } catch (...) {  // (out of memory) rethrown below: the temporary is removed
        failed[static_cast<size_t>(task)] = std::current_exception();
      }
    });
    for (int task = 0; task < n; ++task) {
      if (failed[static_cast<size_t>(task)])
        std::rethrow_exception(failed[static_cast<size_t>(task)]);
      writer.Append(batch[static_cast<size_t>(task)]);
    }
    next = std::min(whole, next + n * kTraceBlockRows);
  }
  writer.Commit();
}

// The writer's threads: the cores up to kTraceWriterThreads, and no more than there are blocks.
int WriterThreads(int rows) {
  const int blocks = (rows + kTraceBlockRows - 1) / kTraceBlockRows;
  return std::clamp(std::min(ResolveThreads(0), kTraceWriterThreads), 1, std::max(1, blocks));
}

}  // namespace

void WriteTraceCsv(const std::filesystem::path& path, const Trace& trace) {
  WriteBlocks(path, trace, WriterThreads(trace.rows()),
              [&] { return std::pair<int, bool>(trace.rows(), true); });
}

void WriteTraceCsv(const std::filesystem::path& path, const Trace& trace,
                   const TraceProgress& progress) {
  WriteBlocks(path, trace, WriterThreads(trace.capacity()), [&] {
    const bool done = progress.done.load(std::memory_order_acquire);
    return std::pair<int, bool>(progress.rows.load(std::memory_order_acquire), done);
  });
}

std::string ManeuverLogCsv(const Maneuver& m, const Trace& trace) {
  const Scenario& sc = m.scenario;
  const double T = sc.timing.controller_period_s;
  const int every = std::max(1, static_cast<int>(std::lround(1.0 / (m.log_rate_hz * T))));
  std::string out;
  out += "# bstune " + std::string(kVersion) + " log\n";
  out += "# maneuver: " + sc.name + "\n";
  out += "# vehicle: " + m.vehicle_name + "\n";
  out += "# speed_kmh: " + FormatNumber(m.speed_kmh, "%.6g") +
         "\n# seed: " + std::to_string(sc.sensors.seed) +
         "\n# log_rate_hz: " + FormatNumber(m.log_rate_hz, "%.6g") + "\n";
  out += "# e1..e4 are what the controller measures (camera + inertial sensors, see README);\n";
  out += "# e*_true are the truth plant's lane coordinates.\n";
  struct Col {
    const char* name;
    const char* source;
  };
  const Col cols[] = {{"t", "t"},
                      {"vx", "vx_meas"},
                      {"delta", "delta_meas"},
                      {"psi_dot_des", "psi_dot_des_meas"},
                      {"F_bs", "u"},
                      {"e1", "x1_meas"},
                      {"e2", "x2_meas"},
                      {"e3", "x3_meas"},
                      {"e4", "x4_meas"},
                      {"e1_true", "x1"},
                      {"e2_true", "x2"},
                      {"e3_true", "x3"},
                      {"e4_true", "x4"},
                      {"yaw_rate", "yaw_rate_meas"},
                      {"ay", "ay_meas"},
                      {"c0", "c0"},
                      {"c1", "c1"},
                      {"c2", "c2"},
                      {"c3", "c3"},
                      {"steering_wheel", "steering_wheel"}};  // the wheel's angle (below)
  std::vector<int> index;
  for (const Col& c : cols) {
    if (&c != &cols[0]) out += ',';
    out += c.name;
    index.push_back(trace.Column(c.source));
  }
  const auto* vehicle = dynamic_cast<const VehicleTruthPlant*>(sc.plant.get());
  const bool has_bank = vehicle && !vehicle->road().bank.empty();
  // The trace's steering_wheel is the driver's input; the log's is the wheel's angle, with the
  // driver's lane holding on the truth's e_y (x1) and e_ψ (x3), as a wheel-angle sensor reads it.
  const size_t wheel = index.size() - 1;
  const int ey = trace.Column("x1"), epsi = trace.Column("x3");
  if (has_bank) out += ",bank";
  out += '\n';
  for (int k = 0; k < trace.rows(); k += every) {
    bool skip = false;
    for (size_t i = 0; i < index.size(); ++i) {
      if (!std::isfinite(trace(k, index[i]))) skip = true;  // before the first camera frame
    }
    if (skip) continue;
    for (size_t i = 0; i < index.size(); ++i) {
      if (i) out += ',';
      const double v = trace(k, index[i]);
      out += CsvNumber(
          i == wheel && vehicle ? vehicle->SteeringWheelAngle(v, trace(k, ey), trace(k, epsi)) : v);
    }
    if (has_bank) out += "," + CsvNumber(vehicle->road().bank.Value(trace(k, 0)));
    out += '\n';
  }
  return out;
}

namespace {
using io::JsonNumber;
}  // namespace

io::Json io::SubstepsChoiceJson(const SubstepsChoice& c) {
  return {{"substeps", c.substeps},
          {"tolerance", c.tolerance},
          {"held", c.held},
          {"max_relative_difference", io::JsonNumber(c.difference)},
          {"metric", c.metric},
          {"where", c.where},
          {"candidates", c.candidates},
          {"plant_steps", c.plant_steps},
          {"stopped_by_limit", c.stopped_by_limit}};
}

std::string SummaryJson(const Simulator& sim, const RunResult& result, uint64_t seed,
                        const SubstepsChoice* substeps) {
  const Scenario& sc = sim.scenario();
  using nlohmann::json;
  json j;
  j["bstune_version"] = kVersion;
  j["scenario"] = sc.name;
  if (!sc.description.empty()) j["description"] = sc.description;
  j["status"] = ToString(result.status);
  if (result.status != RunStatus::kCompleted) j["reason"] = result.reason;
  if (!result.plant_failure.empty()) j["plant_failure"] = result.plant_failure;
  j["t_end_s"] = result.t_end;
  j["samples"] = result.samples;
  j["seed"] = seed;
  j["mode"] = sc.timing.mode == SimulationMode::kSampled ? "sampled" : "continuous";
  j["controller_period_s"] = sc.timing.controller_period_s;
  if (sc.timing.mode == SimulationMode::kContinuous && sc.timing.adaptive()) {
    j["integrator"] = {{"type", ToString(sc.timing.integrator)},
                       {"rtol", sc.timing.rtol},
                       {"atol", sc.timing.atol}};
  } else {
    j["plant_substeps"] = sc.timing.plant_substeps;
    if (substeps) j["plant_substeps_auto"] = io::SubstepsChoiceJson(*substeps);
  }
  if (sc.timing.mode == SimulationMode::kContinuous) {
    j["rhs_evaluations"] = result.rhs_evaluations;
  }
  j["plant"] = sc.plant->Describe();
  j["model"] = sc.model->Describe();
  j["gains"] = json::parse(GainsToJson(sc.controller.gains));
  const HurwitzResult a2 = sc.model->Assumption2();
  j["assumption2"] = {{"hurwitz", a2.hurwitz}, {"margin", JsonNumber(a2.margin)}};
  const Metrics& m = result.metrics;
  j["metrics"] = {
      {"window_start_s", sc.metrics.window_start_s},
      {"window_end_s", JsonNumber(sc.metrics.window_end_s)},
      {"samples_in_window", m.samples},
      {"e1_max_abs", JsonNumber(m.e1_max_abs)},
      {"e1_rms", JsonNumber(m.e1_rms)},
      {"u_integral_sq", JsonNumber(m.u_integral_sq)},
      {"u_rms", JsonNumber(m.u_rms)},
      {"u_max_abs", JsonNumber(m.u_max_abs)},
      {"u_total_variation", JsonNumber(m.u_total_variation)},
      {"u_saturated_fraction", JsonNumber(m.u_saturated_fraction)},
      {"x3_max_abs", JsonNumber(m.x3_max_abs)},
      {"x4_rms", JsonNumber(m.x4_rms)},
      {"offset_limit", sc.metrics.offset_limit},
      {"time_beyond_offset_s", JsonNumber(m.time_beyond_offset_s)},
      {"speed_lost", JsonNumber(m.speed_lost)},
      {"z2_after_s", sc.metrics.z2_after_s},
      {"z2_max_abs_after", JsonNumber(m.z2_max_abs_after)},
      {"d1_error_max_abs", JsonNumber(m.d1_error_max_abs)},
      {"d1_error_rms", JsonNumber(m.d1_error_rms)},
      {"d2_error_max_abs", JsonNumber(m.d2_error_max_abs)},
      {"d2_error_rms", JsonNumber(m.d2_error_rms)},
      {"noise_amplification", JsonNumber(m.noise_amplification)},
      {"noise_rms", JsonNumber(m.noise_rms)},
      {"du_rms", JsonNumber(m.du_rms)},
  };
  return j.dump(2) + "\n";
}

}  // namespace bstune

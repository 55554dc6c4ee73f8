#include "bstune/app/simulate_job.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <system_error>
#include <thread>

#include "bstune/io/atomic_file.h"
#include "bstune/io/plot.h"
#include "bstune/io/scenario_io.h"
#include "bstune/io/trace_io.h"
#include "bstune/sim/parallel.h"
#include "bstune/sim/substeps.h"
#include "bstune/vehicle/truth_plant.h"

namespace bstune {

namespace {

// A signal named like another column of trace.csv (t, e1, x1, a sensor's column) would give the
// trace two columns of one name: refused before the run.
void CheckSignalNames(const Scenario& scenario, const std::vector<std::string>& columns) {
  for (size_t i = 0; i < scenario.w_names.size(); ++i) {
    const std::string& name = scenario.w_names[i];
    if (std::count(columns.begin(), columns.end(), name) > 1) {
      throw ConfigError("", "w[" + std::to_string(i) + "].name",
                        "\"" + name + "\" is already a column of trace.csv; name it otherwise");
    }
  }
}

}  // namespace

SimulateSummary RunSimulate(const SimulateOptions& o) {
  Scenario scenario = o.scenario_text.empty() ? LoadScenario(o.scenario)
                                              : ParseScenario(o.scenario_text, o.scenario);
  if (!o.gains.empty()) ApplyGainsFile(o.gains, &scenario);
  if (o.seed != 0) scenario.sensors.seed = o.seed;
  if (o.mode) scenario.timing.mode = *o.mode;
  std::unique_ptr<Simulator> sim;
  std::optional<SubstepsChoice> substeps;
  try {
    if (scenario.timing.auto_substeps) {
      substeps = ChooseSubsteps(scenario, scenario.name, o.no_limit ? HUGE_VAL : kMaxPlantSteps);
      scenario = WithSubsteps(std::move(scenario), substeps->substeps);
    }
    sim = std::make_unique<Simulator>(scenario);
    CheckSignalNames(scenario, sim->TraceColumns());
    if (!o.no_limit) CheckPlantSteps(sim->plant_steps(), "timing");
  } catch (const ConfigError& e) {
    throw e.In(o.gains.empty() ? o.scenario : o.gains + " / " + o.scenario);
  }
  if (!o.out.empty() && !o.trace_csv && !o.trace_hdf5)
    throw ConfigError("", "trace", "write trace.csv, trace.h5 or both");
  if (o.trace_hdf5 && !TraceHdf5Available()) {
    throw ConfigError("", "trace",
                      "trace.h5: this bstune was built without HDF5 (apt-get install "
                      "libhdf5-dev, then configure and build again)");
  }
  // Every output location, before the run.
  const std::filesystem::path& out = o.out;
  const bool write = !out.empty();
  if (write) CheckOutputDirectory(out);
  for (const char* f :
       {"trace.csv", "summary.json", "trace_no_dbc.csv", "trace.h5", "trace_no_dbc.h5",
        "fig1_disturbances.png", "fig2_s1_s2.png", "fig3_tracking.png", "fig4_states.png",
        "fig5_input.png", "fig7_steering.png", "fig8_offset_and_input.png",
        "fig9_disturbances.png"}) {
    if (write) CheckOutputFile(out / f);
  }
  SimulateSummary s;
  s.substeps = substeps;
  if (substeps && !substeps->held) s.warnings.push_back(SubstepsWarning(*substeps));
  s.scenario = scenario.name;
  s.mode = scenario.timing.mode;
  s.z2_after_s = scenario.metrics.z2_after_s;
  const ControllerSpec& spec = scenario.controller;
  s.controller = !scenario.HasController() ? std::string("no controller")
                 : IsBackstepping(spec.kind)
                     ? spec.Name() + ", s2d source " + ToString(spec.gains.s2d.kind)
                     : spec.Name();
  Simulator::Workspace ws = sim->MakeWorkspace();
  TraceProgress progress;
  // The record beside the integration takes a core of its own; so does the CSV writer, which
  // works beside the run (on 2 cores the three together are no faster than two).
  const bool record_beside = ResolveThreads(o.threads) >= (o.trace_csv ? 3 : 2);
  auto run = [&] {
    const auto start = std::chrono::steady_clock::now();
    s.result = sim->Evaluate(&ws, /*record_trace=*/!o.out.empty() || o.trace_csv, 0, nullptr, {},
                             nullptr, o.trace_csv ? &progress : nullptr,
                             /*record_beside=*/record_beside);
    s.run_time_in_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  if (!write) {
    run();
  } else if (o.trace_csv) {
    // The run on a thread of its own while this one writes trace.csv from the rows it has
    // recorded (the same bytes as after it); a failed write waits for the run to end.
    std::optional<std::jthread> runner;
    try {
      runner.emplace(run);
    } catch (const std::system_error&) {  // no thread to be had: the run first
      run();
    }
    WriteTraceCsv(out / "trace.csv", ws.trace, progress);
  } else {
    run();
  }

  // On the vehicle, the same run without DBC (the paper's case 2) for Fig. 8.
  const bool vehicle = dynamic_cast<const VehicleTruthPlant*>(scenario.plant.get()) != nullptr;
  TraceHdf5Info h5;
  h5.scenario = scenario.name;
  // The lateral error model (83) (its speed is known) or the vehicle: SI units by column.
  h5.units = vehicle || std::isfinite(scenario.model_speed_mps) ? TraceUnits::kLateral
                                                                : TraceUnits::kModel;
  auto write_trace = [&](const std::string& stem, const Trace& trace, bool csv_written = false) {
    if (o.trace_csv) {
      if (!csv_written) WriteTraceCsv(out / (stem + ".csv"), trace);
      s.files.push_back((out / (stem + ".csv")).string());
    }
    if (o.trace_hdf5) {
      WriteTraceHdf5(out / (stem + ".h5"), trace, h5);
      s.files.push_back((out / (stem + ".h5")).string());
    }
  };
  s.summary_json =
      SummaryJson(*sim, s.result, scenario.sensors.seed, substeps ? &*substeps : nullptr);
  if (!write) {
    s.trace = std::move(ws.trace);
    return s;
  }
  write_trace("trace", ws.trace, /*csv_written=*/true);
  WriteFileAtomic(out / "summary.json", s.summary_json);
  s.files.push_back((out / "summary.json").string());
  bool twin = false;
  if (vehicle && scenario.HasController()) {
    Scenario open_loop = scenario;
    open_loop.controller.kind = ControllerKind::kNone;
    const Simulator twin_sim(open_loop);
    Simulator::Workspace twin_ws = twin_sim.MakeWorkspace();
    twin_sim.Run(&twin_ws, RunOptions{});
    write_trace("trace_no_dbc", twin_ws.trace);
    twin = true;
  }
  if (o.plots && !o.trace_csv) {
    s.warnings.push_back(
        "plots skipped: the figures read trace.csv (--trace csv,hdf5 writes both)");
  } else if (o.plots) {
    try {
      const std::vector<std::string> plots =
          vehicle ? PlotVehicleFigures(out, ws.trace, twin, scenario.name)
                  : PlotPaperFigures(out, ws.trace, scenario.model->n(), scenario.model->r(),
                                     scenario.name);
      for (const std::string& p : plots) s.files.push_back((out / p).string());
    } catch (const std::exception& e) {
      s.warnings.push_back(std::string("plots skipped: ") + e.what());
    }
  }
  s.trace = std::move(ws.trace);
  return s;
}

}  // namespace bstune

// Speed of the simulator, the tuner's cost evaluator. Inputs are built outside the timed loops.
//   BM_Rk4PlantStep        one RK4 step of the paper plant (81) with its disturbances (4 RHS)
//   BM_ControllerStep      one controller sample (DOB update, eq. (45), ṡ₂d source)
//   BM_PaperExampleRun     a whole 20 s paper-example run, trace off (a cost evaluation)
//   BM_PaperExampleRunWithTrace  the same, recording the trace
//   BM_PaperExampleContinuous  the paper example in continuous time (RK4, Dormand–Prince, Radau
//                          IIA), as scripts/scipy_compare.py runs it against SciPy's solve_ivp;
//                          *_recorded_beside: the record on a second thread (wall time)
//   BM_LateralKalmanBuild  building the Kalman filter: its speed grid built / shared
//   BM_LaneKeepingKalmanAndControllerStep  one lane-keeping sample with the Kalman estimator:
//                          the filter (prediction, gyro, accelerometer, a frame every 50th
//                          sample 50 samples late) and the proposed controller on its estimate
//                          (with its model fixed, or following the filter's speed)
#include <benchmark/benchmark.h>

#include <cstdio>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "bstune/app/simulate_job.h"
#include "bstune/control/backstepping_controller.h"
#include "bstune/control/lateral_kalman.h"
#include "bstune/io/atomic_file.h"
#include "bstune/io/scenario_io.h"
#include "bstune/io/vehicle_io.h"
#include "bstune/sim/simulator.h"
#include "bstune/vehicle/sensors.h"
#include "bstune/vehicle/truth_plant.h"
#include "bstune/vehicle/vehicle.h"

namespace {

using namespace bstune;

Scenario Load(const std::string& name) {
  return LoadScenario(std::string(BSTUNE_SOURCE_DIR) + "/tuning/" + name);
}

void BM_Rk4PlantStep(benchmark::State& state) {
  // One classical RK4 step of the simulator's (inlined) plant integrator: 4 RHS evaluations.
  const Scenario sc = Load("paper_example.json");
  const Plant& plant = *sc.plant;
  Rk4Scratch scratch;
  scratch.Resize(4, 0);
  double x[4] = {0.1, 0.2, 0.3, 0.4};
  Rk4Segment seg;
  seg.h = 1e-4;
  seg.steps = 1;
  seg.input.u_target = 1.0;
  for (auto _ : state) {
    plant.Integrate(seg, x, &scratch);
    seg.t0 += seg.h;
    if (seg.t0 > 20) {  // keep the state in the paper's range
      seg.t0 = 0;
      x[0] = 0.1;
    }
    benchmark::DoNotOptimize(x);
  }
  state.counters["rhs/s"] =
      benchmark::Counter(4.0 * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Rk4PlantStep);

void BM_ControllerStep(benchmark::State& state, const char* name) {
  const Scenario sc = Load(name);
  ControllerOptions co;
  co.model_family = sc.model_family.get();
  const BacksteppingController c(*sc.model, sc.controller.gains, co);
  BacksteppingController::State st;
  c.Reset(&st);
  BacksteppingController::Output out;
  double x[4] = {0.01, 0.02, 0.0, 0.0};
  double y[4];
  double t = 0.0;
  for (auto _ : state) {
    sc.reference.Evaluate(t, 3, y);
    c.Step({t, x, nullptr, nullptr, y}, &st, &out);
    x[0] = 0.01 * std::sin(t);
    t += 1e-3;
    benchmark::DoNotOptimize(out);
  }
}
BENCHMARK_CAPTURE(BM_ControllerStep, model, "paper_example.json");
BENCHMARK_CAPTURE(BM_ControllerStep, difference, "paper_example_difference.json");
BENCHMARK_CAPTURE(BM_ControllerStep, levant, "paper_example_levant_ks30.json");

void BM_LaneKeepingKalmanAndControllerStep(benchmark::State& state, bool with_controller,
                                           bool follow_speed = false) {
  const std::string path = std::string(BSTUNE_SOURCE_DIR) + "/tuning/lane_keeping_80kph.json";
  nlohmann::json j = nlohmann::json::parse(ReadFile(path));
  j["model"]["follow_speed"] = follow_speed;
  const Scenario sc = ParseScenario(j.dump(), path);
  const VehicleParams v =
      LoadVehicle(std::string(BSTUNE_SOURCE_DIR) + "/tuning/vehicles/c_class_sedan.json");
  LateralKalmanConfig kc;
  kc.model = LateralErrorCoefficients(v, 80 / 3.6);
  kc.brake_lag_s = v.brake_lag_s;
  kc.speed_min = 6.0;
  kc.speed_max = 30.0;
  const LateralKalman kf(kc);
  LateralKalman::State ks;
  kf.Reset(&ks);
  ControllerOptions co;
  co.model_family = sc.model_family.get();
  const BacksteppingController c(*sc.model, sc.controller.gains, co);
  BacksteppingController::State st;
  c.Reset(&st);
  BacksteppingController::Output out;
  LateralKalman::Estimate est;
  const double y[4] = {0, 0, 0, 0};
  long k = 0;
  double u = 0.0;
  for (auto _ : state) {
    const double t = k * 1e-3;
    LateralKalman::Sample in;
    in.speed = 22.2 - 1e-4 * (k % 1000);  // the speed moves: the grid is interpolated
    in.delta = 0.001 * std::sin(t);
    in.psi_dot_des = 0.01;
    in.yaw_rate = 0.01 + 1e-3 * std::sin(3 * t);
    in.ay = 0.2 * std::sin(t);
    in.force_cmd_prev = u;
    in.capture = k % 50 == 0;
    in.deliver = k >= 50 && k % 50 == 0;
    in.frame_valid = in.deliver;
    in.e1_frame = 0.01 * std::sin(t);
    in.e3_frame = 0.001;
    kf.Step(in, &ks, &est);
    if (with_controller) {
      const double w[2] = {est.delta, in.psi_dot_des};
      const double w_dot[2] = {est.delta_dot, est.psi_ddot_des};
      c.Step({t, est.x.data(), w, w_dot, y, ks.speed}, &st, &out);
      u = out.u;
    }
    ++k;
    benchmark::DoNotOptimize(est);
    benchmark::DoNotOptimize(out);
  }
}

void BM_LateralKalmanBuild(benchmark::State& state) {
  // Building the Kalman filter: its discrete model and process noise on the speed grid
  // (2 to 70 m/s by 0.25: 273 speeds, two matrix exponentials each), as each bench run's
  // simulator does.
  const VehicleParams v =
      LoadVehicle(std::string(BSTUNE_SOURCE_DIR) + "/tuning/vehicles/c_class_sedan.json");
  LateralKalmanConfig kc;
  kc.model = LateralErrorCoefficients(v, 80 / 3.6);
  kc.brake_lag_s = v.brake_lag_s;
  // `shared`: another filter of the same grid is alive, so the grid is shared, not built.
  std::optional<LateralKalman> alive;
  if (state.range(0)) alive.emplace(kc, &SharedKalmanGrids());
  for (auto _ : state) {
    const LateralKalman kf(kc, &SharedKalmanGrids());
    benchmark::DoNotOptimize(&kf);
  }
  state.SetLabel(state.range(0) ? "grid shared" : "grid built");
}
BENCHMARK(BM_LateralKalmanBuild)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_LaneKeepingKalmanAndControllerStep, filter, false);
BENCHMARK_CAPTURE(BM_LaneKeepingKalmanAndControllerStep, filter_and_controller, true);
BENCHMARK_CAPTURE(BM_LaneKeepingKalmanAndControllerStep, filter_and_controller_following_speed,
                  true, true);

void BM_PaperExampleRun(benchmark::State& state, const char* name, bool trace) {
  const Simulator sim(Load(name));
  Simulator::Workspace ws = sim.MakeWorkspace();
  RunOptions o;
  o.record_trace = trace;
  for (auto _ : state) {
    const RunResult r = sim.Run(&ws, o);
    benchmark::DoNotOptimize(r.metrics.e1_rms);
  }
  state.SetLabel("20 s, 1 kHz controller, 10 RK4 sub-steps");
  state.counters["runs/s"] = benchmark::Counter(state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK_CAPTURE(BM_PaperExampleRun, model, "paper_example.json", false)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PaperExampleRun, difference, "paper_example_difference.json", false)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PaperExampleRun, model_with_trace, "paper_example.json", true)
    ->Unit(benchmark::kMillisecond);

void BM_PaperExampleContinuous(benchmark::State& state, ContinuousIntegrator integrator, double tol,
                               bool trace, double period = 1e-3, bool beside = false) {
  // The paper example as a continuous-time closed loop (timing.mode "continuous"), as
  // scripts/scipy_compare.py runs it against SciPy: RK4 at 1 ms, the Dormand–Prince pair or the
  // Radau IIA method at rtol = atol = tol; 20 001 samples recorded.
  Scenario sc = Load("paper_example.json");
  sc.timing.mode = SimulationMode::kContinuous;
  sc.timing.plant_substeps = 1;
  sc.timing.integrator = integrator;
  sc.timing.rtol = sc.timing.atol = tol;
  sc.timing.controller_period_s = period;
  const Simulator sim(sc);
  Simulator::Workspace ws = sim.MakeWorkspace();
  RunOptions o;
  o.record_trace = trace;
  o.record_beside = beside;
  double rhs = 0.0;
  for (auto _ : state) {
    const RunResult r = sim.Run(&ws, o);
    rhs = static_cast<double>(r.rhs_evaluations);
    benchmark::DoNotOptimize(r.metrics.e1_rms);
  }
  char label[64];
  std::snprintf(label, sizeof label, "rtol = atol = %g, %d samples", tol, sim.num_samples());
  state.SetLabel(integrator == ContinuousIntegrator::kRk4 ? "1 ms steps" : label);
  state.counters["rhs"] = rhs;
  state.counters["ns/rhs"] =
      benchmark::Counter(rhs * static_cast<double>(state.iterations()),
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK_CAPTURE(BM_PaperExampleContinuous, rk4, ContinuousIntegrator::kRk4, 0.0, false)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PaperExampleContinuous, dopri5, ContinuousIntegrator::kDopri5, 1e-6, true)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PaperExampleContinuous, radau5, ContinuousIntegrator::kRadau5, 2e-6, true)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PaperExampleContinuous, radau5_sampled_at_50Hz, ContinuousIntegrator::kRadau5,
                  2e-6, true, 0.02)
    ->Unit(benchmark::kMillisecond);
// The record on a second thread beside the integration (RunOptions::record_beside): wall time.
BENCHMARK_CAPTURE(BM_PaperExampleContinuous, dopri5_recorded_beside, ContinuousIntegrator::kDopri5,
                  1e-6, true, 1e-3, true)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_PaperExampleContinuous, radau5_recorded_beside, ContinuousIntegrator::kRadau5,
                  2e-6, true, 1e-3, true)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

void BM_PaperExampleNoiseEvaluation(benchmark::State& state) {
  // Clean + noisy run (noise amplification with common random numbers).
  const Simulator sim(Load("paper_example_noise.json"));
  Simulator::Workspace ws = sim.MakeWorkspace();
  for (auto _ : state) {
    const RunResult r = sim.Evaluate(&ws, false);
    benchmark::DoNotOptimize(r.metrics.noise_amplification);
  }
}
BENCHMARK(BM_PaperExampleNoiseEvaluation)->Unit(benchmark::kMillisecond);

void BM_RunSimulateInMemory(benchmark::State& state) {
  // What bstune.simulate (Python) calls: the app layer's RunSimulate with nothing written, the
  // trace returned (benchmarks/python_simulate.py times the Python call beside it).
  SimulateOptions o;
  o.scenario = std::string(BSTUNE_SOURCE_DIR) + "/tuning/paper_example.json";
  o.plots = false;
  o.threads = 1;
  for (auto _ : state) {
    const SimulateSummary s = RunSimulate(o);
    benchmark::DoNotOptimize(s.trace.rows());
  }
}
BENCHMARK(BM_RunSimulateInMemory)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_VehicleTruthPlantRk4Step(benchmark::State& state) {
  // The nonlinear double-track vehicle (20 states, 4 magic-formula tyres with combined slip):
  // one controller period of 10 RK4 steps at 0.1 ms per iteration, cornering and braking.
  const VehicleParams v =
      LoadVehicle(std::string(BSTUNE_SOURCE_DIR) + "/tuning/vehicles/c_class_sedan.json");
  RoadConfig road;
  road.curvature = TimeSignal::Constant(1.0 / 800.0);
  const VehicleTruthPlant plant(v, road);
  double x[VehicleTruthPlant::kNumStates];
  plant.InitialState(80 / 3.6, x);
  Rk4Scratch scratch;
  scratch.Resize(VehicleTruthPlant::kNumStates, 1);
  const std::vector<TimeSignal> w = {TimeSignal::Constant(0.1)};
  Rk4Segment seg;
  seg.h = 1e-4;
  seg.steps = 10;
  seg.w = &w;
  seg.input.u_target = 300.0;
  for (auto _ : state) {
    plant.Integrate(seg, x, &scratch);
    seg.t0 += 1e-3;
    if (seg.t0 > 20) {
      seg.t0 = 0;
      plant.InitialState(80 / 3.6, x);
    }
    benchmark::DoNotOptimize(x);
  }
  state.counters["rk4_steps/s"] =
      benchmark::Counter(10.0 * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_VehicleTruthPlantRk4Step);

}  // namespace

BENCHMARK_MAIN();

#include "bstune/sim/simulator.h"
#include "bstune/control/backstepping_controller.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <thread>

#include "bstune/io/trace_io.h"
#include "bstune/sim/rng.h"
#include "bstune/sim/substeps.h"
#include "sim/integrators/radau5_tableau.h"

#include "../src/sim/record_beside.h"
#include "test_support.h"

#if BSTUNE_HAVE_HDF5
#include <hdf5.h>
#endif

namespace bstune {
namespace {

using namespace bstune::testing;

TEST(Trace, HasTheDesignColumnsInOrder) {
  const Simulator sim(Shipped("paper_example.json"));
  const std::vector<std::string> design = {"t",  "x1", "x2",  "x3",     "x4", "y_d",
                                           "e1", "u",  "d1",  "d1_hat", "d2", "d2_hat",
                                           "s1", "s2", "s2d", "z2"};
  const auto columns = sim.TraceColumns();
  ASSERT_GE(columns.size(), design.size());
  for (size_t i = 0; i < design.size(); ++i) EXPECT_EQ(columns[i], design[i]);
  // Noise adds the measured states.
  const Simulator noisy(Shipped("paper_example_noise.json"));
  const auto nc = noisy.TraceColumns();
  EXPECT_NE(std::find(nc.begin(), nc.end(), "x4_meas"), nc.end());
}

// trace.csv is formatted in blocks on several threads: the same bytes as one thread (the paper
// example's 20 001 rows are 79 blocks, several batches), each value read back exactly.
TEST(Trace, TheCsvWrittenInBlocksIsTheCsvOfOneThread) {
  const SimRun run = Simulate(Shipped("paper_example_noise.json"));
  const std::filesystem::path dir = TempDir("trace_blocks");
  WriteTraceCsv(dir / "trace.csv", run.trace());
  std::ifstream in(dir / "trace.csv", std::ios::binary);
  const std::string written((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string serial = TraceToCsv(run.trace());
  ASSERT_EQ(written.size(), serial.size());
  EXPECT_TRUE(written == serial);
  ASSERT_GT(run.trace().rows(), 20000);
  // The last row's values round-trip.
  const size_t last = serial.rfind('\n', serial.size() - 2) + 1;
  std::stringstream row(serial.substr(last));
  std::string cell;
  for (int c = 0; std::getline(row, cell, ','); ++c) {
    EXPECT_EQ(std::stod(cell), run.trace()(run.trace().rows() - 1, c)) << c;
  }
}

// trace.csv written while the run records it (simulate): the same bytes as written after. The
// run on a thread publishing its rows (RunOptions::trace_progress, the noisy scenario: a clean
// run first, then the traced one), and a slow writer of rows published in uneven steps.
TEST(Trace, TheCsvWrittenWhileTheRunGoesIsTheCsvWrittenAfter) {
  const Scenario scenario = Shipped("paper_example_noise.json");
  const Simulator sim(scenario);
  Simulator::Workspace ws = sim.MakeWorkspace();
  const std::filesystem::path dir = TempDir("trace_progress");
  TraceProgress progress;
  RunResult result;
  {
    std::jthread runner(
        [&] { result = sim.Evaluate(&ws, true, 0, nullptr, {}, nullptr, &progress); });
    WriteTraceCsv(dir / "trace.csv", ws.trace, progress);
  }
  EXPECT_TRUE(progress.done);
  EXPECT_EQ(progress.rows, ws.trace.rows());
  EXPECT_EQ(result.samples, ws.trace.rows());
  std::ifstream in(dir / "trace.csv", std::ios::binary);
  const std::string written((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_TRUE(written == TraceToCsv(ws.trace));
  ASSERT_GT(ws.trace.rows(), 20000);

  // Rows published 1, 300, 555, … at a time, with pauses, then done.
  Trace copy = ws.trace;
  TraceProgress slow;
  {
    std::jthread publisher([&] {
      for (int r = 0; r < copy.rows(); r += 1 + (r * 37) % 700) {
        slow.rows.store(r, std::memory_order_release);
        std::this_thread::sleep_for(std::chrono::microseconds(50));
      }
      slow.rows.store(copy.rows(), std::memory_order_release);
      slow.done.store(true, std::memory_order_release);
    });
    WriteTraceCsv(dir / "slow.csv", copy, slow);
  }
  std::ifstream in2(dir / "slow.csv", std::ios::binary);
  const std::string slow_written((std::istreambuf_iterator<char>(in2)),
                                 std::istreambuf_iterator<char>());
  EXPECT_TRUE(slow_written == written);
  // A run without a trace publishes none, and is done.
  TraceProgress none;
  RunOptions o;
  o.record_trace = false;
  o.trace_progress = &none;
  sim.Run(&ws, o);
  EXPECT_TRUE(none.done);
  EXPECT_EQ(none.rows, 0);
}

// trace.h5, read back through HDF5's own API: a dataset per column named as in the CSV (a name
// with '/' escaped), every value the trace's bit for bit, NaN included, the units by column, the
// columns' order in an attribute; a failed write leaves what stood there; and without HDF5 in
// the build, a clear refusal naming the file.
TEST(Trace, TheHdf5TraceHoldsEveryColumnBitForBitWithItsUnits) {
  EXPECT_EQ(Hdf5DatasetName("e1"), "e1");
  EXPECT_EQ(Hdf5DatasetName("a/b%c"), "a%2Fb%25c");
  EXPECT_EQ(Hdf5DatasetName("."), "%2E");
  EXPECT_EQ(TraceColumnUnit("t", TraceUnits::kModel), "s");
  EXPECT_EQ(TraceColumnUnit("x1", TraceUnits::kModel), "");
  EXPECT_EQ(TraceColumnUnit("x2_meas", TraceUnits::kLateral), "m/s");
  EXPECT_EQ(TraceColumnUnit("u", TraceUnits::kLateral), "N");
  EXPECT_EQ(TraceColumnUnit("Tb_rr", TraceUnits::kLateral), "N m");
  EXPECT_EQ(TraceColumnUnit("phi1", TraceUnits::kLateral), "");
  Trace trace;
  trace.Reset({"t", "x1", "u", "odd/name", "phi1"}, 4);
  for (int i = 0; i < 3; ++i) {
    double* row = trace.AppendRow();
    row[0] = 0.1 * i;
    row[1] = std::nextafter(1.0, 2.0) * (i + 1);
    row[2] = i == 1 ? std::nan("") : -3e300 * i;
    row[3] = 1e-310 * i;  // subnormal
    row[4] = -0.0;
  }
  const std::filesystem::path dir = TempDir("trace_h5");
  if (!TraceHdf5Available()) {
    try {
      WriteTraceHdf5(dir / "trace.h5", trace, {});
      FAIL() << "wrote HDF5 without it";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("trace.h5: this bstune was built without HDF5"),
                std::string::npos);
    }
    EXPECT_FALSE(std::filesystem::exists(dir / "trace.h5"));
    return;
  }
#if BSTUNE_HAVE_HDF5
  WriteTraceHdf5(dir / "trace.h5", trace, {"my scenario", TraceUnits::kLateral});
  const hid_t file = H5Fopen((dir / "trace.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  auto string_attribute = [](hid_t object, const char* name) {
    const hid_t attr = H5Aopen(object, name, H5P_DEFAULT);
    EXPECT_GE(attr, 0) << name;
    const hid_t type = H5Aget_type(attr);
    std::string value(H5Tget_size(type), '\0');
    EXPECT_GE(H5Aread(attr, type, value.data()), 0);
    H5Tclose(type);
    H5Aclose(attr);
    return std::string(value.c_str());
  };
  EXPECT_EQ(string_attribute(file, "scenario"), "my scenario");
  EXPECT_EQ(string_attribute(file, "columns"), "t\nx1\nu\nodd/name\nphi1\n");
  EXPECT_EQ(string_attribute(file, "creator").rfind("bstune ", 0), 0u);
  const char* units[] = {"s", "m", "N", "", ""};
  for (int c = 0; c < trace.cols(); ++c) {
    const std::string& name = trace.columns()[static_cast<size_t>(c)];
    const hid_t set = H5Dopen2(file, Hdf5DatasetName(name).c_str(), H5P_DEFAULT);
    ASSERT_GE(set, 0) << name;
    const hid_t space = H5Dget_space(set);
    hsize_t dims[1] = {0};
    ASSERT_EQ(H5Sget_simple_extent_ndims(space), 1);
    H5Sget_simple_extent_dims(space, dims, nullptr);
    EXPECT_EQ(dims[0], 3u);
    double values[3];
    ASSERT_GE(H5Dread(set, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, values), 0);
    for (int i = 0; i < 3; ++i) {
      const double want = trace(i, c);
      EXPECT_EQ(0, std::memcmp(&values[i], &want, sizeof(double))) << name << " row " << i;
    }
    EXPECT_EQ(string_attribute(set, "units"), units[c]) << name;
    H5Sclose(space);
    H5Dclose(set);
  }
  H5Fclose(file);
  // A write that cannot happen (a directory where the file should be) throws naming the file,
  // and leaves the directory as it was.
  std::filesystem::create_directories(dir / "taken.h5");
  try {
    WriteTraceHdf5(dir / "taken.h5", trace, {});
    FAIL() << "wrote over a directory";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("taken.h5"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(std::filesystem::is_directory(dir / "taken.h5"));
#endif
}

TEST(Trace, OneRowPerControllerSampleAndTrueErrors) {
  const SimRun run = Simulate(Shipped("paper_example.json"));
  EXPECT_EQ(run.trace().rows(), 20001);
  const auto t = run.Col("t"), x1 = run.Col("x1"), yd = run.Col("y_d"), e1 = run.Col("e1");
  EXPECT_DOUBLE_EQ(t.back(), 20.0);
  for (size_t k = 0; k < t.size(); k += 997) {
    EXPECT_DOUBLE_EQ(e1[k], x1[k] - yd[k]);
    EXPECT_NEAR(yd[k], (1 - std::exp(-2 * t[k])) * std::sin(0.2 * t[k]), 1e-15);
  }
}

TEST(Rng, ReplayedNormalsAreTheSeedsAndGoOnAsItWouldPastThem) {
  // Odd and even counts (the generator after them holds a Box–Muller spare, or none), none, and
  // a replay drawn past its end: every draw is Rng(seed)'s, bit for bit.
  for (size_t count : {size_t{0}, size_t{1}, size_t{6}, size_t{7}}) {
    SCOPED_TRACE(count);
    const DrawnNormals drawn(42, count);
    EXPECT_EQ(drawn.seed(), 42u);
    EXPECT_EQ(drawn.size(), count);
    Rng live(42), replayed(7);
    replayed.Replay(drawn);
    for (size_t i = 0; i < 2 * count + 5; ++i) {
      const double a = live.Normal(), b = replayed.Normal();
      EXPECT_EQ(std::memcmp(&a, &b, sizeof a), 0) << i;
    }
    // Seeding ends a replay.
    replayed.Replay(drawn);
    replayed.Seed(3);
    Rng three(3);
    const double c = three.Normal(), d = replayed.Normal();
    EXPECT_EQ(std::memcmp(&c, &d, sizeof c), 0);
  }
  // Another seed's stream is another stream.
  Rng other(43);
  const DrawnNormals drawn(42, 1);
  Rng replayed;
  replayed.Replay(drawn);
  EXPECT_NE(replayed.Normal(), other.Normal());
}

TEST(Determinism, SameSeedSameTraceBitForBit) {
  const Simulator sim(Shipped("paper_example_noise.json"));
  auto a = sim.MakeWorkspace();
  auto b = sim.MakeWorkspace();
  const RunResult ra = sim.Evaluate(&a, true);
  sim.Evaluate(&b, true);                       // a different workspace
  const RunResult rb = sim.Evaluate(&b, true);  // and a reused one
  ASSERT_EQ(a.trace.rows(), b.trace.rows());
  for (int k = 0; k < a.trace.rows(); ++k) {
    for (int c = 0; c < a.trace.cols(); ++c) {
      const double va = a.trace(k, c), vb = b.trace(k, c);
      ASSERT_EQ(std::memcmp(&va, &vb, sizeof va), 0) << "row " << k << " col " << c;
    }
  }
  EXPECT_EQ(
      std::memcmp(&ra.metrics.noise_amplification, &rb.metrics.noise_amplification, sizeof(double)),
      0);
  // Another seed gives another trace.
  auto c = sim.MakeWorkspace();
  sim.Evaluate(&c, true, /*seed=*/7);
  const int x1m = c.trace.Column("x1_meas");
  EXPECT_NE(c.trace(10, x1m), a.trace(10, x1m));
}

TEST(Metrics, OnlineEqualsRecomputedFromTrace) {
  const SimRun run = Simulate(Shipped("paper_example.json"));
  const Scenario& sc = run.sim->scenario();
  const Metrics m = ComputeMetrics(run.trace(), sc.metrics, sc.timing.controller_period_s);
  const Metrics& o = run.result.metrics;
  EXPECT_EQ(m.samples, o.samples);
  EXPECT_DOUBLE_EQ(m.e1_max_abs, o.e1_max_abs);
  EXPECT_DOUBLE_EQ(m.e1_rms, o.e1_rms);
  EXPECT_DOUBLE_EQ(m.u_integral_sq, o.u_integral_sq);
  EXPECT_DOUBLE_EQ(m.u_total_variation, o.u_total_variation);
  EXPECT_DOUBLE_EQ(m.z2_max_abs_after, o.z2_max_abs_after);
  EXPECT_DOUBLE_EQ(m.d2_error_rms, o.d2_error_rms);
  // And against a direct computation.
  const auto e1 = run.Col("e1"), u = run.Col("u");
  double sq = 0, usq = 0, tv = 0;
  for (size_t k = 0; k < e1.size(); ++k) {
    sq += e1[k] * e1[k];
    if (k + 1 < e1.size()) usq += u[k] * u[k] * 1e-3;
    if (k) tv += std::abs(u[k] - u[k - 1]);
  }
  EXPECT_NEAR(o.e1_rms, std::sqrt(sq / e1.size()), 1e-15);
  EXPECT_NEAR(o.u_integral_sq, usq, 1e-9 * usq);
  EXPECT_NEAR(o.u_total_variation, tv, 1e-9 * tv);
}

TEST(Metrics, WindowRestrictsTheSamples) {
  auto j = ShippedJson("paper_example.json");
  j["metrics"] = {{"window_start_s", 5.0}, {"window_end_s", 10.0}};
  const SimRun run = Simulate(FromJson(j));
  EXPECT_EQ(run.result.metrics.samples, 5001);
}

TEST(NoiseAmplification, DefinedWithCommonRandomNumbers) {
  const SimRun noisy = Simulate(Shipped("paper_example_noise.json"));
  const Metrics& m = noisy.result.metrics;
  ASSERT_TRUE(std::isfinite(m.noise_amplification));
  EXPECT_NEAR(m.noise_amplification, m.du_rms / m.noise_rms, 1e-12 * m.noise_amplification);
  // RMS of the injected noise: std (1e-3, 1e-2, 1e-3, 1e-2) → sqrt(mean of squares).
  EXPECT_NEAR(m.noise_rms, std::sqrt((2e-6 + 2e-4) / 4), 0.02 * std::sqrt((2e-6 + 2e-4) / 4));
  // Without noise there is nothing to amplify.
  const SimRun clean = Simulate(Shipped("paper_example.json"));
  EXPECT_TRUE(std::isnan(clean.result.metrics.noise_amplification));
  // The difference source amplifies more than `model` (≈ 1/T, ERRATA).
  auto j = ShippedJson("paper_example_noise.json");
  j["controller"]["gains"]["s2d"] = {{"source", "difference"}};
  const SimRun diff = Simulate(FromJson(j));
  EXPECT_GT(diff.result.metrics.noise_amplification, m.noise_amplification);
}

TEST(Sensors, LatencyDelaysTheMeasurement) {
  // (The paper's gains tolerate less than one period of latency; k_s1 = 30 tolerates 2 ms.)
  auto j = ShippedJson("paper_example_levant_ks30.json");
  j["sensors"] = {{"latency_s", 0.002}};
  const SimRun run = Simulate(FromJson(j));
  ASSERT_EQ(run.result.status, RunStatus::kCompleted);
  const auto x2 = run.Col("x2"), x2m = run.Col("x2_meas");
  for (size_t k = 2; k < x2.size(); k += 1013) EXPECT_DOUBLE_EQ(x2m[k], x2[k - 2]);
  EXPECT_DOUBLE_EQ(x2m[1], x2[0]);  // before the first delayed sample: the initial state
}

TEST(Sensors, SamplePeriodHoldsTheMeasurement) {
  auto j = ShippedJson("paper_example_difference.json");
  j["sensors"] = {{"period_s", 0.002}};
  const SimRun run = Simulate(FromJson(j));
  const auto x1 = run.Col("x1"), x1m = run.Col("x1_meas");
  EXPECT_DOUBLE_EQ(x1m[101], x1[100]);
  EXPECT_DOUBLE_EQ(x1m[100], x1[100]);
}

TEST(Actuator, SaturationAndFirstOrderLag) {
  auto j = ShippedJson("paper_example_difference.json");
  j["actuator"] = {{"u_min", -20.0}, {"u_max", 20.0}, {"lag_s", 0.01}};
  j["timing"]["duration_s"] = 2;
  const SimRun run = Simulate(FromJson(j));
  const auto u = run.Col("u"), ua = run.Col("u_applied");
  for (size_t k = 0; k < u.size(); ++k) {
    ASSERT_LE(std::abs(u[k]), 20.0);
    ASSERT_LE(std::abs(ua[k]), 20.0);
  }
  // u_applied(t_{k+1}) = u_k + (u_applied(t_k) − u_k) e^{−T/τ}.
  const double a = std::exp(-1e-3 / 0.01);
  for (size_t k = 0; k + 1 < u.size(); k += 37) {
    EXPECT_NEAR(ua[k + 1], u[k] + (ua[k] - u[k]) * a, 1e-9 * (1 + std::abs(u[k])));
  }
}

TEST(Actuator, ARateLimitedActuatorNeverExceedsItsRate) {
  // The response to a held command: a ramp at ±R, then the lag's exponential, continuous, its
  // slope never beyond R (and without a lag the ramp to the target).
  // The ramp lasts until the gap is R·lag: (2800 − R·lag)/R s; then the gap R·lag decays.
  const std::pair<double, double> at_400ms[] = {{0.0, 2500.0},
                                                {0.01, 2500.0 - 100.0 * std::exp(-13.0)},
                                                {0.08, 2500.0 - 800 * std::exp(-2.5)}};
  for (const auto& [lag, expected] : at_400ms) {
    HeldInput in;
    in.u_start = -300.0;
    in.u_target = 2500.0;
    in.lag_s = lag;
    in.rate_max = 1e4;
    double prev = in.At(0.0);
    EXPECT_EQ(prev, -300.0);
    for (int i = 1; i <= 4000; ++i) {
      const double tau = i * 1e-4;
      const double v = in.At(tau);
      EXPECT_LE(v - prev, 1e4 * 1e-4 * (1 + 1e-12)) << lag << " " << tau;
      EXPECT_GE(v - prev, -1e-9) << lag << " " << tau;  // monotone towards the target
      prev = v;
    }
    EXPECT_NEAR(in.At(0.4), expected, 1e-9 * 2500.0) << lag;
    EXPECT_NEAR(in.At(0.01), -300.0 + 100.0, 1e-9);  // still on the ramp at 10 ms
  }
  // In the loop, whether the controller knows the limit or not: the plant's input moves at most
  // R·T a period (the vehicle's brakes, a sawing controller).
  for (bool knows : {false, true}) {
    auto j = ShippedJson("lane_keeping_80kph.json");
    j["plant"]["vehicle"] = Source("tuning/vehicles/c_class_sedan.json");
    j["model"]["vehicle"] = Source("tuning/vehicles/c_class_sedan.json");
    j["sensors"] = {{"type", "vehicle"}, {"noise", true}};
    j["actuator"]["rate_max"] = 20000.0;
    j["actuator"]["controller_knows_limits"] = knows;
    j["timing"]["duration_s"] = 8.0;
    const SimRun run = Simulate(FromJson(j));
    ASSERT_EQ(run.result.status, RunStatus::kCompleted);
    const auto ua = run.Col("u_applied"), u = run.Col("u");
    double steepest = 0.0, command = 0.0;
    for (size_t k = 1; k < ua.size(); ++k) {
      steepest = std::max(steepest, std::abs(ua[k] - ua[k - 1]) / 1e-3);
      if (u[k - 1] != 0.0) command = std::max(command, std::abs(u[k] - u[k - 1]) / 1e-3);
    }
    EXPECT_LE(steepest, 20000.0 * (1 + 1e-9)) << knows;
    EXPECT_GT(steepest, 0.9 * 20000.0) << knows;  // the limit is reached (it does bind)
    if (knows) {
      EXPECT_LE(command, 20000.0 * (1 + 1e-9));  // the controller's own output obeys it
    } else {
      EXPECT_GT(command, 20000.0);  // the sawing command, which the actuator holds back
    }
  }
  auto bad = ShippedJson("paper_example.json");
  bad["actuator"] = {{"rate_max", -1.0}};
  EXPECT_THROW(Simulator{FromJson(bad)}, ConfigError);
}

TEST(Divergence, ADivergingRunEndsAndIsReported) {
  auto j = ShippedJson("paper_example_levant.json");
  j["controller"]["gains"]["s2d"] = {{"source", "levant"}, {"L", 100.0}};
  const SimRun run = Simulate(FromJson(j));
  EXPECT_EQ(run.result.status, RunStatus::kDiverged);
  EXPECT_LT(run.result.t_end, 20.0);
  EXPECT_GT(run.result.t_end, 0.0);
  EXPECT_STRNE(run.result.reason, "");
  EXPECT_EQ(run.trace().rows(), run.result.samples);
  // Everything recorded is finite.
  for (int k = 0; k < run.trace().rows(); ++k) {
    for (int c = 0; c < run.trace().cols(); ++c) ASSERT_TRUE(std::isfinite(run.trace()(k, c)));
  }
  EXPECT_TRUE(std::isfinite(run.result.metrics.e1_rms));
}

TEST(Divergence, NonFiniteControllerOutputStopsTheRun) {
  auto j = ShippedJson("paper_example.json");
  j["divergence"] = {{"state_limit", 1e300}};
  j["controller"]["gains"]["k_s1"] = 1e200;  // overflows to inf in the controller
  const SimRun run = Simulate(FromJson(j));
  EXPECT_EQ(run.result.status, RunStatus::kDiverged);
}

// The paper's loop in the continuous mode, run to its end over 5 s: RK4 at 1 ms / substeps, or
// the adaptive `integrator` at rtol = atol = tol.
std::pair<RunResult, Trace> ContinuousPaperRun(const std::string& integrator, double tol,
                                               int substeps) {
  auto j = ShippedJson("paper_example.json");
  j["timing"]["mode"] = "continuous";
  j["timing"]["duration_s"] = 5;
  j["timing"]["plant_substeps"] = substeps;
  if (integrator != "rk4") {
    j["timing"]["integrator"] = integrator;
    j["timing"]["rtol"] = tol;
    j["timing"]["atol"] = tol;
  }
  const Simulator sim(FromJson(j));
  Simulator::Workspace ws = sim.MakeWorkspace();
  const RunResult r = sim.Run(&ws, RunOptions{});
  EXPECT_EQ(r.status, RunStatus::kCompleted) << integrator << " " << tol << ": " << r.reason;
  return std::make_pair(r, ws.trace);
}

// The largest |trace − ref| in `column`, the two on the same 1 kHz grid.
double WorstDifference(const Trace& trace, const Trace& ref, const char* column) {
  const int c = ref.Column(column), t = ref.Column("t");
  EXPECT_EQ(trace.rows(), ref.rows());
  double w = 0.0;
  for (int i = 0; i < std::min(trace.rows(), ref.rows()); ++i) {
    EXPECT_EQ(trace(i, t), ref(i, t));
    w = std::max(w, std::abs(trace(i, c) - ref(i, c)));
  }
  return w;
}

// The shipped scenario `file` in the continuous mode with the adaptive `integrator` at rtol,
// atol: its run (no trace kept).
RunResult AdaptiveRun(const char* file, const char* integrator, double rtol, double atol) {
  auto j = ShippedJson(file);
  j["timing"]["mode"] = "continuous";
  j["timing"]["integrator"] = integrator;
  j["timing"]["rtol"] = rtol;
  j["timing"]["atol"] = atol;
  const Simulator sim(FromJson(j));
  Simulator::Workspace ws = sim.MakeWorkspace();
  return sim.Run(&ws, RunOptions{});
}

// The paper's 20 s loop with the adaptive `integrator` at rtol = 1e-13, atol = 1e-15, which the
// switch of sgn z₂ does not allow.
RunResult UnmeetableToleranceRun(const char* integrator) {
  return AdaptiveRun("paper_example.json", integrator, 1e-13, 1e-15);
}

// The continuous mode's Dormand–Prince pair (timing.integrator "dopri5"): on the paper's loop
// (5 s) its error against RK4 at 10 µs falls with the tolerance, it meets at 1e-6 what RK4 needs
// 0.25 ms steps for with a quarter of the right-hand sides, its record samples (read off the dense
// output between steps) are on the 1 kHz grid, and a tolerance it cannot meet at the
// super-twisting term's switch ends the run with a reason instead of hanging.
TEST(Simulator, Dopri5ConvergesWithItsToleranceOnFewerEvaluations) {
  const auto ref_run = ContinuousPaperRun("rk4", 0.0, 100);
  const RunResult& ref = ref_run.first;
  const Trace& ref_trace = ref_run.second;
  EXPECT_EQ(ref.rhs_evaluations, 5001 + 5000 * (3 + 99 * 4));
  auto error = [&](const Trace& trace) { return WorstDifference(trace, ref_trace, "e1"); };
  const auto loose_run = ContinuousPaperRun("dopri5", 1e-6, 1);
  const RunResult& loose = loose_run.first;
  const Trace& loose_trace = loose_run.second;
  const auto tight_run = ContinuousPaperRun("dopri5", 1e-9, 1);
  const RunResult& tight = tight_run.first;
  const Trace& tight_trace = tight_run.second;
  const auto rk4_run = ContinuousPaperRun("rk4", 0.0, 4);  // 0.25 ms
  const RunResult& rk4 = rk4_run.first;
  const Trace& rk4_trace = rk4_run.second;
  const double e_loose = error(loose_trace), e_tight = error(tight_trace), e_rk4 = error(rk4_trace);
  EXPECT_LT(e_loose, 3e-8);  // max |e1| is 2.2 mm
  // 1e-9 against 1e-6: the error falls to the reference's own (about 1e-10 over these 5 s).
  EXPECT_LT(e_tight, 0.2 * e_loose) << e_loose;
  EXPECT_LT(e_tight, 5e-10);
  EXPECT_LT(e_loose, 2.0 * e_rk4);
  EXPECT_LT(loose.rhs_evaluations, rk4.rhs_evaluations / 4);
  EXPECT_GT(tight.rhs_evaluations, loose.rhs_evaluations);
  EXPECT_NEAR(loose.metrics.e1_max_abs, ref.metrics.e1_max_abs, 1e-7);
  // The samples between steps come from the 4th-order dense output: the fast states and the
  // estimates hold the tolerance there too (without its θ⁴ terms d̂₁'s error is 5.6e-10, x₄'s
  // 3.4e-5 and u's 0.027 at 1e-6).
  auto worst = [&](const Trace& trace, const char* column) {
    return WorstDifference(trace, ref_trace, column);
  };
  EXPECT_LT(worst(loose_trace, "d1_hat"), 2e-11);
  EXPECT_LT(worst(loose_trace, "x4"), 2e-5);
  EXPECT_LT(worst(loose_trace, "u"), 0.01);
  EXPECT_LT(worst(tight_trace, "x4"), 3e-7);
  // A tolerance the switch of sgn z₂ does not allow: a reason, quickly.
  const RunResult r = UnmeetableToleranceRun("dopri5");
  EXPECT_EQ(r.status, RunStatus::kDiverged);
  EXPECT_NE(std::string(r.reason).find("timing.rtol and atol cannot be met"), std::string::npos)
      << r.reason;
  EXPECT_LT(r.rhs_evaluations, 100 * 6 * 20001);
  // Its configuration: named fields.
  auto bad = [](auto edit) {
    auto b = ShippedJson("paper_example.json");
    edit(b["timing"]);
    try {
      FromJson(b);
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(bad([](auto& t) { t["integrator"] = "euler"; }).find("timing.integrator"),
            std::string::npos);
  EXPECT_NE(bad([](auto& t) { t["integrator"] = "dopri5"; }).find("\"mode\": \"continuous\""),
            std::string::npos);
  EXPECT_NE(bad([](auto& t) {
              t["rtol"] = 1e-6;
            }).find("only with \"integrator\": \"dopri5\" or \"radau5\""),
            std::string::npos);
  EXPECT_NE(bad([](auto& t) {
              t["mode"] = "continuous";
              t["integrator"] = "dopri5";
              t["atol"] = 0;
            }).find("timing.atol"),
            std::string::npos);
}

// The Radau IIA tableau, computed from its nodes: collocation (C(3): Σⱼ aᵢⱼ cⱼ^(k−1) = cᵢ^k / k),
// order 5 of its weights (the last row), T's columns spanning A⁻¹'s eigenvectors (A T Λ = T),
// Hairer's error weights in closed form, and a dense output through the stages.
TEST(Radau5, TheTableauIsRadauIIAOfOrderFive) {
  const radau5::Tableau& tb = radau5::GetTableau();
  for (int i = 0; i < 3; ++i) {
    for (int k = 1; k <= 3; ++k) {
      double sum = 0.0;
      for (int j = 0; j < 3; ++j) sum += tb.a[i][j] * std::pow(tb.c[j], k - 1);
      EXPECT_NEAR(sum, std::pow(tb.c[i], k) / k, 1e-15) << i << " " << k;
    }
  }
  for (int k = 1; k <= 5; ++k) {
    double sum = 0.0;
    for (int j = 0; j < 3; ++j) sum += tb.a[2][j] * std::pow(tb.c[j], k - 1);
    EXPECT_NEAR(sum, 1.0 / k, 1e-15) << k;
  }
  double sum6 = 0.0;  // and not order 6
  for (int j = 0; j < 3; ++j) sum6 += tb.a[2][j] * std::pow(tb.c[j], 5);
  EXPECT_GT(std::abs(sum6 - 1.0 / 6), 1e-4);
  const double lambda[3][3] = {{tb.gamma, 0, 0}, {0, tb.alpha, tb.beta}, {0, -tb.beta, tb.alpha}};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      double atl = 0.0, tit = 0.0;
      for (int k = 0; k < 3; ++k) {
        for (int l = 0; l < 3; ++l) atl += tb.a[i][k] * tb.t[k][l] * lambda[l][j];
        tit += tb.ti[i][k] * tb.t[k][j];
      }
      EXPECT_NEAR(atl, tb.t[i][j], 1e-13) << i << j;
      EXPECT_NEAR(tit, i == j ? 1.0 : 0.0, 1e-13) << i << j;
    }
  }
  EXPECT_NEAR(tb.gamma, 3.637834252744496, 1e-14);
  EXPECT_NEAR(tb.alpha, 2.681082873627752, 1e-14);
  EXPECT_NEAR(tb.beta, 3.050430199247411, 1e-14);
  const double s6 = std::sqrt(6.0);
  EXPECT_NEAR(tb.e[0], (-13.0 - 7.0 * s6) / 3.0, 1e-12);
  EXPECT_NEAR(tb.e[1], (-13.0 + 7.0 * s6) / 3.0, 1e-12);
  EXPECT_NEAR(tb.e[2], -1.0 / 3.0, 1e-12);
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 3; ++k) {
      double p = 0.0;
      for (int j = 0; j < 3; ++j) p += tb.p[i][j] * std::pow(tb.c[k], j + 1);
      EXPECT_NEAR(p, i == k ? 1.0 : 0.0, 1e-13) << i << k;
    }
  }
}

// The Newton matrices' LU: systems whose first pivot is zero, real and complex, solved to
// rounding; a singular matrix refused.
TEST(Radau5, LuSolvesRealAndComplexSystemsThatNeedPivoting) {
  constexpr int m = 7;
  Rng rng(3);
  double a[m * m], lu[m * m], x[m], b[m];
  std::complex<double> ac[m * m], luc[m * m], xc[m], bc[m];
  for (int i = 0; i < m * m; ++i) {
    a[i] = rng.Normal();
    ac[i] = {rng.Normal(), rng.Normal()};
  }
  a[0] = 0.0;  // the first column's pivot must come from another row
  ac[0] = 0.0;
  for (int i = 0; i < m; ++i) {
    x[i] = rng.Normal();
    xc[i] = {rng.Normal(), rng.Normal()};
  }
  for (int i = 0; i < m; ++i) {
    b[i] = 0.0;
    bc[i] = 0.0;
    for (int j = 0; j < m; ++j) {
      b[i] += a[i * m + j] * x[j];
      bc[i] += ac[i * m + j] * xc[j];
    }
  }
  std::copy(a, a + m * m, lu);
  std::copy(ac, ac + m * m, luc);
  int piv[m], pivc[m];
  ASSERT_TRUE(radau5::LuFactor(m, lu, piv));
  ASSERT_TRUE(radau5::LuFactor(m, luc, pivc));
  EXPECT_NE(piv[0], 0);
  radau5::LuSolve(m, lu, piv, b);
  radau5::LuSolve(m, luc, pivc, bc);
  for (int i = 0; i < m; ++i) {
    EXPECT_NEAR(b[i], x[i], 1e-12) << i;
    EXPECT_NEAR(std::abs(bc[i] - xc[i]), 0.0, 1e-12) << i;
  }
  for (int j = 0; j < m; ++j) a[3 * m + j] = 2.0 * a[5 * m + j];  // rows 3 and 5 dependent
  for (int j = 0; j < m; ++j) a[j * m + 0] = 0.0;                 // and a zero column
  EXPECT_FALSE(radau5::LuFactor(m, a, piv));
}

// The continuous mode's Radau IIA method (timing.integrator "radau5") on the paper's loop (5 s),
// against RK4 at 10 µs. The loop has a pole near −1000 /s (k_s1), so an explicit method's step
// is held to its stability bound (about 3.3 ms for Dormand–Prince) whatever the tolerance; the
// implicit method's steps follow the accuracy alone. At the tolerance where it is as accurate as
// Dormand–Prince at 1e-6 it takes under a third of its right-hand sides; its error falls with
// the tolerance; the record samples between its steps (off the collocation polynomial) hold the
// tolerance in the fast states; a tolerance it cannot meet ends the run with a reason.
TEST(Simulator, Radau5TakesTheStepsTheLoopsFastPoleDeniesAnExplicitMethod) {
  const auto ref = ContinuousPaperRun("rk4", 0.0, 100);
  auto worst = [&](const Trace& trace, const char* column) {
    return WorstDifference(trace, ref.second, column);
  };
  const auto dopri5 = ContinuousPaperRun("dopri5", 1e-6, 1);
  const auto loose = ContinuousPaperRun("radau5", 2e-6, 1);
  const auto tight = ContinuousPaperRun("radau5", 1e-9, 1);
  const double e_dopri5 = worst(dopri5.second, "e1"), e_loose = worst(loose.second, "e1"),
               e_tight = worst(tight.second, "e1");
  EXPECT_LT(e_loose, 3e-8);  // max |e1| is 2.2 mm
  EXPECT_LT(e_dopri5, 3e-8);
  EXPECT_LT(3 * loose.first.rhs_evaluations, dopri5.first.rhs_evaluations);
  EXPECT_LT(e_tight, 0.1 * e_loose) << e_loose;
  EXPECT_LT(e_tight, 2e-9);
  EXPECT_GT(tight.first.rhs_evaluations, loose.first.rhs_evaluations);
  EXPECT_NEAR(loose.first.metrics.e1_max_abs, ref.first.metrics.e1_max_abs, 1e-7);
  // Between its steps the record reads the collocation cubic: the fast states and the estimates
  // hold the tolerance there (x₄ 1.0e-6 against Dormand–Prince's 1.3e-5 at the loose tolerances,
  // |x₄| ≤ 0.2; d̂₁ 1.5e-6 and d̂₂ 3.9e-6, within rtol of their size).
  EXPECT_LT(worst(loose.second, "x4"), 5e-6);
  EXPECT_LT(worst(loose.second, "d1_hat"), 1e-5);
  EXPECT_LT(worst(loose.second, "d2_hat"), 1e-5);
  EXPECT_LT(worst(tight.second, "x4"), 3e-7);
  EXPECT_LT(worst(tight.second, "d2_hat"), 1e-8);
  // A tolerance the switch of sgn z₂ does not allow: a reason, with its work bounded.
  const RunResult r = UnmeetableToleranceRun("radau5");
  EXPECT_EQ(r.status, RunStatus::kDiverged);
  EXPECT_NE(std::string(r.reason).find("adaptive"), std::string::npos) << r.reason;
  EXPECT_LT(r.rhs_evaluations, 100 * (3 * 6 + 12) * 20001);
  // Its configuration: named fields.
  auto b = ShippedJson("paper_example.json");
  b["timing"]["integrator"] = "radau5";
  try {
    FromJson(b);
    ADD_FAILURE() << "radau5 accepted in the sampled mode";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("\"radau5\" integrates the continuous mode"),
              std::string::npos)
        << e.what();
  }
}

// The adaptive integrators' step budget is counted from the start up to each sample: the Levant
// differentiator's sliding mode in continuous time, at a tolerance its switching does not allow,
// ends the run at 0.1 s with a reason after about 10 000 attempts, where a budget for the whole
// run (100 per period over 20 s) let it go on for 2 million (8 s of Radau, 2.4 s of
// Dormand–Prince, to the same sample).
TEST(Simulator, AnAdaptiveIntegratorThatCannotMeetItsToleranceStopsWhereItFails) {
  for (const char* integrator : {"dopri5", "radau5"}) {
    const RunResult r = AdaptiveRun("paper_example_levant_ks30.json", integrator, 1e-7, 1e-7);
    EXPECT_EQ(r.status, RunStatus::kDiverged) << integrator;
    EXPECT_NE(std::string(r.reason).find("100 steps per controller period"), std::string::npos)
        << integrator << ": " << r.reason;
    // What to do instead: the explicit pair for Radau, RK4 for the explicit pair.
    EXPECT_NE(std::string(r.reason).find(std::string(integrator) == "radau5" ? "take \"dopri5\""
                                                                             : "take \"rk4\""),
              std::string::npos)
        << r.reason;
    EXPECT_LT(r.t_end, 0.2) << integrator;
    // At most 10 000 attempts, each at most 6 Newton iterations of 3 stages and a Jacobian.
    EXPECT_LT(r.rhs_evaluations, 10000 * (3 * 6 + 10 + 2)) << integrator;
  }
}

// The hand-over itself, on a ring of 2 × kBatch slots that the items go round many times: the
// recorder sees every item once, in order, with its values; the first it refuses stops the
// integrator within a ring's length, and Finish() gives it with the count handed over with it.
// Either side is made the slower one for a while (the other then sleeps on the atomic).
TEST(RecordBeside, HandsEveryItemOverInOrderAndStopsAtTheFirstRefused) {
  constexpr int kSlots = 2 * internal::RecordBeside::kBatch;
  constexpr size_t m = 11;  // a slot of two cache lines, the second part full
  for (int refuse_at : {-1, 1, 777, 2990}) {
    SCOPED_TRACE(refuse_at);
    std::vector<double> storage(internal::RecordBeside::RingDoubles(m, kSlots));
    internal::RecordBeside pipe(m, kSlots, storage.data());
    std::vector<int> seen;
    bool values_right = true;
    ASSERT_TRUE(pipe.Start([&](int k, const double* state) {
      for (size_t i = 0; i < m; ++i) values_right = values_right && state[i] == k * 100.0 + i;
      seen.push_back(k);
      if (k > 2000 && k < 2100) std::this_thread::sleep_for(std::chrono::microseconds(300));
      return k != refuse_at;
    }));
    constexpr int kSamples = 3000;
    int stopped_at = -1;
    double state[m];
    for (int k = 1; k < kSamples; ++k) {
      if (k > 1000 && k < 1050) std::this_thread::sleep_for(std::chrono::microseconds(300));
      for (size_t i = 0; i < m; ++i) state[i] = k * 100.0 + i;
      if (!pipe.Push(k, state, m, 10L * k + 3)) {
        stopped_at = k;
        break;
      }
    }
    long rhs = -1;
    const int refused = pipe.Finish(&rhs);
    EXPECT_TRUE(values_right);
    EXPECT_EQ(refused, refuse_at);
    const int last = refuse_at < 0 ? kSamples - 1 : refuse_at;
    ASSERT_EQ(seen.size(), static_cast<size_t>(last));
    for (int k = 1; k <= last; ++k) ASSERT_EQ(seen[static_cast<size_t>(k - 1)], k);
    if (refuse_at < 0) {
      EXPECT_EQ(stopped_at, -1);
      EXPECT_EQ(rhs, 0);
    } else {
      EXPECT_EQ(rhs, 10L * refuse_at + 3);
      // Told at a hand-over within a ring's length (near the end, perhaps not at all).
      if (refuse_at + kSlots + 1 < kSamples) {
        EXPECT_NE(stopped_at, -1);
      }
      if (stopped_at != -1) {
        EXPECT_GT(stopped_at, refuse_at);
        EXPECT_LE(stopped_at, refuse_at + kSlots + 1);
      }
    }
  }
}

// Whether two runs are the same bits: status, reason, counts, every metric and every trace cell.
void ExpectSameRun(const RunResult& a, const Trace& ta, const RunResult& b, const Trace& tb) {
  EXPECT_EQ(a.status, b.status);
  EXPECT_STREQ(a.reason, b.reason);
  EXPECT_EQ(a.samples, b.samples);
  EXPECT_EQ(std::memcmp(&a.t_end, &b.t_end, sizeof(double)), 0) << a.t_end << " " << b.t_end;
  EXPECT_EQ(a.rhs_evaluations, b.rhs_evaluations);
  EXPECT_EQ(a.metrics.samples, b.metrics.samples);
  for (const MetricsField& f : kMetricsFields) {
    const double va = a.metrics.*f.field, vb = b.metrics.*f.field;
    EXPECT_EQ(std::memcmp(&va, &vb, sizeof va), 0) << f.name << " " << va << " " << vb;
  }
  ASSERT_EQ(ta.rows(), tb.rows());
  ASSERT_EQ(ta.cols(), tb.cols());
  for (int k = 0; k < ta.rows(); ++k) {
    for (int c = 0; c < ta.cols(); ++c) {
      const double va = ta(k, c), vb = tb(k, c);
      ASSERT_EQ(std::memcmp(&va, &vb, sizeof va), 0) << "row " << k << " col " << c;
    }
  }
}

// RunOptions::record_beside: the record of an adaptive run on a second thread is the record in
// line, bit for bit, for both adaptive integrators: on the paper's loop through to its end, on
// one that a step of 1000 in d₁ takes beyond the state limit at 2.9 s, and on one whose step
// budget runs out at 0.1 s (the integrator's own reason): each stops where the record in line
// stops it.
TEST(Simulator, TheRecordBesideAnAdaptiveIntegrationIsTheRecordInLine) {
  struct Case {
    const char* file;
    double duration_s, kick, tol;
    RunStatus status;
  };
  const Case cases[] = {{"paper_example.json", 5.0, 0.0, 2e-6, RunStatus::kCompleted},
                        {"paper_example.json", 5.0, 1e3, 2e-6, RunStatus::kDiverged},
                        {"paper_example_levant_ks30.json", 2.0, 0.0, 1e-7, RunStatus::kDiverged}};
  for (const Case& c : cases) {
    for (const char* integrator : {"dopri5", "radau5"}) {
      SCOPED_TRACE(std::string(c.file) + " " + integrator + " kick " + std::to_string(c.kick));
      auto j = ShippedJson(c.file);
      j["timing"]["mode"] = "continuous";
      j["timing"]["duration_s"] = c.duration_s;
      j["timing"]["integrator"] = integrator;
      j["timing"]["rtol"] = c.tol;
      j["timing"]["atol"] = c.tol;
      j["divergence"] = {{"state_limit", 30}};
      if (c.kick != 0.0) {
        j["disturbances"]["d1"].push_back({{"type", "step"}, {"value", c.kick}, {"time", 2.9}});
      }
      const Simulator sim(FromJson(j));
      ASSERT_GE(sim.num_samples(), kMinSamplesRecordedBeside);
      Simulator::Workspace in_line = sim.MakeWorkspace(), beside = sim.MakeWorkspace();
      RunOptions o;
      const RunResult a = sim.Run(&in_line, o);
      o.record_beside = true;
      const RunResult b = sim.Run(&beside, o);
      EXPECT_EQ(a.status, c.status) << a.reason;
      if (c.status == RunStatus::kDiverged) {
        EXPECT_LT(a.samples, sim.num_samples());
        EXPECT_GT(a.samples, 50);
      }
      ExpectSameRun(a, in_line.trace, b, beside.trace);
      // Again in the same workspace, and with the metrics alone (no room for a hand-over).
      ExpectSameRun(a, in_line.trace, sim.Run(&beside, o), beside.trace);
      Simulator::Workspace no_trace = sim.MakeWorkspace(/*with_trace=*/false);
      o.record_trace = false;
      const RunResult m = sim.Run(&no_trace, o);
      EXPECT_EQ(m.rhs_evaluations, a.rhs_evaluations);
      EXPECT_EQ(m.metrics.e1_rms, a.metrics.e1_rms);
    }
  }
}

// The continuous mode's right-hand side reads a coupled plant's f_r, f_n, g and s₂ from the
// controller's output when the controller has just evaluated the plant's own model object there
// (the paper's example: no "model" key, so the controller's model is the plant's). The same run
// with the model given again, as another object with the same constants, evaluates the plant's
// model itself: the two are the same bits, with RK4 and with Radau. And DerivativeGiven is
// Derivative given the model's values.
TEST(Simulator, AContinuousPlantOnTheControllersModelReadsItsValuesFromTheController) {
  for (const char* integrator : {"rk4", "radau5"}) {
    SCOPED_TRACE(integrator);
    Trace traces[2];
    RunResult results[2];
    for (int separate : {0, 1}) {
      auto j = ShippedJson("paper_example.json");
      j["timing"]["mode"] = "continuous";
      j["timing"]["duration_s"] = 3;
      j["timing"]["plant_substeps"] = 1;
      if (std::string(integrator) != "rk4") {
        j["timing"]["integrator"] = integrator;
        j["timing"]["rtol"] = 2e-6;
        j["timing"]["atol"] = 2e-6;
      }
      if (separate) j["model"] = j["plant"];
      const Simulator sim(FromJson(j));
      const auto* plant = dynamic_cast<const CoupledTruthPlant*>(sim.scenario().plant.get());
      ASSERT_NE(plant, nullptr);
      EXPECT_EQ(&plant->model() == sim.scenario().model.get(), separate == 0);
      Simulator::Workspace ws = sim.MakeWorkspace();
      results[separate] = sim.Run(&ws, RunOptions{});
      traces[separate] = ws.trace;
    }
    EXPECT_EQ(results[0].status, RunStatus::kCompleted);
    ExpectSameRun(results[0], traces[0], results[1], traces[1]);
  }
  const Scenario sc = Shipped("paper_example.json");
  const auto& plant = dynamic_cast<const CoupledTruthPlant&>(*sc.plant);
  Rng rng(11);
  for (int i = 0; i < 50; ++i) {
    double x[4], a[4], b[4], f_r, f_n, g;
    for (double& v : x) v = rng.Normal();
    const double t = 0.37 * i, u = rng.Normal();
    plant.Derivative(t, x, u, nullptr, a);
    plant.model().Evaluate(x, nullptr, t, &f_r, &f_n, &g);
    plant.DerivativeGiven(t, x, u, f_r, f_n, g, plant.model().VirtualInput(x), b);
    EXPECT_EQ(std::memcmp(a, b, sizeof a), 0) << i;
  }
}

TEST(Simulator, ContinuousAndSampledAgreeAtOneKilohertz) {
  // Sampling at 1 kHz changes the paper example's tracking by far less than its size.
  const SimRun sampled = Simulate(Shipped("paper_example.json"));
  auto j = ShippedJson("paper_example.json");
  j["timing"]["mode"] = "continuous";
  const SimRun continuous = Simulate(FromJson(j));
  EXPECT_NEAR(sampled.result.metrics.e1_rms, continuous.result.metrics.e1_rms,
              0.02 * continuous.result.metrics.e1_rms);
  EXPECT_NEAR(sampled.result.metrics.d1_error_rms, continuous.result.metrics.d1_error_rms,
              0.01 * continuous.result.metrics.d1_error_rms);
}

}  // namespace
}  // namespace bstune

namespace bstune {
namespace {

using namespace bstune::testing;

// timing.plant_substeps "auto": the fewest sub-steps whose metrics agree with twice as many. On
// the paper example 1 and 2 sub-steps agree to 8e-10, so 1 is chosen at 1e-6; at a tolerance
// below what RK4 reaches the search goes further, each step at least as close as the last, and
// the chosen count's metrics do agree with twice as many.
TEST(Substeps, AutoChoosesTheFewestThatAgreeWithTwiceAsMany) {
  Scenario sc = Shipped("paper_example.json");
  sc.timing.auto_substeps = true;
  EXPECT_THROW(Simulator{sc}, ConfigError);  // a run needs the choice made
  const SubstepsChoice loose = ChooseSubsteps(sc, "paper");
  EXPECT_TRUE(loose.held);
  EXPECT_EQ(loose.substeps, 1);
  EXPECT_LT(loose.difference, 1e-6);
  EXPECT_GT(loose.difference, 0.0);
  sc.timing.substeps_tolerance = 1e-11;
  const SubstepsChoice tight = ChooseSubsteps(sc, "paper");
  EXPECT_GT(tight.substeps, 1);
  EXPECT_EQ(tight.held, tight.difference <= 1e-11);
  // The chosen count checked by hand: its metrics and twice as many's.
  auto metrics = [&](int substeps) {
    const Simulator sim(WithSubsteps(sc, substeps));
    Simulator::Workspace ws = sim.MakeWorkspace(false);
    return sim.Evaluate(&ws, false).metrics;
  };
  std::string which;
  EXPECT_DOUBLE_EQ(MetricsDifference(metrics(tight.substeps), metrics(2 * tight.substeps), &which),
                   tight.difference);
  EXPECT_GT(MetricsDifference(metrics(tight.substeps / 2), metrics(tight.substeps), &which), 1e-11);
  // A work bound below the search's first comparison stops it, and says so.
  const SubstepsChoice bounded = ChooseSubsteps(sc, "paper", 1e4);
  EXPECT_FALSE(bounded.held);
  EXPECT_TRUE(bounded.stopped_by_limit);
  EXPECT_EQ(SubstepsWarning(bounded),
            "plant_substeps auto: the search's runs would pass the work bound; the run uses 1 "
            "sub-step(s), unchecked");
}

// Over several scenarios the search's runs are spread over threads: the same choice, the case
// that needs most named, on 1 thread and on 3 (each result in its own slot, compared in order).
TEST(Substeps, SeveralScenariosGiveTheSameChoiceOnAnyNumberOfThreads) {
  std::vector<Scenario> scenarios;
  for (double a3 : {16.0, 20.0, 24.0, 28.0, 32.0}) {
    nlohmann::json j = ShippedJson("paper_example.json");
    j["plant"]["a3"] = a3;
    j["timing"]["duration_s"] = 4.0;
    j["timing"]["plant_substeps"] = "auto";
    j["timing"]["plant_substeps_tolerance"] = 1e-10;
    scenarios.push_back(FromJson(j));
  }
  std::vector<const Scenario*> pointers;
  std::vector<std::string> labels;
  for (const Scenario& sc : scenarios) {
    pointers.push_back(&sc);
    labels.push_back("a3=" + std::to_string(labels.size()));
  }
  const SubstepsChoice one = ChooseSubsteps(pointers, labels, kMaxPlantSteps, 1);
  const SubstepsChoice three = ChooseSubsteps(pointers, labels, kMaxPlantSteps, 3);
  EXPECT_GT(one.substeps, 1);  // the tolerance asks for more than one: the search went on
  EXPECT_EQ(three.substeps, one.substeps);
  EXPECT_EQ(three.difference, one.difference);
  EXPECT_EQ(three.where, one.where);
  EXPECT_EQ(three.metric, one.metric);
  EXPECT_EQ(three.candidates, one.candidates);
  // The largest need wins: no single scenario needs more than the set's choice.
  for (size_t i = 0; i < pointers.size(); ++i) {
    EXPECT_LE(ChooseSubsteps(*pointers[i], labels[i]).substeps, one.substeps) << labels[i];
  }
}

}  // namespace
}  // namespace bstune

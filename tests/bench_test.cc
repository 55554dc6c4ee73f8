// `bstune bench`: rows, report numbers against metrics.csv, determinism, missing gains.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "bstune/app/bench_job.h"
#include "bstune/io/atomic_file.h"
#include "test_support.h"

namespace bstune {
namespace {

using namespace bstune::testing;
using nlohmann::json;
namespace fs = std::filesystem;

// A short bench: lane keeping on the truth vehicle, 9 s, two friction values, four controllers.
json SmallBench() {
  return json{
      {"name", "small_bench"},
      {"scenario", Source("tuning/lane_keeping_80kph.json")},
      {"patch", {{"timing", {{"duration_s", 9.0}}}}},
      {"controllers",
       {{{"name", "no_dbc"}, {"controller", {{"type", "none"}}}},
        {{"name", "lqr"},
         {"controller",
          {{"type", "lqr"},
           {"params", {{"q_int", 1000}, {"q", {1e4, 0, 1e4, 0}}, {"r", 6.25e-8}}}}}},
        {{"name", "no_dob"}, {"controller", {{"type", "backstepping_no_dob"}}}},
        {{"name", "proposed"}, {"controller", {{"type", "backstepping_dob_sta"}}}},
        {{"name", "tuned"}, {"gains", "does_not_exist.json"}, {"optional", true}}}},
      {"sweep",
       {{"axes", {{{"name", "mu"}, {"set", "plant.road.mu_scale"}, {"values", {0.7, 1.0}}}}}}}};
}

std::vector<std::map<std::string, std::string>> ReadCsv(const std::string& text) {
  std::vector<std::map<std::string, std::string>> rows;
  std::stringstream in(text);
  std::string line;
  std::getline(in, line);
  std::vector<std::string> header;
  std::stringstream h(line);
  for (std::string c; std::getline(h, c, ',');) header.push_back(c);
  while (std::getline(in, line)) {
    std::map<std::string, std::string> row;
    std::vector<std::string> cells;
    std::string cell;
    bool quoted = false;
    for (char ch : line) {
      if (ch == '"') {
        quoted = !quoted;
      } else if (ch == ',' && !quoted) {
        cells.push_back(cell);
        cell.clear();
      } else {
        cell += ch;
      }
    }
    cells.push_back(cell);
    for (size_t i = 0; i < header.size() && i < cells.size(); ++i) row[header[i]] = cells[i];
    rows.push_back(row);
  }
  return rows;
}

std::string Cell(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

TEST(Bench, ReportNumbersAreRecomputedFromMetricsCsv) {
  const fs::path dir = TempDir("report");
  const BenchJob job = ParseBenchJob(SmallBench().dump(), Source("tests/small_bench.json"));
  BenchOptions o;
  o.threads = 2;
  o.plots = false;
  const BenchResult r = RunBench(job, dir, o);
  ASSERT_EQ(r.controllers.size(), 4u);  // the optional "tuned" is skipped, with a note
  ASSERT_EQ(r.notes.size(), 1u);
  EXPECT_NE(r.notes[0].find("tuned"), std::string::npos);
  EXPECT_EQ(r.rows.size(), 8u);  // 4 controllers × 2 friction values (noise off: one seed)
  const auto rows = ReadCsv(ReadFile(dir / "metrics.csv"));
  ASSERT_EQ(rows.size(), 8u);
  const std::string report = ReadFile(dir / "report.md");
  // The mean table: recompute every controller's mean e1_max and F_rms from the CSV.
  for (const std::string& c : r.controllers) {
    double e1 = 0, f = 0, worst = 0;
    int n = 0;
    for (const auto& row : rows) {
      if (row.at("controller") != c) continue;
      e1 += std::stod(row.at("e1_max"));
      f += std::stod(row.at("F_rms"));
      worst = std::max(worst, std::stod(row.at("e1_max")));
      ++n;
    }
    ASSERT_EQ(n, 2) << c;
    const std::string mean_row = "| " + c + " | " + Cell(e1 / n) + " |";
    EXPECT_NE(report.find(mean_row), std::string::npos) << mean_row << "\n" << report;
    const std::string worst_row = "| " + c + " | " + Cell(worst) + " |";
    EXPECT_NE(report.find(worst_row), std::string::npos) << worst_row;
    EXPECT_NE(report.find(Cell(f / n)), std::string::npos) << c;
  }
  // The baselines behave as they should on the nominal friction.
  auto e1_max = [&](const std::string& c, const std::string& mu) {
    for (const auto& row : rows) {
      if (row.at("controller") == c && row.at("mu") == mu) return std::stod(row.at("e1_max"));
    }
    return std::nan("");
  };
  EXPECT_GT(e1_max("no_dbc", "1"), 0.3);
  EXPECT_LT(e1_max("lqr", "1"), 0.2 * e1_max("no_dbc", "1"));
  EXPECT_LT(e1_max("proposed", "1"), 0.05 * e1_max("no_dbc", "1"));
  for (const auto& row : rows) EXPECT_EQ(row.at("status"), "completed");
}

// The nominal run (the report's limit-cycle table, the nominal plot) runs a controller's gains
// file, as the sweep does; its numbers are those of `simulate` with the same gains.
TEST(Bench, TheNominalRunUsesTheControllersGainsAndMeasuresItsLimitCycle) {
  const fs::path dir = TempDir("nominal_gains");
  json gains = {{"gains",
                 {{"sigma", {2.0, 2.0}},
                  {"k_s1", 2.0},
                  {"k_z1", 0.5},
                  {"k_z2", 0.05},
                  {"eps1", 0.5},
                  {"eps2", 0.5},
                  {"s2d", {{"source", "model"}}}}}};
  WriteFileAtomic(dir / "gains.json", gains.dump());
  json bench = SmallBench();
  bench["controllers"] = {
      {{"name", "proposed"}, {"controller", {{"type", "backstepping_dob_sta"}}}},
      {{"name", "other"},
       {"controller", {{"type", "backstepping_dob_sta"}}},
       {"gains", (dir / "gains.json").string()}}};
  bench["limit_cycle_after_s"] = 7.0;
  const BenchJob job = ParseBenchJob(bench.dump(), Source("tests/small_bench.json"));
  BenchOptions o;
  o.threads = 2;
  o.plots = false;
  const BenchResult r = RunBench(job, dir / "out", o);
  ASSERT_EQ(r.nominal.size(), 2u);
  EXPECT_NE(r.nominal[0].u_rms, r.nominal[1].u_rms);
  // The same run by hand: the scenario (9 s) with the gains file's gains.
  json sc = ShippedJson("lane_keeping_80kph.json");
  sc["plant"]["vehicle"] = sc["model"]["vehicle"] = Source("tuning/vehicles/c_class_sedan.json");
  sc["timing"]["duration_s"] = 9.0;
  sc["controller"]["gains"] = gains["gains"];
  SimRun ref = Simulate(FromJson(sc));
  EXPECT_DOUBLE_EQ(r.nominal[1].u_rms, ref.result.metrics.u_rms);
  const LimitCycle c = MeasureLimitCycle(ref.Col("t"), ref.Col("u"), 7.0);
  EXPECT_DOUBLE_EQ(r.nominal[1].cycle.amplitude, c.amplitude);
  EXPECT_GT(c.amplitude, 0.0);
  const std::string report = ReadFile(dir / "out" / "report.md");
  EXPECT_NE(report.find("limit cycle after 7 s"), std::string::npos);
}

TEST(LimitCycle, AmplitudeAndFrequencyOfASinusoidAndAConstant) {
  std::vector<double> t, u, flat;
  for (int k = 0; k <= 10000; ++k) {
    t.push_back(k * 1e-3);
    u.push_back(3.0 + 50.0 * std::sin(2 * M_PI * 5.0 * k * 1e-3) + (k < 2000 ? 900.0 : 0.0));
    flat.push_back(7.0);
  }
  const LimitCycle c = MeasureLimitCycle(t, u, 2.0);  // the transient (first 2 s) left out
  EXPECT_NEAR(c.amplitude, 50.0, 0.01);
  EXPECT_NEAR(c.mean, 3.0, 0.01);
  EXPECT_NEAR(c.frequency_hz, 5.0, 0.1);
  const LimitCycle f = MeasureLimitCycle(t, flat, 2.0);
  EXPECT_EQ(f.amplitude, 0.0);
  EXPECT_EQ(f.frequency_hz, 0.0);
  EXPECT_TRUE(std::isnan(MeasureLimitCycle(t, u, 11.0).amplitude));
}

TEST(Bench, TheResultDoesNotDependOnTheThreadCount) {
  const BenchJob job = ParseBenchJob(SmallBench().dump(), Source("tests/small_bench.json"));
  BenchOptions o;
  o.plots = false;
  o.threads = 1;
  const fs::path a = TempDir("t1"), b = TempDir("t3");
  RunBench(job, a, o);
  o.threads = 3;
  RunBench(job, b, o);
  EXPECT_EQ(ReadFile(a / "metrics.csv"), ReadFile(b / "metrics.csv"));
}

TEST(Bench, ControllersShareTheirCasesRunUpToTheirStartWithTheSameBits) {
  // Noise (a clean and a noisy run each), behind the Kalman filter, and a controller whose
  // estimator scales differ (another scenario: it shares with nobody).
  json bench = SmallBench();
  bench["patch"]["sensors"] = {{"noise", true}};
  bench["patch"]["estimator"] = {{"type", "kalman"}};
  const fs::path gains = TempDir("q3") / "gains.json";
  WriteFileAtomic(gains, json{{"gains",
                               {{"sigma", {4, 2.8}},
                                {"k_s1", 5},
                                {"k_z1", 1},
                                {"k_z2", 0.1},
                                {"eps1", 0.5},
                                {"eps2", 0.5},
                                {"s2d", {{"source", "model"}}}}},
                              {"estimator", {{"q_scale", 3.0}}}}
                             .dump());
  bench["controllers"].push_back({{"name", "proposed_q3"},
                                  {"controller", {{"type", "backstepping_dob_sta"}}},
                                  {"gains", gains.string()}});
  const BenchJob job = ParseBenchJob(bench.dump(), Source("tests/small_bench.json"));
  BenchOptions o;
  o.plots = false;
  o.threads = 1;  // in order: which runs resume is then fixed
  const fs::path a = TempDir("shared"), b = TempDir("alone"), c = TempDir("shared3");
  const BenchResult shared = RunBench(job, a, o);
  o.threads = 3;  // runs of one case side by side: some find no prefix yet, the same bits
  RunBench(job, c, o);
  o.share_prefixes = false;
  const BenchResult alone = RunBench(job, b, o);
  EXPECT_EQ(ReadFile(a / "metrics.csv"), ReadFile(b / "metrics.csv"));
  EXPECT_EQ(ReadFile(c / "metrics.csv"), ReadFile(b / "metrics.csv"));
  // 2 cases x (a clean and a noisy run) for each of the 5 controllers: no_dbc has no start to
  // share, lqr's runs start from 0 and leave their prefixes, no_dob's and proposed's resume,
  // proposed_q3 (another scenario) shares with nobody.
  EXPECT_EQ(shared.runs_made, 2 * 2 * 5);
  EXPECT_EQ(shared.prefixes_shared, 2 * 2 * 2);
  EXPECT_EQ(alone.runs_made, 0);
  EXPECT_EQ(alone.prefixes_shared, 0);
}

TEST(Bench, MissingGainsAreAnErrorUnlessOptional) {
  json j = SmallBench();
  j["controllers"][4]["optional"] = false;
  const BenchJob job = ParseBenchJob(j.dump(), Source("tests/small_bench.json"));
  BenchOptions o;
  o.plots = false;
  try {
    RunBench(job, TempDir("missing"), o);
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("controllers.tuned.gains"), std::string::npos) << e.what();
  }
  j["controllers"][1]["name"] = "no_dbc";
  EXPECT_THROW(ParseBenchJob(j.dump(), Source("tests/small_bench.json")), ConfigError);
}

}  // namespace
}  // namespace bstune

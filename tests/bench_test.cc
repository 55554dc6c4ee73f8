// `bstune bench`: rows, report numbers against metrics.csv, determinism, missing gains.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>

#include "bstune/app/bench_job.h"
#include "bstune/bench/paired.h"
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
  // Without an axis of their names, the maneuver and the vehicle columns are the scenario's name
  // and its car's.
  for (const auto& row : rows) {
    EXPECT_EQ(row.at("maneuver"), "lane_keeping_80kph");
    EXPECT_EQ(row.at("vehicle"), "c_class_sedan");
  }
}

// An axis named `maneuver` or `vehicle` is that column (not a second one), in its place after
// `case`; the other axes follow in their order. A plant that is not a car has no vehicle.
TEST(Bench, MetricsCsvHasItsManeuverAndVehicleColumnsAlways) {
  BenchJob job;
  job.axis_names = {"mu", "maneuver"};
  BenchResult result;
  BenchRow row;
  row.controller = "pid";
  row.case_label = "mu=0.7 maneuver=gust";
  row.axis_values = {"0.7", "gust"};
  row.maneuver = "lane_keeping_80kph";  // the scenario's name: the axis wins
  result.rows.push_back(row);
  const std::string csv = BenchMetricsCsv(job, result);
  EXPECT_EQ(csv.rfind("controller,case,maneuver,vehicle,mu,seed,status,t_end,e1_max,", 0), 0u)
      << csv;
  const auto rows = ReadCsv(csv);
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_EQ(rows[0].at("maneuver"), "gust");
  EXPECT_EQ(rows[0].at("vehicle"), "");
  EXPECT_EQ(rows[0].at("mu"), "0.7");
  EXPECT_EQ(rows[0].at("status"), "completed");
  // The paper's plant (eq. (81)): no car; its scenario's name is the maneuver.
  const Scenario paper = Shipped("paper_example.json");
  const BenchJob one =
      ParseBenchJob(json{{"name", "paper"},
                         {"scenario", Source("tuning/paper_example.json")},
                         {"controllers", {{{"name", "none"}, {"controller", {{"type", "none"}}}}}}}
                        .dump(),
                    Source("tests/paper_bench.json"));
  BenchOptions o;
  o.plots = false;
  const BenchResult r = RunBench(one, TempDir("paper_bench"), o);
  ASSERT_EQ(r.rows.size(), 1u);
  EXPECT_EQ(r.rows[0].maneuver, paper.name);
  EXPECT_EQ(r.rows[0].vehicle, "");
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

namespace bstune {
namespace {

// Wilcoxon's signed-rank p-value against hand-computed values: ten positive differences
// (W+ = 55, z = 27 / √96.25), and a sample with ties and negatives (W+ = 24, the variance less
// (2³ − 2 + 3³ − 3) / 48).
TEST(Paired, WilcoxonSignedRankMatchesTheNormalApproximationByHand) {
  EXPECT_NEAR(WilcoxonSignedRankP({1, 2, 3, 4, 5, 6, 7, 8, 9, 10}), 0.005921537024148713, 1e-15);
  EXPECT_NEAR(WilcoxonSignedRankP({1, 1, 2, -3, 4, 4, 4, -5, 0}), 0.4383887362031066, 1e-15);
  EXPECT_DOUBLE_EQ(WilcoxonSignedRankP({-1, 1}), 1.0);  // symmetric
  EXPECT_TRUE(std::isnan(WilcoxonSignedRankP({0, 0})));
}

// The bootstrap CI of a mean: seeded (the same twice, another seed another one), a point for a
// constant sample, and 95 % coverage of a normal mean over 400 samples of 50 (within 3.5 σ of
// the binomial spread around the percentile bootstrap's ≈ 94 %).
TEST(Paired, TheBootstrapCiIsSeededAndCoversTheMean) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal(1.0, 2.0);
  std::vector<double> d(50);
  for (double& v : d) v = normal(rng);
  double m, lo, hi, m2, lo2, hi2;
  BootstrapMeanCi(d, 2000, 1, &m, &lo, &hi);
  BootstrapMeanCi(d, 2000, 1, &m2, &lo2, &hi2);
  EXPECT_EQ(lo, lo2);
  EXPECT_EQ(hi, hi2);
  BootstrapMeanCi(d, 2000, 2, &m2, &lo2, &hi2);
  EXPECT_NE(lo, lo2);
  EXPECT_LT(lo, m);
  EXPECT_GT(hi, m);
  BootstrapMeanCi({0.5, 0.5, 0.5}, 100, 1, &m, &lo, &hi);
  EXPECT_EQ(lo, 0.5);
  EXPECT_EQ(hi, 0.5);
  int covered = 0;
  for (int trial = 0; trial < 400; ++trial) {
    for (double& v : d) v = normal(rng);
    BootstrapMeanCi(d, 2000, 100 + trial, &m, &lo, &hi);
    covered += lo <= 1.0 && 1.0 <= hi;
  }
  EXPECT_GE(covered, 360);  // 90 %
  EXPECT_LE(covered, 392);  // 98 %
}

// Paired by case and seed: a controller that is 0.1 m better on every run is "better" with a
// point CI and a win rate of 1; one that is the reference plus symmetric noise is "no difference".
TEST(Paired, ControllersArePairedByCaseAndSeedAndJudgedByTheirCi) {
  BenchResult r;
  r.controllers = {"ref", "better", "same"};
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0.0, 0.05);
  for (int k = 0; k < 40; ++k) {
    for (const char* c : {"ref", "better", "same"}) {
      BenchRow row;
      row.controller = c;
      row.case_label = "case" + std::to_string(k % 20);
      row.seed = static_cast<uint64_t>(k / 20 + 1);
      const double base = 1.0 + 0.01 * k;
      row.metrics.e1_max_abs = c[0] == 'r' ? base : c[0] == 'b' ? base - 0.1 : base + noise(rng);
      r.rows.push_back(row);
    }
  }
  const std::vector<PairedStat> stats = PairedStatistics(r, "ref", "pulse", 2000, 1);
  ASSERT_EQ(stats.size(), 2 * BenchMetrics().size());
  const PairedStat* better = nullptr;
  const PairedStat* same = nullptr;
  for (const PairedStat& s : stats) {
    if (s.metric != std::string("e1_max")) continue;
    (s.controller == "better" ? better : same) = &s;
  }
  ASSERT_TRUE(better && same);
  EXPECT_EQ(better->n, 40);
  EXPECT_NEAR(better->mean_diff, -0.1, 1e-12);
  EXPECT_NEAR(better->ci_high, -0.1, 1e-12);
  EXPECT_EQ(better->win_rate, 1.0);
  EXPECT_LT(better->p_wilcoxon, 1e-6);
  EXPECT_STREQ(PairedVerdict(*better), "better");
  EXPECT_STREQ(PairedVerdict(*same), "no difference at 95 %");
  EXPECT_EQ(same->maneuver, "pulse");
  EXPECT_TRUE(PairedStatistics(r, "absent", "pulse").empty());
  // Below kMinPairsForVerdict pairs no verdict, however clear the difference.
  PairedStat few = *better;
  few.n = kMinPairsForVerdict - 1;
  EXPECT_STREQ(PairedVerdict(few), "too few pairs");
  few.n = kMinPairsForVerdict;
  EXPECT_STREQ(PairedVerdict(few), "better");
}

}  // namespace
}  // namespace bstune

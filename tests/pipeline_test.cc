// End-to-end tests of `bstune pipeline --quick`. The first test writes the reference run; the
// others run the pipeline another way (under load, killed and resumed, on two MPI ranks) and
// compare their outputs with it. ctest runs the first as the fixture `pipeline_quick` of the others
// (tests/CMakeLists.txt), so the reference is run once, not once per test; a test run on its own
// writes the reference itself when it is missing or older than the binary.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "cli_support.h"

namespace bstune {
namespace {

using namespace bstune::testing;
namespace fs = std::filesystem;

const fs::path kReference = BSTUNE_PIPELINE_REFERENCE;
// Written after the reference run succeeds: its wall-clock seconds.
const fs::path kReferenceSeconds = kReference.string() + ".seconds";

std::string InSource() { return "cd " + Source("") + " && "; }

// Runs `pipeline --quick` into kReference from scratch; its log into *log.
bool RunReference(std::string* log) {
  fs::remove(kReferenceSeconds);
  fs::remove_all(kReference);
  const auto t0 = std::chrono::steady_clock::now();
  if (RunCommand(InSource() + Cli() + " pipeline --quick --out " + kReference.string(), log) != 0) {
    return false;
  }
  std::ofstream(kReferenceSeconds)
      << std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() << "\n";
  return true;
}

// The reference run's seconds; runs it first when it is missing or older than the binary.
double Reference() {
  std::error_code ec;
  if (!fs::exists(kReferenceSeconds) ||
      fs::last_write_time(kReferenceSeconds, ec) < fs::last_write_time(Cli(), ec)) {
    std::string log;
    EXPECT_TRUE(RunReference(&log)) << log;
  }
  double seconds = 0.0;
  std::ifstream(kReferenceSeconds) >> seconds;
  return seconds;
}

// The fixture: the reference run, and what it holds.
TEST(PipelineQuick, RunsEndToEndOnTheShortenedConfiguration) {
  const fs::path out = kReference;
  std::string log;
  ASSERT_TRUE(RunReference(&log)) << log;
  for (const char* stage :
       {"[1/5] logs", "[2/5] identify", "[3/5] tune", "[4/5] bench", "[5/5] field"}) {
    EXPECT_NE(log.find(stage), std::string::npos) << stage << "\n" << log;
  }
  for (const char* f : {"logs/ident_60kph.csv", "model/model.json", "model/model_report.md",
                        "tune/lane_keeping_gains.json", "bench/metrics.csv", "bench/report.md",
                        "bench/nominal.png", "report.md"}) {
    EXPECT_TRUE(fs::exists(out / f)) << f;
  }
  const std::string report = ReadFile(out / "report.md");
  EXPECT_NE(report.find("## 4. Benchmark on the truth vehicle"), std::string::npos);
  EXPECT_NE(report.find("| proposed_tuned |"), std::string::npos) << report;
  // The tuned gains of stage 3 are the ones the bench ran.
  const std::string metrics = ReadFile(out / "bench" / "metrics.csv");
  EXPECT_NE(metrics.find("proposed_tuned,"), std::string::npos);
  const auto model = nlohmann::json::parse(ReadFile(out / "model" / "model.json"));
  EXPECT_NEAR(model["physical"]["Cf"].get<double>(), 160000.0, 0.05 * 160000.0);
  // The pipeline estimates the brake lag (the truth vehicle's is 80 ms) and reports it.
  EXPECT_TRUE(model["brake_lag"]["estimated"].get<bool>());
  EXPECT_NEAR(model["brake_lag_s"].get<double>(), 0.08, 0.016);
  EXPECT_NE(report.find("| brake lag [ms] |"), std::string::npos) << report;
  // The default: the model-based jobs behind the vehicle's sensors and the Kalman filter
  // (lane_keeping_tune{,_lqr,_pid,_smc}.json) on the model it identified, and the bench behind the
  // filter.
  for (const char* job : {"lane_keeping_tune", "lane_keeping_tune_lqr", "lane_keeping_tune_pid",
                          "lane_keeping_tune_smc"}) {
    EXPECT_NE(log.find(std::string("tuning ") + job + ": 56 case(s)"), std::string::npos)
        << job << "\n"
        << log;
  }
  EXPECT_NE(log.find("behind the Kalman filter (bench_lane_keeping.json)"), std::string::npos);
  EXPECT_NE(report.find("## 4. Benchmark on the truth vehicle, behind the Kalman filter"),
            std::string::npos)
      << report;
  const auto gains = nlohmann::json::parse(ReadFile(out / "tune" / "lane_keeping_gains.json"));
  EXPECT_EQ(gains["job"]["name"], "lane_keeping_tune");
  EXPECT_NE(
      ReadFile(out / "bench" / "report.md")
          .find("Every controller runs behind the Kalman filter (`estimator.type`: `kalman`)"),
      std::string::npos);
}

// Every core busy with a spinning thread while it lives.
class CpuHog {
 public:
  CpuHog() {
    for (unsigned i = 0; i < std::max(2u, std::thread::hardware_concurrency()); ++i) {
      threads_.emplace_back([this] {
        volatile double x = 1.0;
        while (!stop_.load(std::memory_order_relaxed)) x = x * 1.0000001 + 1e-9;
      });
    }
  }
  ~CpuHog() {
    stop_ = true;
    for (std::thread& t : threads_) t.join();
  }

 private:
  std::atomic<bool> stop_{false};
  std::vector<std::thread> threads_;
};

// The shipped jobs stop on evaluation budgets only: a loaded machine takes longer, and gets the
// same figures.
TEST(PipelineQuickAgain, GivesTheSameFiguresOnALoadedMachine) {
  const double reference = Reference();
  const fs::path dir = TempDir("pipeline_load");
  std::string log;
  double loaded = 0.0;
  {
    const CpuHog hog;
    loaded = Seconds(InSource() + Cli() + " pipeline --quick -q --out " + (dir / "loaded").string(),
                     &log);
  }
  ExpectSameOutputs(
      kReference, dir / "loaded",
      "reference " + std::to_string(reference) + " s, loaded " + std::to_string(loaded) + " s");
}

TEST(PipelineQuickAgain, KilledPartWayResumesToTheSameFigures) {
  const double t_ref = Reference();
  const fs::path dir = TempDir("pipeline_resume");
  const std::string command = Cli() + " pipeline --quick --out " + (dir / "run").string();
  std::string log;
  std::mt19937 random(1);
  double delay = std::uniform_real_distribution<double>(0.3, 0.9)(random) * t_ref;
  // t_ref is one run's time on this machine's load: a run that the load let finish before its
  // kill is killed again, sooner, from scratch (it tests nothing otherwise).
  for (int attempt = 0; attempt < 4; ++attempt) {
    fs::remove_all(dir / "run");
    if (RunCommand(InSource() + "timeout -s KILL " + std::to_string(delay) + " " + command + " -q",
                   &log) != 0)
      break;
    delay *= 0.5;
  }
  ASSERT_EQ(RunCommand(InSource() + command + " --resume", &log), 0) << log;
  EXPECT_NE(log.find("resuming from"), std::string::npos) << "nothing was resumed:\n" << log;
  ExpectSameOutputs(kReference, dir / "run",
                    "killed at " + std::to_string(delay) + " s of " + std::to_string(t_ref));
}

// The pipeline on two ranks of one thread each: logs and model on the leader, the tuning jobs and
// the bench over both ranks; every output file is the one process's (on its default threads) but
// for the timing.
TEST(PipelineQuickAgain, OnTwoMpiRanksWritesTheOneProcessOutputs) {
  BSTUNE_SKIP_WITHOUT_MPI();
  Reference();
  const fs::path dir = TempDir("mpi_pipeline");
  std::string log;
  ASSERT_EQ(RunCommand(InSource() + MpiRun(2) + Cli() + " pipeline --quick -q --threads 1 --out " +
                           (dir / "two").string(),
                       &log),
            0)
      << log;
  ExpectSameOutputs(kReference, dir / "two", "pipeline --quick on 2 ranks");
}

}  // namespace
}  // namespace bstune

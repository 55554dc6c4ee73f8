// Speed of the tuner's cost evaluation over the shipped jobs' scenario sets, and its speed-up with
// threads (the result is identical for any thread count; tests/tune_test.cc checks that).
//   BM_CostEvaluation/paper_example_tune/threads:N   1 case × 2 seeds (+1 clean run), 20 s each
//   BM_CostEvaluation/lane_keeping_tune/threads:N    21 cases (3 speeds × 7 models), 6 s each
//   BM_CostEvaluation/lane_keeping_tune_lqr/threads:1  the same set, the LQR (a Riccati design per
//                                                      case and evaluation)
// items_per_second = cost evaluations per second (wall clock).
#include <benchmark/benchmark.h>

#include <string>

#include "bstune/io/tune_io.h"

namespace {

using namespace bstune;

void BM_CostEvaluation(benchmark::State& state, const std::string& job_name) {
  const TuneJob job = LoadTuneJob(std::string(BSTUNE_SOURCE_DIR) + "/tuning/" + job_name + ".json");
  CostEvaluator ev(job.set, job.cost, static_cast<int>(state.range(0)));
  ev.Normalise(job.start);
  // Alternate two gains sets so nothing is cached between evaluations.
  ControllerSpec a = job.start, b = job.start;
  b.gains.k_s1 *= 0.5;
  bool flip = false;
  for (auto _ : state) {
    const CostBreakdown c = ev.Evaluate(flip ? a : b);
    benchmark::DoNotOptimize(c.total);
    flip = !flip;
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["runs_per_evaluation"] = job.set.runs();
}

BENCHMARK_CAPTURE(BM_CostEvaluation, paper_example_tune, std::string("paper_example_tune"))
    ->Arg(1)
    ->Arg(2)
    ->ArgName("threads")
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_CostEvaluation, lane_keeping_tune, std::string("lane_keeping_tune"))
    ->Arg(1)
    ->Arg(2)
    ->ArgName("threads")
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_CostEvaluation, lane_keeping_tune_lqr, std::string("lane_keeping_tune_lqr"))
    ->Arg(1)
    ->ArgName("threads")
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

}  // namespace

// The controller step and the simulator loop allocate nothing after setup (a counting global
// allocator, as Drake's simulator_limit_malloc_test).
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "bstune/control/backstepping_controller.h"
#include "test_support.h"

// The replacement operators pair malloc with free; GCC cannot see that and warns.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

namespace {
std::atomic<long> g_allocations{0};
std::atomic<bool> g_counting{false};
}  // namespace

void* operator new(std::size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1);
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) { return operator new(size); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

namespace bstune {
namespace {

using namespace bstune::testing;

class CountAllocations {
 public:
  CountAllocations() {
    g_allocations = 0;
    g_counting = true;
  }
  ~CountAllocations() { g_counting = false; }
  long count() const { return g_allocations.load(); }
};

TEST(Allocation, CounterWorks) {
  CountAllocations counter;
  auto* p = new double[3];
  delete[] p;
  EXPECT_EQ(counter.count(), 1);
}

TEST(Allocation, ControllerStepAllocatesNothing) {
  for (const char* name :
       {"paper_example.json", "paper_example_difference.json", "paper_example_levant_ks30.json"}) {
    const Scenario sc = Shipped(name);
    const BacksteppingController c(*sc.model, sc.controller.gains, {});
    BacksteppingController::State st;
    c.Reset(&st);
    BacksteppingController::Output out;
    double x[4] = {0.01, 0.02, 0.0, 0.0};
    double y[4] = {0, 0, 0.8, 0};
    CountAllocations counter;
    for (int k = 0; k < 1000; ++k) {
      x[0] += 1e-5;
      c.Step({k * 1e-3, x, nullptr, nullptr, y}, &st, &out);
    }
    EXPECT_EQ(counter.count(), 0) << name;
  }
}

TEST(Allocation, SimulatorRunAllocatesNothingAfterSetup) {
  for (const char* name :
       {"paper_example.json", "paper_example_levant_ks30.json", "paper_example_noise.json"}) {
    auto j = ShippedJson(name);
    j["timing"]["duration_s"] = 2;
    if (std::string(name).find("levant") != std::string::npos) j["sensors"]["latency_s"] = 0.002;
    const Simulator sim(FromJson(j));
    Simulator::Workspace ws = sim.MakeWorkspace();
    RunResult result;
    {
      CountAllocations counter;
      result = sim.Evaluate(&ws, /*record_trace=*/false);  // a cost evaluation
      EXPECT_EQ(counter.count(), 0) << name << " (cost evaluation)";
    }
    {
      CountAllocations counter;
      sim.Evaluate(&ws, /*record_trace=*/true);  // the trace was allocated in MakeWorkspace
      EXPECT_EQ(counter.count(), 0) << name << " (with trace)";
    }
    EXPECT_EQ(result.status, RunStatus::kCompleted) << name;
  }
  // Continuous mode too, with RK4, the Dormand–Prince pair and the Radau IIA method.
  for (const char* integrator : {"rk4", "dopri5", "radau5"}) {
    auto j = ShippedJson("paper_example.json");
    j["timing"]["mode"] = "continuous";
    j["timing"]["integrator"] = integrator;
    j["timing"]["duration_s"] = 1;
    const Simulator sim(FromJson(j));
    Simulator::Workspace ws = sim.MakeWorkspace();
    CountAllocations counter;
    EXPECT_EQ(sim.Run(&ws, {}).status, RunStatus::kCompleted) << integrator;
    EXPECT_EQ(counter.count(), 0) << "continuous, " << integrator;
  }
}

TEST(Allocation, VehicleRunWithSensorsAllocatesNothing) {
  auto j = ShippedJson("lane_keeping_80kph.json");
  j["plant"]["vehicle"] = Source("tuning/vehicles/c_class_sedan.json");
  j["model"]["vehicle"] = Source("tuning/vehicles/c_class_sedan.json");
  j["sensors"] = {{"type", "vehicle"}, {"seed", 2}, {"camera", {{"dropout_probability", 0.1}}}};
  j["timing"]["duration_s"] = 7;
  j["actuator"]["rate_max"] = 30000.0;
  j["model"]["follow_speed"] = true;  // the controller's model at the measured speed
  // Both estimators: the kinematic observer and the Kalman filter (with dropped frames).
  for (const char* estimator : {"kinematic", "kalman"}) {
    j["estimator"] = {{"type", estimator}};
    const Simulator sim(FromJson(j));
    Simulator::Workspace ws = sim.MakeWorkspace();
    CountAllocations counter;
    const RunResult r = sim.Evaluate(&ws, /*record_trace=*/true);
    EXPECT_EQ(counter.count(), 0) << estimator;
    EXPECT_EQ(r.status, RunStatus::kCompleted) << estimator;
    // A cost evaluation's runs: the first keeps its prefix (the controller starts at 5 s), the
    // second resumes from it.
    RunOptions o;
    o.record_trace = false;
    o.store_u = true;
    o.reuse_prefix = true;
    for (int run = 0; run < 2; ++run) {
      CountAllocations counting;
      EXPECT_EQ(sim.Run(&ws, o).status, RunStatus::kCompleted) << estimator;
      EXPECT_EQ(counting.count(), 0) << estimator << " run " << run;
      EXPECT_TRUE(ws.prefix.valid);
    }
  }
}

TEST(Allocation, DivergingRunAllocatesNothing) {
  auto j = ShippedJson("paper_example_levant.json");
  j["controller"]["gains"]["s2d"] = {{"source", "levant"}, {"L", 100.0}};
  const Simulator sim(FromJson(j));
  Simulator::Workspace ws = sim.MakeWorkspace();
  CountAllocations counter;
  const RunResult r = sim.Run(&ws, {});
  EXPECT_EQ(counter.count(), 0);
  EXPECT_EQ(r.status, RunStatus::kDiverged);
}

}  // namespace
}  // namespace bstune

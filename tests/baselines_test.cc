// The baseline controllers (control_law.h) on the truth vehicle and on the linear model.
#include <gtest/gtest.h>

#include <cmath>

#include "bstune/control/control_law.h"
#include "bstune/io/vehicle_io.h"
#include "bstune/vehicle/vehicle.h"
#include "test_support.h"

namespace bstune {
namespace {

using namespace bstune::testing;
using nlohmann::json;

// lane_keeping_80kph.json (truth vehicle, steering pulse, DBC from 5 s, ±4000 N) with another
// controller block.
json LaneKeeping(const json& controller) {
  json j = ShippedJson("lane_keeping_80kph.json");
  j["plant"]["vehicle"] = j["model"]["vehicle"] = Source("tuning/vehicles/c_class_sedan.json");
  for (auto it = controller.begin(); it != controller.end(); ++it) j["controller"][it.key()] = *it;
  if (controller.contains("params")) j["controller"].erase("gains");
  return j;
}

const json kLqr = {{"type", "lqr"},
                   {"params", {{"q_int", 1000}, {"q", {1e4, 0, 1e4, 0}}, {"r", 6.25e-8}}}};
const json kPid = {{"type", "pid"}, {"params", {{"kp", 2e4}, {"ki", 0}, {"kd", 3e4}}}};
const json kSmc = {{"type", "smc"}, {"params", {{"c", {1, 2, 3}}, {"k", 1}, {"phi", 0.1}}}};

TEST(Baselines, EveryBaselineStabilisesTheNominalLaneKeepingScenario) {
  const SimRun none = Simulate(FromJson(LaneKeeping({{"type", "none"}})));
  const double drift = none.result.metrics.e1_max_abs;
  ASSERT_GT(drift, 1.0);  // without DBC the car leaves the lane by more than a metre
  for (const json& c : {kLqr, kPid, kSmc, json{{"type", "backstepping_no_dob"}},
                        json{{"type", "backstepping_dob_sta"}}}) {
    SCOPED_TRACE(c.dump());
    const SimRun run = Simulate(FromJson(LaneKeeping(c)));
    ASSERT_EQ(run.result.status, RunStatus::kCompleted);
    EXPECT_LT(run.result.metrics.e1_max_abs, 0.15 * drift);
    const std::vector<double> t = run.Col("t"), e1 = run.Col("e1");
    EXPECT_LT(MaxAbsAfter(t, e1, 14.0), 0.03);  // settled at the end
    EXPECT_LE(run.result.metrics.u_max_abs, 4000.0);
  }
}

TEST(Baselines, BacksteppingWithoutObserverHasNoDisturbanceEstimate) {
  const SimRun run = Simulate(FromJson(LaneKeeping({{"type", "backstepping_no_dob"}})));
  const std::vector<double> t = run.Col("t"), d1 = run.Col("d1_hat"), d2 = run.Col("d2_hat");
  EXPECT_EQ(MaxAbsAfter(t, d1, 5.0), 0.0);
  EXPECT_EQ(MaxAbsAfter(t, d2, 5.0), 0.0);
  const SimRun with = Simulate(FromJson(LaneKeeping({{"type", "backstepping_dob_sta"}})));
  EXPECT_GT(MaxAbsAfter(with.Col("t"), with.Col("d2_hat"), 5.0), 0.01);
}

// The linear lateral model as the plant with a constant disturbance d₂ on the yaw row.
json LinearWithDisturbance(const json& controller) {
  json j = {
      {"name", "linear_lqr"},
      {"plant",
       {{"type", "lateral_error"},
        {"vehicle", Source("tuning/vehicles/c_class_sedan.json")},
        {"speed_kmh", 80}}},
      {"disturbances", {{"d2", {{{"type", "constant"}, {"value", 0.5}}}}}},
      {"w", {{{"name", "delta"}, {"signal", 0}}, {{"name", "psi_dot_des"}, {"signal", 0}}}},
      {"controller", controller},
      {"timing", {{"duration_s", 20}, {"controller_period_s", 0.001}, {"plant_substeps", 1}}}};
  return j;
}

TEST(Baselines, LqrIntegralActionRemovesAConstantDisturbance) {
  const SimRun run = Simulate(FromJson(LinearWithDisturbance(kLqr)));
  ASSERT_EQ(run.result.status, RunStatus::kCompleted);
  const std::vector<double> t = run.Col("t"), e1 = run.Col("e1"), u = run.Col("u");
  EXPECT_GT(MaxAbsAfter(t, e1, 0.0), 1e-3);   // the disturbance moved the car
  EXPECT_LT(MaxAbsAfter(t, e1, 18.0), 1e-4);  // and the integral brought it back
  // In steady state F_bs cancels d₂: b_F4 u = −d₂.
  const VehicleParams v = LoadVehicle(Source("tuning/vehicles/c_class_sedan.json"));
  const double b_F4 = v.tw / (2 * v.Iz);
  EXPECT_NEAR(u.back(), -0.5 / b_F4, 0.01 * 0.5 / b_F4);
  // With no weight on ∫e₁ the integrator stays marginal: no stabilising LQR, said so.
  json p = kLqr;
  p["params"]["q_int"] = 0;
  EXPECT_THROW(Simulator{FromJson(LinearWithDisturbance(p))}, ConfigError);
}

TEST(Baselines, SmcReachesItsBoundaryLayer) {
  json c = kSmc;
  const SimRun run = Simulate(FromJson(LinearWithDisturbance(c)));
  ASSERT_EQ(run.result.status, RunStatus::kCompleted);
  // s is the SMC's own diagnostic, the trace's column "s" (its s1 column is the proposed
  // controller's and NaN here); with k = 1 > |d₂| = 0.5 it enters |s| ≤ φ and stays.
  EXPECT_LE(MaxAbsAfter(run.Col("t"), run.Col("s"), 2.0), 0.1);
  EXPECT_TRUE(std::isnan(run.Col("s1").back()));
}

TEST(Baselines, ErrorsNameTheField) {
  auto message = [](const json& j) {
    try {
      Simulator sim(FromJson(j));
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  json c = kLqr;
  c["params"]["q"] = {1, 2};
  EXPECT_NE(message(LaneKeeping(c)).find("controller.params.q: needs 4 entries"), std::string::npos)
      << message(LaneKeeping(c));
  c = kSmc;
  c["params"]["k"] = -1;
  EXPECT_NE(message(LaneKeeping(c)).find("controller.params.k: must be finite and > 0"),
            std::string::npos)
      << message(LaneKeeping(c));
  c = {{"type", "lqr"}};
  EXPECT_NE(message(LaneKeeping(c)).find("controller.params: missing"), std::string::npos)
      << message(LaneKeeping(c));
  json cont = LinearWithDisturbance(kPid);
  cont["timing"]["mode"] = "continuous";
  EXPECT_NE(message(cont).find("continuous"), std::string::npos) << message(cont);
}

}  // namespace
}  // namespace bstune

// The vehicle in the loop: camera geometry, derived measurements, the paper's lane-keeping
// scenario with and without DBC, and maneuver logs.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <numbers>
#include <tuple>

#include "bstune/io/trace_io.h"
#include "bstune/vehicle/sensors.h"
#include "test_support.h"

namespace bstune {
namespace {

using namespace bstune::testing;

TEST(Camera, StraightLaneIsExact) {
  // The lane centre seen from a car 0.4 m left of it, yawed 3° to the left: a straight line
  // through (0, −0.4/cos 3°) with slope −tan 3°.
  const double e_psi = 3 * std::numbers::pi / 180;
  const auto c = LaneCameraCoefficients(0.4, e_psi, 0.0, 0.0);
  EXPECT_NEAR(c[0], -0.4 / std::cos(e_psi), 1e-15);
  EXPECT_NEAR(c[1], -std::tan(e_psi), 1e-15);
  EXPECT_EQ(c[2], 0.0);
  EXPECT_EQ(c[3], 0.0);
  // Check against geometry: a lane point at arc length σ is at (σ, −0.4) in the lane frame;
  // in the vehicle frame (rotated by e_ψ) it lies on y = c0 + c1 x.
  for (double sigma : {-5.0, 10.0, 40.0}) {
    const double px = sigma, py = -0.4;
    const double vx = std::cos(e_psi) * px + std::sin(e_psi) * py;
    const double vy = -std::sin(e_psi) * px + std::cos(e_psi) * py;
    EXPECT_NEAR(vy, c[0] + c[1] * vx, 1e-12);
  }
}

TEST(Camera, CircularLaneCurvatureAndRate) {
  // On the centre of a circle of radius 250 m, aligned: y = R − sqrt(R² − x²) = x²/(2R) + O(x⁴).
  const double R = 250;
  const auto c = LaneCameraCoefficients(0.0, 0.0, 1 / R, 0.0);
  EXPECT_DOUBLE_EQ(c[0], 0.0);
  EXPECT_DOUBLE_EQ(c[1], 0.0);
  EXPECT_DOUBLE_EQ(c[2], 1 / (2 * R));
  for (double x : {5.0, 15.0}) {
    // The cubic fit misses the quartic term x⁴/(8R³) of the circle, nothing else.
    const double quartic = x * x * x * x / (8 * R * R * R);
    EXPECT_NEAR(c[2] * x * x + quartic, R - std::sqrt(R * R - x * x), 0.1 * quartic);
  }
  // A clothoid (κ = κ' s): y ≈ κ' x³/6.
  EXPECT_DOUBLE_EQ(LaneCameraCoefficients(0.0, 0.0, 0.0, 1e-4)[3], 1e-4 / 6);
}

// The paper's scenario: DBC holds the car in its lane, without it the car leaves by ~1.1 m.
TEST(LaneKeeping, DbcKeepsTheCarNearTheLaneCentre) {
  const SimRun without = Simulate(Shipped("lane_keeping_80kph_no_dbc.json"));
  const SimRun with = Simulate(Shipped("lane_keeping_80kph.json"));
  ASSERT_EQ(without.result.status, RunStatus::kCompleted);
  ASSERT_EQ(with.result.status, RunStatus::kCompleted);
  EXPECT_NEAR(without.result.metrics.e1_max_abs, 1.1, 0.1);  // Fig. 8, case 2
  EXPECT_LT(with.result.metrics.e1_max_abs, 0.05 * without.result.metrics.e1_max_abs);
  EXPECT_LT(with.result.metrics.e1_max_abs, 0.02);
  // Yaw-rate error e₄ stays near zero as well (the paper's remark on e₄).
  EXPECT_LT(MaxAbsAfter(with.Col("t"), with.Col("x4"), 5.0), 0.05);
  // Differential braking slows the car; without it the speed holds.
  const auto vx = with.Col("vx"), vx0 = without.Col("vx");
  EXPECT_LT(vx.back(), vx0.back() - 0.2);
  EXPECT_NEAR(vx0.back(), 80 / 3.6, 0.05);
  // Before the DBC switches on at 5 s the input is zero.
  const auto t = with.Col("t"), u = with.Col("u");
  for (size_t k = 0; k < t.size() && t[k] < 5.0 - 1e-9; ++k) ASSERT_EQ(u[k], 0.0);
}

// A banked road pushes the car down-slope; the DOB sees it as a disturbance and the DBC holds the
// lane (the paper's Fig. 9 remark on the bank angle).
TEST(LaneKeeping, BankAngleIsEstimatedAndRejected) {
  auto j = ShippedJson("lane_keeping_80kph.json");
  j["plant"]["vehicle"] = Source("tuning/vehicles/c_class_sedan.json");
  j["model"]["vehicle"] = Source("tuning/vehicles/c_class_sedan.json");
  j["plant"]["road"] = {
      {"bank", {{{"type", "smooth_step"}, {"start", 6.0}, {"end", 7.0}, {"value", 0.03}}}}};
  j["w"][0]["signal"] = 0.0;
  const SimRun with = Simulate(FromJson(j));
  j["controller"] = {{"type", "none"}};
  const SimRun without = Simulate(FromJson(j));
  const auto t = with.Col("t");
  EXPECT_LT(without.Col("x1").back(), -1.0);  // drifts to the right (down-slope)
  // A transient of ~8 cm while the bank comes in, then the integral action removes it.
  EXPECT_LT(MaxAbsAfter(t, with.Col("x1"), 5.0), 0.12);
  EXPECT_LT(MaxAbsAfter(t, with.Col("x1"), 14.0), 0.02);
  // The observers take the bank's lateral pull as a steady disturbance.
  const auto d1 = with.Col("d1_hat"), d2 = with.Col("d2_hat");
  EXPECT_GT(std::abs(d1.back()) + std::abs(d2.back()), 0.05);
}

// The lane-keeping scenario with the sensors' default noise, a controller and an estimator.
nlohmann::json NoisyLaneKeeping(const nlohmann::json& controller, const std::string& estimator,
                                uint64_t seed) {
  auto j = ShippedJson("lane_keeping_80kph.json");
  j["plant"]["vehicle"] = Source("tuning/vehicles/c_class_sedan.json");
  j["model"]["vehicle"] = Source("tuning/vehicles/c_class_sedan.json");
  j["sensors"] = {{"type", "vehicle"}, {"noise", true}, {"seed", seed}};
  j["estimator"] = {{"type", estimator}};
  j["controller"] = controller;
  j["timing"]["duration_s"] = 10.0;
  return j;
}

// Issue 14: the model-based estimator cuts every controller's noise path, on the same noise.
TEST(Estimator, KalmanLowersEveryControllersNoiseAmplification) {
  // σ = (4, 2.8) with the paper's other gains (lane_keeping_80kph.json), with and without DOB.
  const nlohmann::json gains = ShippedJson("lane_keeping_80kph.json")["controller"]["gains"];
  const nlohmann::json controllers[] = {
      {{"type", "backstepping_dob_sta"}, {"start_s", 5}, {"gains", gains}},
      {{"type", "backstepping_no_dob"}, {"start_s", 5}, {"gains", gains}},
      {{"type", "lqr"},
       {"start_s", 5},
       {"params", {{"q_int", 1000}, {"q", {10000, 0, 10000, 0}}, {"r", 6.25e-8}}}},
      {{"type", "pid"}, {"start_s", 5}, {"params", {{"kp", 20000}, {"ki", 0}, {"kd", 30000}}}},
      {{"type", "smc"}, {"start_s", 5}, {"params", {{"c", {1, 2, 3}}, {"k", 1}, {"phi", 0.1}}}},
  };
  for (const auto& c : controllers) {
    double kinematic_sum = 0.0, kalman_sum = 0.0;
    for (uint64_t seed : {1u, 7u, 13u}) {
      const SimRun kinematic = Simulate(FromJson(NoisyLaneKeeping(c, "kinematic", seed)));
      const SimRun kalman = Simulate(FromJson(NoisyLaneKeeping(c, "kalman", seed)));
      ASSERT_EQ(kinematic.result.status, RunStatus::kCompleted) << c["type"];
      ASSERT_EQ(kalman.result.status, RunStatus::kCompleted) << c["type"];
      const Metrics& a = kinematic.result.metrics;
      const Metrics& b = kalman.result.metrics;
      // The same sensors and seeds: the same injected noise.
      EXPECT_DOUBLE_EQ(a.noise_rms, b.noise_rms) << c["type"];
      kinematic_sum += a.noise_amplification;
      kalman_sum += b.noise_amplification;
      if (c["type"] == "backstepping_dob_sta") {
        // The proposed controller's chatter: the model-based ṡ₂d no longer differentiates the
        // steering sensor's noise (measured: TV 8e6 → 3e5 N over 10 s).
        EXPECT_LT(b.u_total_variation, 0.2 * a.u_total_variation) << "seed " << seed;
        EXPECT_LT(b.noise_amplification, 0.5 * a.noise_amplification) << "seed " << seed;
      }
    }
    // The mean over the seeds: a switching controller's (the SMC's) amplification varies 1.5×
    // from seed to seed.
    EXPECT_LT(kalman_sum, kinematic_sum) << c["type"];
  }
}

// The filter's estimates against the truth vehicle's (x1 … x4 are the true e₁ … e₄).
TEST(Estimator, KalmanEstimatesAreCloserToTheTruthThanTheKinematicObserver) {
  double rms[2][4] = {};
  int idx = 0;
  for (const std::string est : {"kinematic", "kalman"}) {
    auto j = NoisyLaneKeeping(ShippedJson("lane_keeping_80kph.json")["controller"], est, 3);
    const SimRun run = Simulate(FromJson(j));
    ASSERT_EQ(run.result.status, RunStatus::kCompleted);
    const auto t = run.Col("t");
    for (int i = 0; i < 4; ++i) {
      const auto truth = run.Col("x" + std::to_string(i + 1));
      const auto meas = run.Col("x" + std::to_string(i + 1) + "_meas");
      double sum = 0.0;
      int count = 0;
      for (size_t k = 0; k < t.size(); ++k) {
        if (t[k] < 2.0) continue;
        sum += (meas[k] - truth[k]) * (meas[k] - truth[k]);
        ++count;
      }
      rms[idx][i] = std::sqrt(sum / count);
    }
    ++idx;
  }
  // e₁, e₂, e₃ markedly closer; e₄ closer (docs/estimation.md has the measured ratios).
  for (int i = 0; i < 3; ++i) EXPECT_LT(rms[1][i], 0.7 * rms[0][i]) << "e" << i + 1;
  EXPECT_LT(rms[1][3], rms[0][3]) << "e4";
}

TEST(Estimator, InvalidBlocksNameTheField) {
  auto j = NoisyLaneKeeping(ShippedJson("lane_keeping_80kph.json")["controller"], "kalman", 1);
  j["estimator"]["q_scale"] = -1;
  ExpectConfigError([&] { FromJson(j); }, "estimator.q_scale");
  j["estimator"] = {{"type", "luenberger"}};
  ExpectConfigError([&] { FromJson(j); }, "estimator.type");
  j["estimator"] = {{"type", "kalman"}, {"gain", 1}};
  ExpectConfigError([&] { FromJson(j); }, "estimator.gain");
  j["estimator"] = {{"type", "kalman"}, {"process_noise", {{"d1", -1}}}};
  ExpectConfigError([&] { FromJson(j); }, "estimator.process_noise.d1");
  // Not on a plant without the vehicle's sensors.
  auto p = ShippedJson("paper_example.json");
  p["estimator"] = {{"type", "kalman"}};
  ExpectConfigError([&] { FromJson(p); }, "estimator.type");
}

// Issue 14: a gain schedule with one point is the fixed gains, bit for bit (the vehicle with its
// sensors' noise behind the Kalman filter, so the measured speed varies); one that varies with
// speed changes the run; the JSON round-trips.
TEST(GainSchedule, OnePointEqualsFixedGainsBitForBit) {
  auto fixed = NoisyLaneKeeping(ShippedJson("lane_keeping_80kph.json")["controller"], "kalman", 4);
  fixed["controller"]["gains"]["k_s1"] = 7.0;
  fixed["controller"]["gains"]["sigma"] = {3.0, 2.5};
  auto scheduled =
      NoisyLaneKeeping(ShippedJson("lane_keeping_80kph.json")["controller"], "kalman", 4);
  scheduled["controller"]["gains"]["schedule"] = {
      {"speed_kmh", {80}}, {"k_s1", {7.0}}, {"sigma", {{3.0, 2.5}}}};
  const SimRun a = Simulate(FromJson(fixed));
  const SimRun b = Simulate(FromJson(scheduled));
  ASSERT_EQ(a.result.status, RunStatus::kCompleted);
  const auto ua = a.Col("u"), ub = b.Col("u"), xa = a.Col("x1"), xb = b.Col("x1");
  ASSERT_EQ(ua.size(), ub.size());
  for (size_t k = 0; k < ua.size(); ++k) {
    ASSERT_EQ(ua[k], ub[k]) << k;
    ASSERT_EQ(xa[k], xb[k]) << k;
  }
  // Two points: the gains follow the measured speed, and the run differs.
  scheduled["controller"]["gains"]["schedule"] = {
      {"speed_kmh", {60, 100}}, {"k_s1", {3.0, 11.0}}, {"sigma", {{3.0, 2.5}, {3.0, 2.5}}}};
  const Scenario sc = FromJson(scheduled);
  ASSERT_EQ(sc.controller.gains.schedule.size(), 2u);
  EXPECT_NEAR(sc.controller.gains.AtSpeed(80 / 3.6).k_s1, 7.0, 1e-12);
  const SimRun c = Simulate(FromJson(scheduled));
  ASSERT_EQ(c.result.status, RunStatus::kCompleted);
  EXPECT_NE(c.result.metrics.u_rms, a.result.metrics.u_rms);
  // The car slows as it brakes: below 80 km/h the schedule's k_s1 is below 7, so the run is
  // not the fixed one but close to it.
  EXPECT_NEAR(c.result.metrics.e1_max_abs, a.result.metrics.e1_max_abs,
              0.5 * a.result.metrics.e1_max_abs);
  const std::string json = GainsToJson(sc.controller.gains, -1);
  EXPECT_NE(json.find("\"schedule\""), std::string::npos) << json;
  // Errors name the field.
  scheduled["controller"]["gains"]["schedule"]["k_s1"] = {3.0};
  ExpectConfigError([&] { FromJson(scheduled); }, "controller.gains.schedule.k_s1");
  scheduled["controller"]["gains"]["schedule"]["k_s1"] = {3.0, -1.0};
  ExpectConfigError([&] { FromJson(scheduled); }, "schedule.k_s1");
}

// Without a speed sensor (the linear lateral-model plant of the tuning jobs) the schedule holds
// at the model's speed.
TEST(GainSchedule, WithoutASpeedSensorTheModelsSpeedHolds) {
  auto fixed = ShippedJson("lane_keeping_model_80kph.json");
  fixed["plant"]["file"] = fixed["model"]["file"] = Source("data/c_class_sedan_model.json");
  fixed["timing"]["plant_substeps"] = 1;
  auto scheduled = fixed;
  fixed["controller"]["gains"]["k_s1"] = 5.0;
  scheduled["controller"]["gains"]["k_s1"] = 1.0;  // only the schedule gives 5 at 80 km/h
  scheduled["controller"]["gains"]["schedule"] = {{"speed_kmh", {60, 100}}, {"k_s1", {4.0, 6.0}}};
  const SimRun a = Simulate(FromJson(fixed));
  const SimRun b = Simulate(FromJson(scheduled));
  const auto ua = a.Col("u"), ub = b.Col("u");
  ASSERT_EQ(ua.size(), ub.size());
  double diff = 0.0, scale = 0.0;
  for (size_t k = 0; k < ua.size(); ++k) {
    diff = std::max(diff, std::abs(ua[k] - ub[k]));
    scale = std::max(scale, std::abs(ua[k]));
  }
  EXPECT_LT(diff, 1e-9 * scale);
  EXPECT_GT(scale, 100.0);
}

TEST(LaneKeeping, ThePrintedVehicleGainsSaturateTheBrakes) {
  // ERRATA 9 and README: σ₀ = 1e6, σ₁ = 200 as printed cannot be what the paper ran.
  const SimRun run = Simulate(Shipped("lane_keeping_80kph_paper_gains.json"));
  EXPECT_GT(run.result.metrics.e1_max_abs, 1.0);
  EXPECT_GT(run.result.metrics.u_rms, 0.99 * 4000);
}

TEST(Sensors, NoiselessMeasurementsFollowTheTruth) {
  const SimRun run = Simulate(Shipped("lane_keeping_80kph_no_dbc.json"));
  const auto t = run.Col("t");
  for (int i = 1; i <= 4; ++i) {
    const auto truth = run.Col("x" + std::to_string(i));
    const auto meas = run.Col("x" + std::to_string(i) + "_meas");
    double worst = 0, scale = 0;
    for (size_t k = 0; k < t.size(); ++k) {
      if (t[k] < 1.0) continue;  // the observer's first frames
      worst = std::max(worst, std::abs(truth[k] - meas[k]));
      scale = std::max(scale, std::abs(truth[k]));
    }
    // The observer reproduces e₁ … e₄ to a few percent of their range through the camera's
    // 20 Hz frames and 50 ms latency.
    EXPECT_LT(worst, 0.05 * scale + 1e-3) << "e" << i;
  }
  // The camera's c₀ is −e₁ (on a straight lane, to first order).
  const auto c0 = run.Col("c0");
  const auto e1 = run.Col("x1");
  EXPECT_NEAR(c0.back(), -e1[e1.size() - 51], 0.01);  // delivered 50 ms late
}

TEST(Sensors, NoiseAndDropoutsAreSeededAndBounded) {
  auto j = ShippedJson("lane_keeping_80kph_no_dbc.json");
  j["plant"]["vehicle"] = Source("tuning/vehicles/c_class_sedan.json");
  j["sensors"] = {{"type", "vehicle"}, {"seed", 4}, {"camera", {{"dropout_probability", 0.2}}}};
  const SimRun a = Simulate(FromJson(j));
  const SimRun b = Simulate(FromJson(j));
  ASSERT_EQ(a.trace().rows(), b.trace().rows());
  for (int k = 0; k < a.trace().rows(); k += 7) {
    for (int c = 0; c < a.trace().cols(); ++c) {
      const double va = a.trace()(k, c), vb = b.trace()(k, c);
      ASSERT_TRUE(va == vb || (std::isnan(va) && std::isnan(vb))) << k << " " << c;
    }
  }
  const auto e1 = a.Col("x1"), e1m = a.Col("x1_meas");
  double worst = 0;
  for (size_t k = 1000; k < e1.size(); ++k) worst = std::max(worst, std::abs(e1[k] - e1m[k]));
  EXPECT_LT(worst, 0.15);  // camera noise 2 cm, dropouts 20 %
  EXPECT_GT(worst, 0.005);
  j["sensors"]["seed"] = 5;
  const SimRun c = Simulate(FromJson(j));
  EXPECT_NE(c.Col("x1_meas")[5000], e1m[5000]);
}

TEST(Maneuver, LogHasTheSchemaAndIsReproducible) {
  const Maneuver m = LoadManeuver(Source("tuning/maneuvers/paper_lane_change_80kph.json"));
  const Simulator sim(m.scenario);
  auto ws = sim.MakeWorkspace();
  ASSERT_EQ(sim.Run(&ws, {}).status, RunStatus::kCompleted);
  const std::string log = ManeuverLogCsv(m, ws.trace);
  auto ws2 = sim.MakeWorkspace();
  sim.Run(&ws2, {});
  EXPECT_EQ(log, ManeuverLogCsv(m, ws2.trace));
  // Header: comments, then the DESIGN columns.
  const size_t header = log.find("\nt,");
  ASSERT_NE(header, std::string::npos);
  const std::string columns = log.substr(header + 1, log.find('\n', header + 1) - header - 1);
  EXPECT_EQ(
      columns.rfind("t,vx,delta,psi_dot_des,F_bs,e1,e2,e3,e4,e1_true,e2_true,e3_true,e4_true", 0),
      0u);
  EXPECT_EQ(log.rfind("# bstune", 0), 0u);
  // 100 Hz over 15 s (less the first 50 ms before the first camera frame).
  EXPECT_NEAR(static_cast<double>(std::count(log.begin(), log.end(), '\n')), 1505, 3);
}

TEST(Maneuver, IdentificationDrivesHoldSpeedAndLane) {
  for (const char* name : {"ident_60kph.json", "ident_120kph.json"}) {
    const Maneuver m = LoadManeuver(Source(std::string("tuning/maneuvers/") + name));
    const Simulator sim(m.scenario);
    auto ws = sim.MakeWorkspace();
    ASSERT_EQ(sim.Run(&ws, {}).status, RunStatus::kCompleted) << name;
    const auto vx = ws.trace.ColumnValues("vx");
    const auto e1 = ws.trace.ColumnValues("x1");
    const auto u = ws.trace.ColumnValues("u");
    const double v0 = m.speed_kmh / 3.6;
    for (double v : vx) ASSERT_NEAR(v, v0, 0.1 * v0) << name;
    for (double e : e1) ASSERT_LT(std::abs(e), 8.0) << name;
    EXPECT_GT(*std::max_element(u.begin(), u.end()), 500.0) << "brake pulses";
    EXPECT_LT(*std::min_element(u.begin(), u.end()), -500.0);
  }
}

TEST(Maneuver, BadFileNamesTheField) {
  try {
    ParseManeuver(R"({"vehicle": "x.json", "speed_kmh": 80, "duration_s": 5})", "m.json");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("x.json"), std::string::npos) << e.what();
  }
  const std::string vehicle = Source("tuning/vehicles/c_class_sedan.json");
  try {
    ParseManeuver(
        R"({"vehicle": ")" + vehicle +
            R"(", "speed_kmh": 80, "duration_s": 5, "steering_wheel": [{"type": "chirp", "amplitude": 1, "start": 0, "end": 5, "f0_hz": 1}]})",
        "m.json");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("m.json: steering_wheel[0].f1_hz: missing"),
              std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace bstune

namespace bstune {
namespace {

using namespace bstune::testing;

// Issue 14 (2a): with follow_speed the controller's model is eq. (83) at the measured speed, so
// the speed the model block names hardly matters: the car at 120 km/h with the model held at 80
// or at 120 km/h runs nearly alike when both follow the speed, and apart when neither does.
TEST(ModelFamily, FollowingTheSpeedMakesTheModelsNominalSpeedMatterLittle) {
  auto run = [](double model_kmh, bool follow) {
    auto j = NoisyLaneKeeping(ShippedJson("lane_keeping_80kph.json")["controller"], "kalman", 1);
    j["sensors"]["noise"] = false;
    j["plant"]["speed_kmh"] = 120;
    j["model"]["speed_kmh"] = model_kmh;
    if (follow) j["model"]["follow_speed"] = true;
    const SimRun r = Simulate(FromJson(j));
    EXPECT_EQ(r.result.status, RunStatus::kCompleted);
    return r.result.metrics;
  };
  const Metrics held80 = run(80, false), held120 = run(120, false);
  const Metrics follow80 = run(80, true), follow120 = run(120, true);
  EXPECT_GT(std::abs(held80.u_rms - held120.u_rms), 40.0);  // the model's speed matters
  EXPECT_LT(std::abs(follow80.u_rms - follow120.u_rms),
            0.2 * std::abs(held80.u_rms - held120.u_rms));
  EXPECT_LT(std::abs(follow80.e1_rms - follow120.e1_rms),
            0.5 * std::abs(held80.e1_rms - held120.e1_rms));
  // Held at the plant's speed, following changes the run only through the speed the car loses.
  EXPECT_NE(follow120.u_rms, held120.u_rms);
}

TEST(ModelFamily, FollowSpeedNeedsAMeasuredSpeedAndALateralModel) {
  auto j = NoisyLaneKeeping(ShippedJson("lane_keeping_80kph.json")["controller"], "kalman", 1);
  j["model"] = {{"follow_speed", true}};  // the plant's vehicle at its speed
  EXPECT_NE(FromJson(j).model_family, nullptr);
  j["model"] = {{"follow_speed", true}, {"speed", 3}};
  ExpectConfigError([&] { FromJson(j); }, "model.speed");
  auto m = ShippedJson("lane_keeping_model_80kph.json");
  m["plant"]["file"] = Source("data/c_class_sedan_model.json");
  m["model"] = m["plant"];
  m["model"]["follow_speed"] = true;
  ExpectConfigError([&] { FromJson(m); }, "model.follow_speed");  // plain sensors: no speed
  // The model plant read by the vehicle's sensors has a speed sensor (the braked plant's speed).
  m["sensors"] = {{"type", "vehicle"}};
  m["plant"]["slows_under_braking"] = true;
  EXPECT_NE(FromJson(m).model_family, nullptr);
}

}  // namespace
}  // namespace bstune

namespace bstune {
namespace {

using namespace bstune::testing;

nlohmann::json ModelPlantWithVehicleSensors(const std::string& estimator, bool noise) {
  auto j = ShippedJson("lane_keeping_model_80kph.json");
  j["plant"]["file"] = j["model"]["file"] = Source("data/c_class_sedan_model.json");
  j["timing"]["plant_substeps"] = 1;
  j["sensors"] = {{"type", "vehicle"}, {"noise", noise}, {"seed", 5}};
  j["estimator"] = {{"type", estimator}};
  j["w"][1]["signal"] = 0.02;  // a curve: ψ̇_des = 0.02 rad/s
  return j;
}

// Issue 14 (4): a lateral_error plant measured by the vehicle's sensors, as the truth vehicle is:
// noiseless, every reading is the model's quantity (the camera's pose and curvature, r = e₄ +
// ψ̇_des, a_y = ė₂ + v ψ̇_des, v_x); with noise, the Kalman filter cuts the controller's noise path
// against the kinematic observer on the same noise, as it does on the truth vehicle.
TEST(ModelPlantSensors, TheVehiclesSensorsReadTheLateralModelAndTheFilterRunsOnIt) {
  const Scenario sc = FromJson(ModelPlantWithVehicleSensors("kinematic", false));
  ASSERT_NE(sc.measurement, nullptr);
  const SimRun clean = Simulate(FromJson(ModelPlantWithVehicleSensors("kinematic", false)));
  ASSERT_EQ(clean.result.status, RunStatus::kCompleted);
  const auto x1 = clean.Col("x1"), x2 = clean.Col("x2"), x4 = clean.Col("x4");
  const auto c0 = clean.Col("c0"), c2 = clean.Col("c2"), r = clean.Col("yaw_rate_meas");
  const auto vx = clean.Col("vx_meas"), ay = clean.Col("ay_meas");
  const double v = sc.model_speed_mps;
  ASSERT_GT(v, 20.0);
  const double T = sc.timing.controller_period_s;
  for (size_t k = 100; k + 1 < x1.size(); k += 97) {
    EXPECT_NEAR(r[k], x4[k] + 0.02, 1e-12) << k;
    EXPECT_EQ(vx[k], v);
    // ė₂ by a central difference of the plant's e₂ (the trace's rows are controller samples).
    const double e2_dot = (x2[k + 1] - x2[k - 1]) / (2 * T);
    EXPECT_NEAR(ay[k], e2_dot + v * 0.02, 2e-3 * (1 + std::abs(ay[k]))) << k;
  }
  // The frame delivered last shows the pose at its capture (every 50th sample, 50 samples late)
  // and κ = ψ̇_des / v.
  const auto x3 = clean.Col("x3");
  const size_t last = x1.size() - 1, capture = (last - 50) / 50 * 50;
  EXPECT_NEAR(c2[last], 0.02 / v / 2.0, 1e-8);
  EXPECT_NEAR(-c0[last], x1[capture] / std::cos(x3[capture]), 1e-12);

  // With noise: the filter lowers the proposed controller's noise amplification and chatter.
  const SimRun kinematic = Simulate(FromJson(ModelPlantWithVehicleSensors("kinematic", true)));
  const SimRun kalman = Simulate(FromJson(ModelPlantWithVehicleSensors("kalman", true)));
  ASSERT_EQ(kinematic.result.status, RunStatus::kCompleted);
  ASSERT_EQ(kalman.result.status, RunStatus::kCompleted);
  EXPECT_DOUBLE_EQ(kinematic.result.metrics.noise_rms, kalman.result.metrics.noise_rms);
  EXPECT_LT(kalman.result.metrics.noise_amplification,
            0.5 * kinematic.result.metrics.noise_amplification);
  EXPECT_LT(kalman.result.metrics.u_total_variation, kinematic.result.metrics.u_total_variation);
}

// Issue 14 (4): the lateral error plant that the brakes slow down. At its model's speed it is the
// fixed-speed plant; at another speed its coefficients are the grey-box model's there (the 1/v_x
// law is exact for a vehicle's coefficients); its speed falls by the applied brake impulse over
// the mass; the vehicle's sensors read that speed; unbraked, a run is the fixed-speed plant's.
TEST(BrakingLateralPlant, IsTheLateralModelAtItsSpeedAndTheBrakesSlowIt) {
  auto j = ModelPlantWithVehicleSensors("kalman", false);
  j["plant"]["slows_under_braking"] = true;
  const Scenario sc = FromJson(j);
  const auto* plant = dynamic_cast<const BrakingLateralPlant*>(sc.plant.get());
  ASSERT_NE(plant, nullptr);
  ASSERT_EQ(plant->num_states(), 5);
  const double v0 = 80.0 / 3.6;
  EXPECT_DOUBLE_EQ(sc.x0[4], v0);
  const double m = plant->mass_kg();
  EXPECT_GT(m, 1000.0);
  auto fixed_at = [&](double kmh) {
    auto f = ModelPlantWithVehicleSensors("kalman", false);
    f["plant"]["speed_kmh"] = kmh;
    return FromJson(f);
  };
  const Scenario at80 = fixed_at(80.0), at40 = fixed_at(40.0);
  const double x[5] = {0.3, -0.2, 0.01, 0.05, v0};
  const double w[2] = {0.004, 0.02};
  for (double u : {0.0, 1500.0, -3000.0}) {
    SCOPED_TRACE(u);
    double a[5], b[5];
    plant->Derivative(0.0, x, u, w, a);
    at80.plant->Derivative(0.0, x, u, w, b);
    for (int i = 0; i < 4; ++i) EXPECT_NEAR(a[i], b[i], 1e-12 * (1.0 + std::abs(b[i]))) << i;
    EXPECT_DOUBLE_EQ(a[4], -std::abs(u) / m);
    double half[5] = {x[0], x[1], x[2], x[3], v0 / 2.0};
    plant->Derivative(0.0, half, u, w, a);
    at40.plant->Derivative(0.0, half, u, w, b);
    for (int i = 0; i < 4; ++i) EXPECT_NEAR(a[i], b[i], 1e-12 * (1.0 + std::abs(b[i]))) << i;
    half[4] = 0.0;  // stopped: no more deceleration, the coefficients held at kMinSpeed
    plant->Derivative(0.0, half, u, w, a);
    EXPECT_EQ(a[4], 0.0);
    EXPECT_TRUE(std::isfinite(a[1]) && std::isfinite(a[3]));
  }

  // Braked: a 2 s pulse of 2 kN through the actuator's lag, no controller.
  auto braked = j;
  braked["controller"] = {{"type", "none"}};
  braked["open_loop_input"] = {{{"type", "step"}, {"time", 1.0}, {"value", 2000}},
                               {{"type", "step"}, {"time", 3.0}, {"value", -2000}}};
  const SimRun run = Simulate(FromJson(braked), false);
  ASSERT_EQ(run.result.status, RunStatus::kCompleted);
  const auto vx = run.Col("plant_vx"), vx_meas = run.Col("vx_meas"), ua = run.Col("u_applied");
  const double T = sc.timing.controller_period_s;
  double impulse = 0.0;  // ∫|F| dt of the applied force, trapezoidal on the samples
  for (size_t k = 0; k + 1 < ua.size(); ++k) impulse += 0.5 * T * (ua[k] + ua[k + 1]);
  EXPECT_NEAR(v0 - vx.back(), impulse / m, 2e-3 * impulse / m);
  EXPECT_NEAR(impulse, 4000.0, 10.0);
  for (size_t k = 0; k < vx.size(); k += 211) EXPECT_EQ(vx_meas[k], vx[k]) << k;
  EXPECT_LT(vx.back(), v0 - 2.0);

  // Unbraked it is the fixed-speed plant, to rounding.
  auto coast = j;
  coast["controller"] = {{"type", "none"}};
  auto coast_fixed = coast;
  coast_fixed["plant"].erase("slows_under_braking");
  const SimRun a = Simulate(FromJson(coast), false), b = Simulate(FromJson(coast_fixed), false);
  const auto e1a = a.Col("x1"), e1b = b.Col("x1");
  ASSERT_EQ(e1a.size(), e1b.size());
  double peak = 0.0;
  for (size_t k = 0; k < e1a.size(); ++k) {
    EXPECT_NEAR(e1a[k], e1b[k], 1e-12) << k;
    peak = std::max(peak, std::abs(e1b[k]));
  }
  EXPECT_GT(peak, 0.01);  // the driver's pulse moved the car

  // Errors: no mass to slow; not on the controller's model.
  auto coefficients = j;
  coefficients["plant"] = {{"type", "lateral_error"},
                           {"slows_under_braking", true},
                           {"coefficients",
                            {{"a22", -5.0},
                             {"a23", 100.0},
                             {"a24", 0.5},
                             {"a42", 0.5},
                             {"a43", 5.0},
                             {"a44", -5.0},
                             {"b_d2", 50.0},
                             {"b_d4", 40.0},
                             {"b_w2", -22.0},
                             {"b_w4", -5.0},
                             {"b_F4", 5e-4}}}};
  ExpectConfigError([&] { FromJson(coefficients); }, "plant.slows_under_braking");
  auto on_model = j;
  on_model["model"]["slows_under_braking"] = true;
  ExpectConfigError([&] { FromJson(on_model); }, "model");
  // e₁ … e₄ given: the speed is the model's; all five given: taken.
  auto offset = j;
  offset["initial_state"] = {1.5, 0, 0, 0};
  EXPECT_EQ(FromJson(offset).x0, (std::vector<double>{1.5, 0, 0, 0, v0}));
  offset["initial_state"] = {1.5, 0, 0, 0, 15.0};
  EXPECT_EQ(FromJson(offset).x0[4], 15.0);
  offset["initial_state"] = {1.5, 0, 0, 0, 0.0};
  ExpectConfigError([&] { FromJson(offset); }, "initial_state");
  // Braked to a standstill (4 kN for 12 s): the run completes, every reading finite.
  auto stop = braked;
  stop["timing"]["duration_s"] = 14.0;
  stop["open_loop_input"] = {{{"type", "step"}, {"time", 0.5}, {"value", 4000}}};
  stop["w"][1]["signal"] = 0.0;
  const SimRun stopped = Simulate(FromJson(stop), false);
  ASSERT_EQ(stopped.result.status, RunStatus::kCompleted) << stopped.result.reason;
  EXPECT_EQ(stopped.Col("plant_vx").back(), 0.0);
  for (const char* column : {"x1_meas", "x2_meas", "x4_meas", "ay_meas", "vx_meas", "u"}) {
    const auto values = stopped.Col(column);
    for (size_t k = 0; k < values.size(); ++k)
      ASSERT_TRUE(std::isfinite(values[k])) << column << " " << k;
  }
}

// Issue 17 (4): a run resumed from the state its workspace kept where the controller starts
// (RunOptions::reuse_prefix) gives the bits of a run from t = 0, for other gains, seeds and
// estimator scales, on the truth vehicle behind the Kalman filter and on the model plant behind
// plain sensors with latency and sample-and-hold; the prefix is taken again when what it depends
// on changes.
TEST(Simulator, ARunResumedAtTheControllersStartGivesTheBitsOfAWholeRun) {
  auto truth = NoisyLaneKeeping(ShippedJson("lane_keeping_80kph.json")["controller"], "kalman", 3);
  truth["sensors"]["camera"] = {{"dropout_probability", 0.05}};
  auto model = ShippedJson("lane_keeping_model_80kph.json");
  model["plant"]["file"] = model["model"]["file"] = Source("data/c_class_sedan_model.json");
  model["controller"]["start_s"] = 2.0;
  model["sensors"]["latency_s"] = 0.0025;
  model["timing"]["plant_substeps"] = 2;
  const nlohmann::json scenarios[] = {truth, model};
  for (const nlohmann::json& j : scenarios) {
    const Simulator sim(FromJson(j));
    const int start = static_cast<int>(std::lround(j["controller"]["start_s"].get<double>() /
                                                   sim.scenario().timing.controller_period_s));
    Gains other = sim.scenario().controller.gains;
    other.sigma = {6.0, 3.1};
    other.k_s1 = 1.8;
    other.eps1 = 0.07;
    const auto g1 = sim.MakeController(sim.scenario().controller.gains);
    const auto g2 = sim.MakeController(other);
    struct Case {
      const ControlLaw* law;
      uint64_t seed;
      double q_scale;
    };
    // In order: takes the prefix, resumes, resumes with other gains, takes it again (another
    // seed), resumes, takes it again (another scale of the filter's noise; the key holds the
    // scales also where no filter reads them), resumes.
    const Case cases[] = {{g1.get(), 0, NAN}, {g1.get(), 0, NAN}, {g2.get(), 0, NAN},
                          {g2.get(), 9, NAN}, {g1.get(), 9, NAN}, {g1.get(), 9, 2.0},
                          {g2.get(), 9, 2.0}};
    auto clean_fresh = sim.MakeWorkspace(false), noisy_fresh = sim.MakeWorkspace(false);
    auto clean_kept = sim.MakeWorkspace(false), noisy_kept = sim.MakeWorkspace(false);
    int n = 0;
    for (const Case& c : cases) {
      RunOptions o;
      o.record_trace = false;
      o.store_u = true;
      o.controller = c.law;
      o.seed = c.seed;
      o.estimator.q_scale = c.q_scale;
      RunOptions clean = o;
      clean.noise = false;
      const RunResult a = sim.Run(&clean_fresh, clean);
      clean.reuse_prefix = true;
      const RunResult b = sim.Run(&clean_kept, clean);
      RunOptions noisy = o;
      noisy.u_clean = {clean_fresh.u_samples.data(), static_cast<size_t>(a.samples)};
      const RunResult c_fresh = sim.Run(&noisy_fresh, noisy);
      noisy.reuse_prefix = true;
      const RunResult c_kept = sim.Run(&noisy_kept, noisy);
      ASSERT_EQ(a.status, RunStatus::kCompleted);
      ASSERT_EQ(c_fresh.status, RunStatus::kCompleted);
      for (const auto& [fresh, kept, ws] :
           {std::tuple{&a, &b, &clean_kept}, std::tuple{&c_fresh, &c_kept, &noisy_kept}}) {
        EXPECT_EQ(fresh->status, kept->status);
        EXPECT_EQ(fresh->samples, kept->samples);
        EXPECT_EQ(fresh->t_end, kept->t_end);
        for (const auto& f : kMetricsFields) {
          const double x = fresh->metrics.*f.field, y = kept->metrics.*f.field;
          EXPECT_TRUE(std::memcmp(&x, &y, sizeof x) == 0)
              << j["name"] << " case " << n << " " << f.name << ": " << x << " vs " << y;
        }
        EXPECT_TRUE(ws->prefix.valid);
        EXPECT_EQ(ws->prefix.k, start);
      }
      EXPECT_TRUE(std::equal(clean_fresh.u_samples.begin(), clean_fresh.u_samples.end(),
                             clean_kept.u_samples.begin()));
      EXPECT_TRUE(std::equal(noisy_fresh.u_samples.begin(), noisy_fresh.u_samples.end(),
                             noisy_kept.u_samples.begin()));
      ++n;
    }
    // A traced run is run whole, from a workspace that holds a prefix too: every row, and the
    // metrics of a run from a fresh workspace.
    RunOptions kept;
    kept.record_trace = false;
    kept.reuse_prefix = true;
    kept.controller = g1.get();
    auto ws = sim.MakeWorkspace(true), fresh = sim.MakeWorkspace(true);
    sim.Run(&ws, kept);
    ASSERT_TRUE(ws.prefix.valid);
    RunOptions traced = kept;
    traced.record_trace = true;
    const RunResult whole = sim.Run(&ws, traced);
    EXPECT_EQ(ws.trace.rows(), sim.num_samples());
    EXPECT_EQ(whole.metrics.e1_rms, sim.Run(&fresh, traced).metrics.e1_rms);
  }
}

TEST(ModelPlantSensors, TheVehiclesSensorsNeedALateralPlant) {
  auto p = ShippedJson("paper_example.json");
  p["sensors"] = {{"type", "vehicle"}};
  ExpectConfigError([&] { FromJson(p); }, "sensors.type");
  auto j = ModelPlantWithVehicleSensors("kalman", true);
  j["sensors"].erase("type");  // the model plant's white-noise sensors: no filter
  j["sensors"].erase("noise");
  ExpectConfigError([&] { FromJson(j); }, "estimator.type");
}

}  // namespace
}  // namespace bstune

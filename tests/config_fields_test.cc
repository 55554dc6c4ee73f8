// The config objects' field tables: what the writer gives, the reader reads back (every field
// changed from its default), through the tables and through the public readers (ParseVehicle,
// ParseScenario, ParseTuneJob); the errors name the field and the table's keys; every key is
// documented; and the readers hold no hand-written chain of `x = node.Number("x", x)`.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>

#include "bstune/io/vehicle_io.h"
#include "io/config_tables.h"
#include "test_support.h"

namespace bstune {
namespace {

using namespace bstune::testing;
using io::ConfigField;
using io::FieldType;
using io::FieldValue;
using io::Json;

std::string TextOf(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// A value of the field's type other than v (and within its bound).
FieldValue Changed(const io::FieldSpec& f, const FieldValue& v) {
  switch (f.type) {
    case FieldType::kNumber: {
      const double d = std::get<double>(v);
      return std::isfinite(d) ? 1.5 * d + 0.25 : (d < 0.0 ? -3.0 : 0.7);
    }
    case FieldType::kInteger:
      return std::get<int64_t>(v) + 3;
    case FieldType::kUnsigned:
      return std::get<uint64_t>(v) + 7;
    case FieldType::kBool:
      return !std::get<bool>(v);
    case FieldType::kString:
      if (f.choices.empty()) return std::get<std::string>(v) + "_x";
      return std::string(f.choices[std::get<std::string>(v) == f.choices[0] ? 1 : 0]);
    case FieldType::kChoice:
      return (std::get<int64_t>(v) + 1) % static_cast<int64_t>(f.choices.size());
    case FieldType::kNumbers: {
      std::vector<double> out = std::get<std::vector<double>>(v);
      if (out.empty()) out = {0.5, 1.5};
      for (double& x : out) x = 2.0 * x + 0.125;
      return out;
    }
  }
  return v;
}

std::string Written(const io::FieldSpec& f, const FieldValue& v) {
  return io::FieldJson(f, v).dump();
}

// Every field changed, written as text, parsed and read over the start: the changed values back,
// bit for bit; and the start written and read over a default struct (as a reader starts): the
// start back.
template <class S>
void ExpectRoundTrip(std::span<const ConfigField<S>> table, const S& start, const char* what) {
  SCOPED_TRACE(what);
  S changed = start;
  for (const ConfigField<S>& f : table) {
    f.set(changed, Changed(f, f.get(start)));
    EXPECT_NE(Written(f, f.get(changed)), Written(f, f.get(start))) << f.name;
  }
  const S fresh{};
  const S* from_to[2][2] = {{&changed, &start}, {&start, &fresh}};
  for (const auto& [from, to] : from_to) {
    const std::string text = io::WriteFields(table, *from).dump(2);
    const Json json = io::ParseJson(text, "round.json");
    S back = *to;
    io::ReadFields(io::Node(json, "round.json", ""), table, &back);
    for (const ConfigField<S>& f : table) {
      EXPECT_EQ(Written(f, f.get(back)), Written(f, f.get(*from))) << f.group << "." << f.name;
    }
  }
}

TEST(ConfigFields, WhatTheWriterGivesTheReaderReadsBack) {
  ExpectRoundTrip(io::TimingFields(), TimingConfig{}, "timing");
  ExpectRoundTrip(io::ManeuverFields(), LoadManeuver(Source("tuning/maneuvers/ident_60kph.json")),
                  "maneuver");
  ExpectRoundTrip(io::SensorFields(), SensorConfig{}, "sensors");
  ExpectRoundTrip(io::ActuatorFields(), ActuatorConfig{}, "actuator");
  ExpectRoundTrip(io::DivergenceFields(), DivergenceConfig{}, "divergence");
  ExpectRoundTrip(io::MetricsFields(), MetricsOptions{}, "metrics");
  ExpectRoundTrip(io::VehicleSensorFields(), VehicleSensorConfig{}, "vehicle sensors");
  ExpectRoundTrip(io::KalmanFields(), LateralKalmanConfig{}, "estimator");
  ExpectRoundTrip(io::RoadFields(), RoadConfig{}, "road");
  ExpectRoundTrip(io::DriverFields(), DriverConfig{}, "driver");
  ExpectRoundTrip(io::VehicleFields(), LoadVehicle(Source("tuning/vehicles/suv.json")), "vehicle");
  ExpectRoundTrip(io::CostFields(), CostOptions{}, "cost");
  ExpectRoundTrip(io::AlgorithmFields(), TuneOptions{}, "algorithm");
  ParetoSpec pareto;
  pareto.weights = {0.0, 1.0};
  ExpectRoundTrip(io::ParetoFields(), pareto, "pareto");
}

// The public readers read through the tables: a VEHICLE.json the writer gave is the vehicle, and
// a scenario's and a tuning job's blocks written from changed structs come back as those structs.
TEST(ConfigFields, ThePublicReadersReadTheTablesFields) {
  const VehicleParams suv = LoadVehicle(Source("tuning/vehicles/suv.json"));
  VehicleParams heavier = suv;
  heavier.m *= 1.25;
  heavier.tyre.E_x = 0.3;
  heavier.brake_front_share = 0.55;
  const VehicleParams back =
      ParseVehicle(io::WriteFields(io::VehicleFields(), heavier).dump(), "suv.json");
  for (const ConfigField<VehicleParams>& f : io::VehicleFields()) {
    EXPECT_EQ(Written(f, f.get(back)), Written(f, f.get(heavier))) << f.group << "." << f.name;
  }

  Json scenario = Json::parse(TextOf(Source("tuning/lane_keeping_80kph.json")));
  ActuatorConfig actuator;
  actuator.u_max = 2500.0;
  actuator.lag_s = 0.02;
  actuator.controller_knows_limits = false;
  MetricsOptions metrics;
  metrics.window_start_s = 0.5;
  metrics.z2_after_s = 2.0;
  scenario["actuator"] = io::WriteFields(io::ActuatorFields(), actuator);
  scenario["metrics"] = io::WriteFields(io::MetricsFields(), metrics);
  const Scenario sc = ParseScenario(scenario.dump(), Source("tuning/lane_keeping_80kph.json"));
  EXPECT_EQ(sc.actuator.u_min, -std::numeric_limits<double>::infinity());  // null: none
  EXPECT_EQ(sc.actuator.u_max, 2500.0);
  EXPECT_EQ(sc.actuator.lag_s, 0.02);
  EXPECT_FALSE(sc.actuator.controller_knows_limits);
  EXPECT_EQ(sc.metrics.window_start_s, 0.5);
  EXPECT_EQ(sc.metrics.window_end_s, std::numeric_limits<double>::infinity());
  EXPECT_EQ(sc.metrics.z2_after_s, 2.0);

  const std::string job_path = Source("tuning/paper_example_tune.json");
  Json job = Json::parse(TextOf(job_path));
  CostOptions cost;
  cost.w_effort = 0.25;
  cost.effort = EffortMetric::kUIntegralSq;
  cost.aggregate = Aggregate::kWorst;
  cost.divergence_penalty = 50.0;
  job["cost"] = io::WriteFields(io::CostFields(), cost);
  job.erase("set");
  job.erase("validation");
  const TuneJob parsed = ParseTuneJob(job.dump(), job_path);
  for (const ConfigField<CostOptions>& f : io::CostFields()) {
    EXPECT_EQ(Written(f, f.get(parsed.cost)), Written(f, f.get(cost))) << f.group << "." << f.name;
  }
}

std::string VehicleError(const std::function<void(Json&)>& edit) {
  Json v = Json::parse(TextOf(Source("tuning/vehicles/c_class_sedan.json")));
  edit(v);
  try {
    ParseVehicle(v.dump(), "car.json");
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "no error";
}

TEST(ConfigFields, ErrorsNameTheFieldAndTheTablesKeys) {
  EXPECT_EQ(VehicleError([](Json& v) { v["tyre"]["muu"] = 1.0; }),
            "car.json: tyre.muu: unknown field (expected one of: C_x, C_y, E_x, E_y, mu, "
            "slip_stiffness_per_load)");
  EXPECT_EQ(VehicleError([](Json& v) { v.erase("Cf"); }),
            "car.json: Cf: missing (a number is required)");
  EXPECT_EQ(VehicleError([](Json& v) { v["brakes"]["lag_s"] = "slow"; }),
            "car.json: brakes.lag_s: must be a number (got \"slow\")");
  EXPECT_NE(VehicleError([](Json& v) { v["wheels"] = 4; })
                .find("wheels: unknown field (expected one of: Cf, Cr, Iz, aero, body, brakes, "
                      "drive, lf, lr, m, name, rolling_resistance, sources, steering, tw, tyre, "
                      "wheel)"),
            std::string::npos);

  const std::string job_path = Source("tuning/paper_example_tune.json");
  auto job_error = [&](const std::function<void(Json&)>& edit) {
    Json job = Json::parse(TextOf(job_path));
    edit(job);
    try {
      ParseTuneJob(job.dump(), job_path);
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(job_error([](Json& j) {
              j["cost"]["chatter"]["weight"] = -1.0;
            }).find("cost.chatter.weight: must be >= 0"),
            std::string::npos);
  EXPECT_NE(job_error([](Json& j) { j["cost"]["tracking"]["metric"] = "e1_mean"; })
                .find("cost.tracking.metric: must be \"e1_rms\" or \"e1_max_abs\" (got "
                      "\"e1_mean\")"),
            std::string::npos);
  EXPECT_NE(job_error([](Json& j) {
              j["cost"]["divergence_penalty"] = 0;
            }).find("cost.divergence_penalty: must be > 0"),
            std::string::npos);
  EXPECT_NE(job_error([](Json& j) {
              j["pareto"] = {{"weights", {0.1, -0.5}}};
            }).find("pareto.weights[1]: must be >= 0"),
            std::string::npos);
  EXPECT_NE(job_error([](Json& j) {
              j["pareto"] = {{"weights", {0.1}}, {"evaluations_per_point", 0}};
            }).find("pareto.evaluations_per_point: must be >= 1"),
            std::string::npos);
  EXPECT_NE(job_error([](Json& j) {
              j["pareto"] = Json::object({{"between", "noise"}});
            }).find("pareto.weights: missing"),
            std::string::npos);
}

// A user reads the keys in docs/: every table's keys (and groups) are there.
template <class S>
void ExpectDocumented(std::span<const ConfigField<S>> table, const std::string& docs) {
  for (const ConfigField<S>& f : table) {
    for (const char* key : {f.group, f.name}) {
      if (!*key) continue;
      const std::regex word("[`\"]" + std::string(key) + "[`\"]");
      EXPECT_TRUE(std::regex_search(docs, word)) << key << " is in no docs/*.md";
    }
  }
}

TEST(ConfigFields, EveryKeyIsDocumented) {
  std::string docs;
  for (const auto& entry : std::filesystem::directory_iterator(Source("docs"))) {
    if (entry.path().extension() == ".md") docs += TextOf(entry.path().string());
  }
  ExpectDocumented(io::TimingFields(), docs);
  ExpectDocumented(io::ManeuverFields(), docs);
  ExpectDocumented(io::SensorFields(), docs);
  ExpectDocumented(io::ActuatorFields(), docs);
  ExpectDocumented(io::DivergenceFields(), docs);
  ExpectDocumented(io::MetricsFields(), docs);
  ExpectDocumented(io::VehicleSensorFields(), docs);
  ExpectDocumented(io::KalmanFields(), docs);
  ExpectDocumented(io::RoadFields(), docs);
  ExpectDocumented(io::DriverFields(), docs);
  ExpectDocumented(io::VehicleFields(), docs);
  ExpectDocumented(io::CostFields(), docs);
  ExpectDocumented(io::AlgorithmFields(), docs);
  ExpectDocumented(io::ParetoFields(), docs);
}

// The readers of SCENARIO.json, VEHICLE.json and a tuning job assign no struct member from a key
// of the same spelling with the member as the fallback: such a field belongs in a table.
TEST(ConfigFields, TheReadersHoldNoHandWrittenFieldChains) {
  const std::regex chain(
      R"(([A-Za-z_]+(\.[A-Za-z_]+)*)\s*=\s*\w+\.(Number|Integer|Unsigned|Bool|NumberOrInfinity|String)\(\s*"\w+",\s*\1\s*\))");
  for (const char* file : {"src/io/scenario_io.cc", "src/io/vehicle_io.cc", "src/io/tune_io.cc"}) {
    const std::string text = TextOf(Source(file));
    std::smatch m;
    EXPECT_FALSE(std::regex_search(text, m, chain)) << file << ": " << m.str(0);
  }
}

}  // namespace
}  // namespace bstune

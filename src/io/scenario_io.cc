#include "bstune/io/scenario_io.h"
#include "bstune/sim/model_registry.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iterator>
#include <limits>
#include <set>

#include "bstune/io/model_io.h"
#include "bstune/io/vehicle_io.h"
#include "bstune/model/plants.h"
#include "bstune/vehicle/sensors.h"
#include "bstune/vehicle/truth_plant.h"
#include "bstune/vehicle/vehicle.h"
#include "config_tables.h"
#include "controller_io.h"
#include "fmu_block.h"
#include "json_config.h"
#include "signals_io.h"
#include "vehicle_blocks.h"

namespace bstune {

using io::Json;
using io::Node;
using io::ParseDisturbance;
using io::ParseDriver;
using io::ParseRoad;
using io::ParseTimeSignal;
using io::ParseVehicleRef;
using io::ParseVehicleSensors;
using io::ResolvePath;

namespace {

LateralCoefficients ParseCoefficients(const Node& node) {
  const std::set<std::string> names(LateralCoefficients::kNames.begin(),
                                    LateralCoefficients::kNames.end());
  node.RejectUnknownKeys(names);
  double c[LateralCoefficients::kCount];
  for (int i = 0; i < LateralCoefficients::kCount; ++i) {
    c[i] = node.Number(LateralCoefficients::kNames[i]);
  }
  return LateralCoefficients::FromValues(c, 0.0);
}

// What a lateral_error model block holds beyond its CoupledModel, for the Kalman estimator.
struct LateralModelInfo {
  bool lateral = false;
  LateralCoefficients coefficients;
  double brake_lag_s = 0.0;
  double mass_kg = kNaN;  // the car's, where the model names it (a vehicle, a grey-box MODEL.json)
};

// The speed grid of what follows the measured speed (the Kalman filter's models, the controller's
// model family): from 0.3 v (the car slows when it brakes) to 2 v + 1 m/s (a model identified at
// one speed, the car driven at another), every 0.25 m/s; outside it the end's model holds.
struct SpeedGrid {
  double min = 0.0, max = 0.0, step = 0.25;
};
SpeedGrid SpeedGridAround(double v) { return {std::max(1.0, 0.3 * v), 2.0 * v + 1.0, 0.25}; }

// eq. (83) on that grid: the controller's model at every speed (LateralCoefficientsAtSpeed).
std::shared_ptr<const SpeedModelFamily> LateralModelFamily(const LateralCoefficients& c) {
  const SpeedGrid grid = SpeedGridAround(c.vx);
  const int count = static_cast<int>(std::floor((grid.max - grid.min) / grid.step)) + 1;
  const std::array<double, LateralCoefficients::kCount> ref = c.Values();
  std::vector<std::shared_ptr<const CoupledModel>> models;
  for (int k = 0; k < count; ++k) {
    const double v = grid.min + k * grid.step;
    std::array<double, LateralCoefficients::kCount> at{};
    LateralCoefficientsAtSpeed(ref.data(), c.vx, v, at.data());
    models.push_back(MakeLateralErrorModel(LateralCoefficients::FromValues(at.data(), v)));
  }
  return std::make_shared<SpeedModelFamily>(grid.min, grid.step, std::move(models));
}

std::shared_ptr<const CoupledModel> ParseModel(const Node& node, double default_speed_mps = 0.0,
                                               bool is_plant = false,
                                               LateralModelInfo* info = nullptr) {
  LateralModelInfo unused;
  if (!info) info = &unused;
  const std::string type = node.String("type");
  try {
    if (type == "lateral_error") {
      if (is_plant) {
        node.RejectUnknownKeys({"type", "vehicle", "mass_scale", "speed_kmh", "coefficients",
                                "file", "follow_speed", "slows_under_braking"});
      } else {
        node.RejectUnknownKeys(
            {"type", "vehicle", "mass_scale", "speed_kmh", "coefficients", "file", "follow_speed"});
      }
      if (node.Has("mass_scale") && node.Has("coefficients")) {
        node.Fail("mass_scale", "needs a vehicle or a grey-box MODEL.json, not coefficients");
      }
      if (node.Has("file")) {
        ModelFile file = LoadModelFile(ResolvePath(node.origin(), node.String("file")));
        if (node.Has("mass_scale")) {
          const double scale = node.Number("mass_scale");
          if (!file.grey_box) node.Fail("mass_scale", "needs a grey-box MODEL.json");
          if (!(scale > 0.0) || !std::isfinite(scale)) node.Fail("mass_scale", "must be > 0");
          file.vehicle.m *= scale;
          file.vehicle.Iz *= scale;
        }
        double speed = file.coefficients.vx;
        if (node.Has("speed_kmh")) {
          speed = node.Number("speed_kmh") / 3.6;
        } else if (default_speed_mps > 0.0 && file.grey_box) {
          speed = default_speed_mps;
        }
        try {
          *info = {true, file.AtSpeed(speed), file.brake_lag_s,
                   file.grey_box ? file.vehicle.m : kNaN};
          return MakeLateralErrorModel(info->coefficients);
        } catch (const ConfigError& e) {
          node.Fail("speed_kmh", e.what());
        }
      }
      if (node.Has("coefficients")) {
        *info = {true, ParseCoefficients(node.Object("coefficients")), 0.0};
        return MakeLateralErrorModel(info->coefficients);
      }
      const double speed =
          node.Has("speed_kmh") ? node.Number("speed_kmh") / 3.6 : default_speed_mps;
      if (!(speed > 0.0)) node.Fail("speed_kmh", "missing (the speed the model holds at)");
      const VehicleParams vehicle = ParseVehicleRef(node, "vehicle");
      *info = {true, LateralErrorCoefficients(vehicle, speed), vehicle.brake_lag_s, vehicle.m};
      return MakeLateralErrorModel(info->coefficients);
    }
    if (type == "python") {  // registered by name (bstune.PythonModel)
      node.RejectUnknownKeys({"type", "name"});
      return RegisteredModel(node.String("name"));
    }
    if (type == "paper_81") {
      node.RejectUnknownKeys({"type", "a3", "a4"});
      return MakePaperExample81(node.Number("a3", 20.0), node.Number("a4", 4.0));
    }
    if (type == "linear") {
      node.RejectUnknownKeys(
          {"type", "n", "r", "num_w", "a", "c_r", "c_n", "b_r", "b_n", "k_r", "k_n", "g0"});
      const int n = node.Integer("n", 0);
      const int r = node.Integer("r", 0);
      const int num_w = node.Integer("num_w", 0);
      if (!node.Has("n")) node.Fail("n", "missing (an integer is required)");
      if (!node.Has("r")) node.Fail("r", "missing (an integer is required)");
      return MakeLinearCoupled(
          n, r, num_w, node.Numbers("a"), node.Numbers("c_r", std::vector<double>(std::max(r, 0))),
          node.Numbers("c_n", std::vector<double>(std::max(n, 0))),
          node.Numbers("b_r", std::vector<double>(std::max(num_w, 0))),
          node.Numbers("b_n", std::vector<double>(std::max(num_w, 0))), node.Number("k_r", 0.0),
          node.Number("k_n", 0.0), node.Number("g0", 1.0));
    }
  } catch (const ConfigError& e) {
    // A nested file (VEHICLE.json, MODEL.json) names itself; the model's own errors name the
    // field within this node.
    if (!e.origin().empty()) throw;
    throw e.Within(node.path()).In(node.origin());
  }
  node.Fail("type",
            is_plant ? "unknown plant type \"" + type +
                           "\" (expected paper_81, linear, lateral_error, python, vehicle or fmu)"
                     : "unknown model type \"" + type +
                           "\" (expected paper_81, linear, python or lateral_error)");
}

// The "estimator" block: "kinematic" (the camera's α–β observer, the default; null) or "kalman"
// (the filter on the controller's model (83), validated when VehicleSensors builds it).
std::optional<LateralKalmanConfig> ParseEstimator(const Node& node, const LateralModelInfo& model) {
  const std::string type = node.String("type");
  if (type == "kinematic") {
    node.RejectUnknownKeys({"type"});
    return std::nullopt;
  }
  if (type != "kalman") node.Fail("type", "expected \"kinematic\" or \"kalman\"");
  LateralKalmanConfig k;
  k.model = model.coefficients;
  k.brake_lag_s = model.brake_lag_s;
  io::ReadFields(node, io::KalmanFields(), &k, {"type"});
  if (!model.lateral) {
    node.Fail("type",
              "the kalman estimator needs the controller's model to be eq. (83) "
              "(model.type \"lateral_error\")");
  }
  if (!(model.coefficients.vx > 0.0)) {
    node.Fail("type",
              "the kalman estimator needs the speed the controller's model holds at (a "
              "lateral_error model from a vehicle or a MODEL.json, not bare coefficients)");
  }
  const SpeedGrid grid = SpeedGridAround(k.model.vx);
  k.speed_min = grid.min;
  k.speed_max = grid.max;
  k.speed_step = grid.step;
  return k;
}

// timing: the table's fields, "plant_substeps": "auto", and the keys that go only with others.
void ParseTiming(const Node& t, TimingConfig* timing) {
  const bool auto_substeps = t.Has("plant_substeps") && t.json().at("plant_substeps").is_string();
  if (auto_substeps) {
    if (t.String("plant_substeps") != "auto") {
      t.Fail("plant_substeps", "expected a number of sub-steps or \"auto\"");
    }
    timing->auto_substeps = true;
    timing->plant_substeps = 1;
  }
  io::ReadFields(t, io::TimingFields(), timing, {},
                 auto_substeps ? std::set<std::string>{"plant_substeps"} : std::set<std::string>{});
  if (t.Has("plant_substeps_tolerance") && !timing->auto_substeps) {
    t.Fail("plant_substeps_tolerance", "only with \"plant_substeps\": \"auto\"");
  }
  if (timing->adaptive() && timing->mode != SimulationMode::kContinuous) {
    t.Fail("integrator", std::string("\"") + ToString(timing->integrator) +
                             "\" integrates the continuous mode (\"mode\": \"continuous\")");
  }
  for (const char* key : {"rtol", "atol"}) {
    if (t.Has(key) && !timing->adaptive()) {
      t.Fail(key, "only with \"integrator\": \"dopri5\" or \"radau5\"");
    }
  }
}

// The plant block, and the controller's model beside it.
struct PlantBlock {
  bool is_vehicle = false;
  std::shared_ptr<const VehicleTruthPlant> vehicle_plant;
  LateralModelInfo model_info;  // the controller's model, when it is eq. (83)
  LateralModelInfo plant_info;  // a lateral_error plant's
  double speed = 0.0;           // the truth vehicle's [m/s]
};

PlantBlock ParsePlant(const Node& root, Scenario* scenario) {
  Scenario& sc = *scenario;
  PlantBlock p;
  const Node plant_node = root.Object("plant");
  p.is_vehicle = plant_node.String("type") == "vehicle";
  std::shared_ptr<const CoupledModel> plant_model;
  if (p.is_vehicle) {
    plant_node.RejectUnknownKeys({"type", "vehicle", "mass_scale", "speed_kmh", "road", "driver"});
    const VehicleParams vehicle = ParseVehicleRef(plant_node, "vehicle");
    p.speed = plant_node.Number("speed_kmh") / 3.6;
    if (!(p.speed > 0.0)) plant_node.Fail("speed_kmh", "must be > 0");
    RoadConfig road;
    if (plant_node.Has("road")) road = ParseRoad(plant_node.Object("road"));
    DriverConfig driver;
    if (plant_node.Has("driver")) driver = ParseDriver(plant_node.Object("driver"), p.speed);
    try {
      p.vehicle_plant = std::make_shared<VehicleTruthPlant>(vehicle, std::move(road), driver);
    } catch (const ConfigError& e) {
      plant_node.Fail("", e.what());
    }
    sc.plant = p.vehicle_plant;
    if (root.Has("disturbances")) {
      root.Fail("disturbances", "not for the vehicle plant (use plant.road.bank and crosswind)");
    }
    if (root.Has("model") && root.Object("model").Has("type")) {
      sc.model = ParseModel(root.Object("model"), p.speed, false, &p.model_info);
    } else {
      // No model, or {"follow_speed": …} alone: eq. (83) of the plant's vehicle at its speed.
      if (root.Has("model")) root.Object("model").RejectUnknownKeys({"type", "follow_speed"});
      p.model_info = {true, LateralErrorCoefficients(vehicle, p.speed), vehicle.brake_lag_s};
      sc.model = MakeLateralErrorModel(p.model_info.coefficients);
    }
  } else if (plant_node.String("type", "") == "fmu") {
    // The user's own simulator's plant: the scenario gives the controller's model.
    if (!root.Has("model"))
      root.Fail("model", "missing: an FMU plant needs the controller's model");
    if (root.Has("disturbances"))
      root.Fail("disturbances", "not for an FMU plant (the FMU holds them)");
    sc.model = ParseModel(root.Object("model"), 0.0, false, &p.model_info);
    sc.plant = io::ParseFmuPlant(plant_node, root, *sc.model, p.model_info.lateral);
  } else if (std::shared_ptr<const Plant> own =
                 plant_node.String("type", "") == "python"
                     ? FindRegisteredPlant(plant_node.String("name", ""))
                     : nullptr) {
    // A whole plant from outside (bstune.PythonPlant): the scenario gives the controller's model.
    plant_node.RejectUnknownKeys({"type", "name"});
    if (!root.Has("model"))
      root.Fail("model", "missing: a python plant needs the controller's model");
    if (root.Has("disturbances"))
      root.Fail("disturbances", "not for a python plant (its dxdt holds them)");
    sc.model = ParseModel(root.Object("model"), 0.0, false, &p.model_info);
    sc.plant = own;
  } else {
    plant_model = ParseModel(plant_node, 0.0, /*is_plant=*/true, &p.plant_info);
    p.model_info = p.plant_info;
    sc.model = root.Has("model") ? ParseModel(root.Object("model"), 0.0, false, &p.model_info)
                                 : plant_model;
    Disturbance d1, d2;
    if (root.Has("disturbances")) {
      const Node d = root.Object("disturbances");
      d.RejectUnknownKeys({"d1", "d2"});
      d1 = ParseDisturbance(d, "d1", plant_model->n());
      d2 = ParseDisturbance(d, "d2", plant_model->n());
    }
    if (plant_node.Bool("slows_under_braking", false)) {
      if (!std::isfinite(p.plant_info.mass_kg)) {
        plant_node.Fail("slows_under_braking",
                        "needs the car's mass: a vehicle or a grey-box MODEL.json, not "
                        "coefficients or a free model");
      }
      if (root.Has("disturbances")) {
        root.Fail("disturbances", "not with plant.slows_under_braking");
      }
      try {
        sc.plant =
            std::make_shared<BrakingLateralPlant>(p.plant_info.coefficients, p.plant_info.mass_kg);
      } catch (const ConfigError& e) {
        plant_node.Fail("slows_under_braking", e.what());
      }
    } else {
      sc.plant = MakeCoupledTruthPlant(plant_model, std::move(d1), std::move(d2));
    }
  }
  return p;
}

// The vehicle's sensor set and its estimator; false when the scenario has none.
bool ParseVehicleMeasurement(const Node& root, const PlantBlock& p, Scenario* scenario) {
  Scenario& sc = *scenario;
  // The vehicle's sensor set: on the truth vehicle, or synthesised from a lateral_error plant's
  // state ("sensors": {"type": "vehicle", …}), so the model-based jobs see the sensors' noise
  // path and can run the Kalman filter.
  const bool vehicle_sensors =
      p.vehicle_plant ||
      (root.Has("sensors") && root.Object("sensors").String("type", "") == "vehicle");
  if (vehicle_sensors) {
    VehicleSensorConfig config = VehicleSensorConfig::Noiseless();
    if (root.Has("sensors")) {
      const Node s = root.Object("sensors");
      if (s.String("type", "vehicle") != "vehicle") {
        s.Fail("type", "the vehicle plant is measured by the \"vehicle\" sensors");
      }
      config = ParseVehicleSensors(s);
    }
    sc.sensors.seed = config.seed;
    std::shared_ptr<const SensorTruthSource> truth;
    if (p.vehicle_plant) {
      truth = VehicleTruth(p.vehicle_plant);
    } else if (sc.plant->HasVehicleSignals()) {  // an FMU that maps the car's signals
      truth = PlantSignalsTruth(sc.plant);
    } else {
      if (!p.plant_info.lateral) {
        root.Object("sensors").Fail(
            "type",
            "the vehicle sensors need the vehicle plant, a lateral_error plant or an FMU that "
            "maps e_y, e_psi, yaw_rate, ay and vx");
      }
      truth = LateralPlantTruth(sc.plant, p.plant_info.coefficients.vx);
    }
    std::optional<LateralKalmanConfig> kalman;
    if (root.Has("estimator")) kalman = ParseEstimator(root.Object("estimator"), p.model_info);
    try {
      sc.measurement =
          std::make_shared<VehicleSensors>(truth, config, sc.timing.controller_period_s, kalman);
    } catch (const ConfigError& e) {  // the sensors are valid: the filter's settings
      throw e.Within(root.FieldName("estimator")).In(root.origin());
    }
  } else if (root.Has("estimator")) {
    const Node e = root.Object("estimator");
    if (e.String("type", "kinematic") != "kinematic") {
      e.Fail("type",
             "the kalman estimator needs the vehicle's sensors (the vehicle plant, or "
             "\"sensors\": {\"type\": \"vehicle\"} on a lateral_error plant)");
    }
  }
  return vehicle_sensors;
}

}  // namespace

Scenario ParseScenario(const std::string& text, const std::string& origin) {
  const Json json = io::ParseJson(text, origin);
  const Node root(json, origin, "");
  root.RejectUnknownKeys({"name", "plant", "model", "disturbances", "reference", "w",
                          "initial_state", "controller", "open_loop_input", "timing", "sensors",
                          "actuator", "divergence", "metrics", "estimator"});
  Scenario sc;
  sc.name = root.String("name", "scenario");
  sc.description = root.String("description", "");

  const PlantBlock p = ParsePlant(root, &sc);
  const bool is_vehicle = p.is_vehicle;
  const std::shared_ptr<const VehicleTruthPlant>& vehicle_plant = p.vehicle_plant;
  const LateralModelInfo& model_info = p.model_info;
  const int n = sc.plant->num_states();

  sc.reference = ParseTimeSignal(root, "reference");

  if (root.Has("w")) {
    const size_t count = root.ArraySize("w");
    for (size_t i = 0; i < count; ++i) {
      const Node w = root.Element("w", i);
      w.RejectUnknownKeys({"name", "signal"});
      sc.w_names.push_back(w.String("name", "w" + std::to_string(i + 1)));
      if (const std::string problem = io::NameProblem(sc.w_names.back()); !problem.empty()) {
        w.Fail("name", problem);
      }
      sc.w.push_back(ParseTimeSignal(w, "signal", /*input=*/is_vehicle));
    }
  }
  if (static_cast<int>(sc.w.size()) != sc.plant->num_w()) {
    root.Fail("w", "the plant needs " + std::to_string(sc.plant->num_w()) +
                       " exogenous signals (got " + std::to_string(sc.w.size()) + ")" +
                       (is_vehicle ? ": the steering-wheel angle [rad]" : ""));
  }
  sc.open_loop_u = ParseTimeSignal(root, "open_loop_input", /*input=*/true);

  std::vector<double> x0_default(static_cast<size_t>(n), 0.0);
  if (vehicle_plant) vehicle_plant->InitialState(p.speed, x0_default.data());
  const auto* braking = dynamic_cast<const BrakingLateralPlant*>(sc.plant.get());
  if (braking) x0_default[4] = braking->reference().vx;
  if (sc.plant->External() && root.Has("initial_state")) {
    root.Fail("initial_state", "not for an FMU plant: its start values (plant.parameters) set it");
  }
  sc.x0 = root.Numbers("initial_state", x0_default);
  // A plant the brakes slow down: e₁ … e₄ given, the speed its model's.
  if (braking && sc.x0.size() == 4) sc.x0.push_back(braking->reference().vx);
  if (braking && sc.x0.size() == 5 && !(sc.x0[4] > 0.0)) {
    root.Fail("initial_state", "the speed (its 5th entry) must be > 0");
  }
  if (static_cast<int>(sc.x0.size()) != n) {
    root.Fail("initial_state", "needs n = " + std::to_string(n) + " entries (got " +
                                   std::to_string(sc.x0.size()) + ")");
  }

  if (model_info.lateral && model_info.coefficients.vx > 0.0) {
    sc.model_speed_mps = model_info.coefficients.vx;
  }
  if (root.Has("model") && root.Object("model").Bool("follow_speed", false)) {
    const Node m = root.Object("model");
    if (!model_info.lateral || !(model_info.coefficients.vx > 0.0)) {
      m.Fail("follow_speed", "needs a lateral_error model held at a speed");
    }
    // The speed comes from the vehicle's speed sensor: on the truth vehicle, or on a
    // lateral_error plant measured by the vehicle's sensors (the braked plant's own speed, or the
    // model's).
    const bool measured_speed = is_vehicle || (root.Has("sensors") && root.Object("sensors").String(
                                                                          "type", "") == "vehicle");
    if (!measured_speed) {
      m.Fail("follow_speed",
             "needs a measured speed: the vehicle plant, or \"sensors\": {\"type\": "
             "\"vehicle\"} on a lateral_error plant");
    }
    try {
      sc.model_family = LateralModelFamily(model_info.coefficients);
    } catch (const ConfigError& e) {
      m.Fail("follow_speed", e.message());
    }
  }
  const io::ControllerBlock block =
      io::ParseControllerBlock(root.Object("controller"), sc.model->n(), sc.model->r());
  sc.controller = block.spec;
  sc.controller_start_s = block.start_s;
  sc.d1_hat0 = block.d1_hat0;
  sc.d2_hat0 = block.d2_hat0;

  if (root.Has("timing")) ParseTiming(root.Object("timing"), &sc.timing);
  const bool vehicle_sensors = ParseVehicleMeasurement(root, p, &sc);
  if (!vehicle_sensors && root.Has("sensors")) {
    const Node s = root.Object("sensors");
    io::ReadFields(s, io::SensorFields(), &sc.sensors);
  }
  if (root.Has("actuator"))
    io::ReadFields(root.Object("actuator"), io::ActuatorFields(), &sc.actuator);
  if (root.Has("divergence")) {
    io::ReadFields(root.Object("divergence"), io::DivergenceFields(), &sc.divergence);
  }
  if (root.Has("metrics")) io::ReadFields(root.Object("metrics"), io::MetricsFields(), &sc.metrics);
  try {
    sc.Validate();
  } catch (const ConfigError& e) {
    throw e.In(origin);
  }
  return sc;
}

Scenario LoadScenario(const std::string& path) {
  return ParseScenario(io::ReadConfigText(path), path);
}

Gains ParseGains(const std::string& text, const std::string& origin) {
  const Json json = io::ParseJson(text, origin);
  const Node root(json, origin, "");
  if (root.Has("gains")) return io::ParseGainsNode(root.Object("gains"));
  return io::ParseGainsNode(root);
}

Gains LoadGains(const std::string& path) { return ParseGains(io::ReadConfigText(path), path); }

void ApplyGainsFile(const std::string& path, Scenario* scenario) {
  const Json json = io::LoadJsonFile(path);
  const Node root(json, path, "");
  ControllerSpec& spec = scenario->controller;
  if (root.Has("estimator")) {
    if (!scenario->measurement || !scenario->measurement->ConfiguredEstimatorScales()) {
      root.Fail("estimator",
                "the gains were tuned with the Kalman estimator's scales, and the scenario has "
                "no Kalman estimator (\"estimator\": {\"type\": \"kalman\"})");
    }
    spec.estimator = io::ParseEstimatorScales(root.Object("estimator"));
  }
  if (root.Has("controller")) {
    const Node c = root.Object("controller");
    spec.kind = io::ParseControllerKind(c);
    if (!IsBackstepping(spec.kind) && spec.kind != ControllerKind::kNone) {
      io::ParseParams(c.Object("params"), scenario->model->n(), scenario->model->r(), &spec);
      return;
    }
  }
  spec.gains =
      root.Has("gains") ? io::ParseGainsNode(root.Object("gains")) : io::ParseGainsNode(root);
}

}  // namespace bstune

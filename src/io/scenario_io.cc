#include "bstune/io/scenario_io.h"

#include <cmath>
#include <filesystem>
#include <limits>
#include <numbers>

#include "bstune/identify/model_io.h"
#include "bstune/model/plants.h"
#include "bstune/vehicle/sensors.h"
#include "bstune/vehicle/truth_plant.h"
#include "bstune/vehicle/vehicle.h"
#include "json_config.h"

namespace bstune {

using io::Json;
using io::Node;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// "t" → −1, "x3" → 2.
int ParseArgument(const Node& node, const std::string& key, bool allow_state) {
  const std::string of = node.String(key, "t");
  if (of == "t") return -1;
  if (allow_state && of.size() >= 2 && of[0] == 'x') {
    try {
      size_t used = 0;
      const int j = std::stoi(of.substr(1), &used);
      if (used + 1 == of.size() && j >= 1) return j - 1;
    } catch (const std::exception&) {
    }
  }
  node.Fail(key, allow_state ? "must be \"t\" or a state \"x1\", \"x2\", ... (got \"" + of + "\")"
                             : "must be \"t\" (got \"" + of + "\")");
}

// One signal term; appends to time or state terms.
enum TermFlags : int { kAllowState = 1, kAllowInputOnly = 2 };

void ParseTerm(const Node& node, int flags, std::vector<TimeTerm>* time_terms,
               std::vector<StateTerm>* state_terms) {
  const bool allow_state = (flags & kAllowState) != 0;
  const std::string type = node.String("type");
  if ((type == "chirp" || type == "prbs") && !(flags & kAllowInputOnly)) {
    node.Fail("type", "\"" + type +
                          "\" is an input-only term (no derivatives); it is allowed in plant "
                          "inputs (w, open_loop_input, maneuver inputs), not here");
  }
  if (type == "constant") {
    node.RejectUnknownKeys({"type", "value"});
    TimeTerm t;
    t.kind = TimeTerm::Kind::kConstant;
    t.value = node.Number("value");
    time_terms->push_back(t);
  } else if (type == "sin" || type == "cos") {
    node.RejectUnknownKeys({"type", "amplitude", "omega", "phase", "of"});
    const int arg = ParseArgument(node, "of", allow_state);
    const double amplitude = node.Number("amplitude", 1.0);
    const double omega = node.Number("omega");
    const double phase = node.Number("phase", 0.0);
    if (arg < 0) {
      TimeTerm t;
      t.kind = TimeTerm::Kind::kExpSin;
      t.amplitude = amplitude;
      t.omega = omega;
      t.phase = phase + (type == "cos" ? std::numbers::pi / 2 : 0.0);
      time_terms->push_back(t);
    } else {
      StateTerm s;
      s.kind = type == "sin" ? StateTerm::Kind::kSin : StateTerm::Kind::kCos;
      s.state = arg;
      s.amplitude = amplitude;
      s.omega = omega;
      s.phase = phase;
      state_terms->push_back(s);
    }
  } else if (type == "linear") {
    node.RejectUnknownKeys({"type", "gain", "of"});
    const int arg = ParseArgument(node, "of", allow_state);
    if (arg < 0) {
      TimeTerm t;
      t.kind = TimeTerm::Kind::kPolynomial;
      t.coefficients = {0.0, node.Number("gain")};
      time_terms->push_back(t);
    } else {
      StateTerm s;
      s.kind = StateTerm::Kind::kLinear;
      s.state = arg;
      s.amplitude = node.Number("gain");
      state_terms->push_back(s);
    }
  } else if (type == "exp_sin") {
    node.RejectUnknownKeys({"type", "amplitude", "lambda", "omega", "phase"});
    TimeTerm t;
    t.kind = TimeTerm::Kind::kExpSin;
    t.amplitude = node.Number("amplitude", 1.0);
    t.lambda = node.Number("lambda", 0.0);
    t.omega = node.Number("omega", 0.0);
    t.phase = node.Number("phase", 0.0);
    time_terms->push_back(t);
  } else if (type == "polynomial") {
    node.RejectUnknownKeys({"type", "coefficients"});
    TimeTerm t;
    t.kind = TimeTerm::Kind::kPolynomial;
    t.coefficients = node.Numbers("coefficients");
    time_terms->push_back(t);
  } else if (type == "step") {
    node.RejectUnknownKeys({"type", "time", "value"});
    TimeTerm t;
    t.kind = TimeTerm::Kind::kStep;
    t.t0 = node.Number("time");
    t.value = node.Number("value");
    time_terms->push_back(t);
  } else if (type == "smooth_step") {
    node.RejectUnknownKeys({"type", "start", "end", "value"});
    TimeTerm t;
    t.kind = TimeTerm::Kind::kSmoothStep;
    t.t0 = node.Number("start");
    t.t1 = node.Number("end");
    t.value = node.Number("value");
    if (!(t.t1 > t.t0)) node.Fail("end", "must be after start");
    time_terms->push_back(t);
  } else if (type == "sine_pulse") {
    node.RejectUnknownKeys({"type", "amplitude", "start", "end"});
    TimeTerm t;
    t.kind = TimeTerm::Kind::kSinePulse;
    t.amplitude = node.Number("amplitude");
    t.t0 = node.Number("start");
    t.t1 = node.Number("end");
    if (!(t.t1 > t.t0)) node.Fail("end", "must be after start");
    time_terms->push_back(t);
  } else if (type == "chirp") {
    node.RejectUnknownKeys({"type", "amplitude", "start", "end", "f0_hz", "f1_hz"});
    TimeTerm t;
    t.kind = TimeTerm::Kind::kChirp;
    t.amplitude = node.Number("amplitude");
    t.t0 = node.Number("start");
    t.t1 = node.Number("end");
    t.f0 = node.Number("f0_hz");
    t.f1 = node.Number("f1_hz");
    if (!(t.t1 > t.t0)) node.Fail("end", "must be after start");
    if (t.f0 < 0 || t.f1 < 0) node.Fail("f0_hz", "frequencies must be >= 0");
    time_terms->push_back(t);
  } else if (type == "prbs") {
    node.RejectUnknownKeys(
        {"type", "amplitude", "start", "end", "min_dwell_s", "max_dwell_s", "seed"});
    const double t0 = node.Number("start"), t1 = node.Number("end");
    const double dmin = node.Number("min_dwell_s"), dmax = node.Number("max_dwell_s");
    if (!(t1 > t0)) node.Fail("end", "must be after start");
    if (!(dmin > 0.0)) node.Fail("min_dwell_s", "must be > 0");
    if (!(dmax >= dmin)) node.Fail("max_dwell_s", "must be >= min_dwell_s");
    if ((t1 - t0) / dmin > 1e6) node.Fail("min_dwell_s", "more than 1e6 switches");
    time_terms->push_back(
        TimeTerm::Prbs(node.Number("amplitude"), t0, t1, dmin, dmax, node.Unsigned("seed", 1)));
  } else if (type == "paper") {
    node.RejectUnknownKeys({"type", "a", "omega", "amplitude"});
    const TimeSignal s = TimeSignal::PaperReference(
        node.Number("a", 2.0), node.Number("omega", 0.2), node.Number("amplitude", 1.0));
    for (const TimeTerm& t : s.terms()) time_terms->push_back(t);
  } else {
    node.Fail("type", "unknown term type \"" + type +
                          "\" (expected constant, sin, cos, linear, exp_sin, polynomial, step, "
                          "smooth_step, sine_pulse, chirp, prbs, paper)");
  }
}

void ParseTerms(const Node& parent, const std::string& key, int flags,
                std::vector<TimeTerm>* time_terms, std::vector<StateTerm>* state_terms) {
  if (!parent.Has(key)) return;
  const Json& v = parent.json()[key];
  if (v.is_number()) {  // shorthand: a constant
    TimeTerm t;
    t.kind = TimeTerm::Kind::kConstant;
    t.value = parent.Number(key);
    time_terms->push_back(t);
    return;
  }
  if (v.is_object()) {  // a single term
    ParseTerm(parent.Object(key), flags, time_terms, state_terms);
    return;
  }
  const size_t count = parent.ArraySize(key);
  for (size_t i = 0; i < count; ++i) {
    ParseTerm(parent.Element(key, i), flags, time_terms, state_terms);
  }
}

TimeSignal ParseTimeSignal(const Node& parent, const std::string& key, bool input = false) {
  std::vector<TimeTerm> terms;
  ParseTerms(parent, key, input ? kAllowInputOnly : 0, &terms, nullptr);
  return TimeSignal(std::move(terms));
}

Disturbance ParseDisturbance(const Node& parent, const std::string& key, int n) {
  std::vector<TimeTerm> terms;
  std::vector<StateTerm> state_terms;
  ParseTerms(parent, key, kAllowState, &terms, &state_terms);
  for (const StateTerm& s : state_terms) {
    if (s.state >= n) {
      parent.Fail(key, "refers to x" + std::to_string(s.state + 1) +
                           " but the plant has n = " + std::to_string(n));
    }
  }
  return Disturbance(TimeSignal(std::move(terms)), std::move(state_terms));
}

using io::ResolvePath;

// A vehicle: a VEHICLE.json path, or the same object inline (as a tuning job's model
// variations write it); an optional "mass_scale" beside it scales the mass and the yaw inertia
// together (a loaded car: same radius of gyration).
VehicleParams ParseVehicleRef(const Node& node, const std::string& key) {
  VehicleParams v;
  if (node.Has(key) && node.json().at(key).is_object()) {
    v = ParseVehicle(node.json().at(key).dump(), node.origin() + ": " + node.FieldName(key));
  } else {
    v = LoadVehicle(ResolvePath(node.origin(), node.String(key)));
  }
  const double scale = node.Number("mass_scale", 1.0);
  if (!(scale > 0.0) || !std::isfinite(scale)) node.Fail("mass_scale", "must be finite and > 0");
  v.m *= scale;
  v.Iz *= scale;
  return v;
}

LateralCoefficients ParseCoefficients(const Node& node) {
  node.RejectUnknownKeys(
      {"a22", "a23", "a24", "a42", "a43", "a44", "b_d2", "b_d4", "b_w2", "b_w4", "b_F4"});
  LateralCoefficients c;
  c.a22 = node.Number("a22");
  c.a23 = node.Number("a23");
  c.a24 = node.Number("a24");
  c.a42 = node.Number("a42");
  c.a43 = node.Number("a43");
  c.a44 = node.Number("a44");
  c.b_d2 = node.Number("b_d2");
  c.b_d4 = node.Number("b_d4");
  c.b_w2 = node.Number("b_w2");
  c.b_w4 = node.Number("b_w4");
  c.b_F4 = node.Number("b_F4");
  return c;
}

std::shared_ptr<const CoupledModel> ParseModel(const Node& node, double default_speed_mps = 0.0,
                                               bool is_plant = false) {
  const std::string type = node.String("type");
  try {
    if (type == "lateral_error") {
      node.RejectUnknownKeys(
          {"type", "vehicle", "mass_scale", "speed_kmh", "coefficients", "file"});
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
          return MakeLateralErrorModel(file.AtSpeed(speed));
        } catch (const ConfigError& e) {
          node.Fail("speed_kmh", e.what());
        }
      }
      if (node.Has("coefficients")) {
        return MakeLateralErrorModel(ParseCoefficients(node.Object("coefficients")));
      }
      const double speed =
          node.Has("speed_kmh") ? node.Number("speed_kmh") / 3.6 : default_speed_mps;
      if (!(speed > 0.0)) node.Fail("speed_kmh", "missing (the speed the model holds at)");
      return MakeLateralErrorModel(
          LateralErrorCoefficients(ParseVehicleRef(node, "vehicle"), speed));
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
    const std::string what = e.what();
    if (what.find(node.origin() + ": ") == 0) throw;
    // Messages from the model start with the field name.
    const size_t colon = what.find(':');
    node.Fail(colon == std::string::npos ? "" : what.substr(0, colon),
              colon == std::string::npos ? what : what.substr(colon + 2));
  }
  node.Fail("type",
            is_plant ? "unknown plant type \"" + type + "\" (expected paper_81, linear or vehicle)"
                     : "unknown model type \"" + type +
                           "\" (expected paper_81, linear or lateral_error)");
}

RoadConfig ParseRoad(const Node& node) {
  node.RejectUnknownKeys({"curvature", "bank", "crosswind", "crosswind_arm_m", "mu_scale"});
  RoadConfig road;
  road.curvature = ParseTimeSignal(node, "curvature");  // the terms' argument is s [m]
  road.bank = ParseTimeSignal(node, "bank", /*input=*/true);
  road.crosswind = ParseTimeSignal(node, "crosswind", /*input=*/true);
  road.crosswind_arm_m = node.Number("crosswind_arm_m", road.crosswind_arm_m);
  road.mu_scale = node.Number("mu_scale", road.mu_scale);
  return road;
}

DriverConfig ParseDriver(const Node& node, double speed_mps) {
  node.RejectUnknownKeys({"k_e1", "k_e3", "hold_speed", "speed_gain"});
  DriverConfig d;
  d.k_e1 = node.Number("k_e1", 0.0);
  d.k_e3 = node.Number("k_e3", 0.0);
  if (node.Bool("hold_speed", false)) d.target_speed_mps = speed_mps;
  d.speed_gain = node.Number("speed_gain", d.speed_gain);
  return d;
}

VehicleSensorConfig ParseVehicleSensors(const Node& node) {
  node.RejectUnknownKeys({"type", "camera", "gyro_noise_std", "speed_noise_std",
                          "steering_noise_std", "ay_noise_std", "observer_bandwidth_rad_s",
                          "observer_damping", "seed", "noise", "noise_scale"});
  VehicleSensorConfig c;
  if (node.Has("camera")) {
    const Node cam = node.Object("camera");
    cam.RejectUnknownKeys({"rate_hz", "latency_s", "noise_std", "dropout_probability"});
    c.camera_rate_hz = cam.Number("rate_hz", c.camera_rate_hz);
    c.camera_latency_s = cam.Number("latency_s", c.camera_latency_s);
    if (cam.Has("noise_std")) {
      const std::vector<double> v = cam.Numbers("noise_std");
      if (v.size() != 4) cam.Fail("noise_std", "needs 4 entries (c0, c1, c2, c3)");
      for (int i = 0; i < 4; ++i) c.camera_noise_std[i] = v[i];
    }
    c.camera_dropout_probability = cam.Number("dropout_probability", c.camera_dropout_probability);
  }
  c.gyro_noise_std = node.Number("gyro_noise_std", c.gyro_noise_std);
  c.speed_noise_std = node.Number("speed_noise_std", c.speed_noise_std);
  c.steering_noise_std = node.Number("steering_noise_std", c.steering_noise_std);
  c.ay_noise_std = node.Number("ay_noise_std", c.ay_noise_std);
  c.observer_bandwidth_rad_s = node.Number("observer_bandwidth_rad_s", c.observer_bandwidth_rad_s);
  c.observer_damping = node.Number("observer_damping", c.observer_damping);
  c.seed = node.Unsigned("seed", c.seed);
  // noise_scale multiplies every noise standard deviation (a sweep axis: × 0.5 … × 2).
  const double scale = node.Number("noise_scale", 1.0);
  if (!(scale >= 0.0) || !std::isfinite(scale)) node.Fail("noise_scale", "must be >= 0");
  for (double& v : c.camera_noise_std) v *= scale;
  c.gyro_noise_std *= scale;
  c.speed_noise_std *= scale;
  c.steering_noise_std *= scale;
  c.ay_noise_std *= scale;
  if (!node.Bool("noise", true)) {
    const VehicleSensorConfig quiet = VehicleSensorConfig::Noiseless();
    c.camera_noise_std = quiet.camera_noise_std;
    c.gyro_noise_std = c.speed_noise_std = c.steering_noise_std = c.ay_noise_std = 0.0;
  }
  try {
    c.Validate();
  } catch (const ConfigError& e) {
    node.Fail("", e.what());
  }
  return c;
}

// A controller block's "type": whether a controller acts, which law, and (backstepping) whether
// its disturbance observer runs. Unknown types are an error naming the field.
struct ControllerType {
  std::string name;
  bool enabled = true;
  ControllerKind kind = ControllerKind::kBackstepping;
  bool observer = true;
};

ControllerType ParseControllerType(const Node& controller) {
  ControllerType t;
  t.name = controller.String("type", "backstepping_dob_sta");
  if (t.name == "none") {
    t.enabled = false;
  } else if (t.name == "backstepping_no_dob") {
    t.observer = false;
  } else if (t.name == "lqr" || t.name == "pid" || t.name == "smc") {
    t.kind = ControllerKindFromString(t.name);
  } else if (t.name != "backstepping_dob_sta") {
    controller.Fail("type", "unknown controller \"" + t.name +
                                "\" (expected backstepping_dob_sta, backstepping_no_dob, lqr, pid, "
                                "smc or none)");
  }
  return t;
}

// Valid gains for a controller that never acts (controller type "none").
Gains PlaceholderGains(int r) {
  Gains g;
  // (s + 1)^r: binomial coefficients, σ₀ first.
  g.sigma.assign(static_cast<size_t>(r), 0.0);
  for (int i = 0; i < r; ++i) {
    double c = 1.0;
    for (int j = 0; j < i; ++j) c = c * (r - j) / (j + 1);
    g.sigma[static_cast<size_t>(i)] = c;
  }
  g.k_s1 = g.k_z1 = g.k_z2 = g.eps1 = g.eps2 = 1.0;
  return g;
}

// The baselines' parameters (control_law.h); arrays have n (lqr q) or n − 1 (smc c) entries.
BaselineParams ParseBaselineParams(const Node& node, ControllerKind kind, int n) {
  BaselineParams p;
  auto array = [&](const std::string& key, int size, std::array<double, kMaxStates>* out) {
    const std::vector<double> v = node.Numbers(key);
    if (static_cast<int>(v.size()) != size) {
      node.Fail(
          key, "needs " + std::to_string(size) + " entries (got " + std::to_string(v.size()) + ")");
    }
    for (int i = 0; i < size; ++i) (*out)[static_cast<size_t>(i)] = v[static_cast<size_t>(i)];
  };
  switch (kind) {
    case ControllerKind::kLqr:
      node.RejectUnknownKeys({"q_int", "q", "r"});
      p.lqr_q_int = node.Number("q_int", p.lqr_q_int);
      if (node.Has("q")) array("q", n, &p.lqr_q);
      p.lqr_r = node.Number("r", p.lqr_r);
      break;
    case ControllerKind::kPid:
      node.RejectUnknownKeys({"kp", "ki", "kd"});
      p.pid_kp = node.Number("kp", p.pid_kp);
      p.pid_ki = node.Number("ki", p.pid_ki);
      p.pid_kd = node.Number("kd", p.pid_kd);
      break;
    case ControllerKind::kSmc:
      node.RejectUnknownKeys({"c", "k", "phi"});
      array("c", n - 1, &p.smc_c);
      p.smc_k = node.Number("k", p.smc_k);
      p.smc_phi = node.Number("phi", p.smc_phi);
      break;
    case ControllerKind::kBackstepping:
      break;
  }
  return p;
}

Gains ParseGainsNode(const Node& node) {
  node.RejectUnknownKeys({"sigma", "k_s1", "k_z1", "k_z2", "eps1", "eps2", "s2d"});
  Gains g;
  g.sigma = node.Numbers("sigma");
  g.k_s1 = node.Number("k_s1");
  g.k_z1 = node.Number("k_z1");
  g.k_z2 = node.Number("k_z2");
  g.eps1 = node.Number("eps1");
  g.eps2 = node.Number("eps2");
  if (node.Has("s2d")) {
    const Node s = node.Object("s2d");
    s.RejectUnknownKeys({"source", "tau", "L", "lambda0", "lambda1", "substeps"});
    try {
      g.s2d.kind = S2dSourceFromString(s.String("source", "model"));
    } catch (const ConfigError& e) {
      const std::string what = e.what();
      s.Fail("source", what.substr(what.find(':') + 2));
    }
    g.s2d.tau = s.Number("tau", g.s2d.tau);
    g.s2d.L = s.Number("L", g.s2d.L);
    g.s2d.lambda0 = s.Number("lambda0", g.s2d.lambda0);
    g.s2d.lambda1 = s.Number("lambda1", g.s2d.lambda1);
    g.s2d.substeps = s.Integer("substeps", g.s2d.substeps);
  }
  return g;
}

}  // namespace

Scenario ParseScenario(const std::string& text, const std::string& origin) {
  const Json json = io::ParseJson(text, origin);
  const Node root(json, origin, "");
  root.RejectUnknownKeys({"name", "plant", "model", "disturbances", "reference", "w",
                          "initial_state", "controller", "open_loop_input", "timing", "sensors",
                          "actuator", "divergence", "metrics"});
  Scenario sc;
  sc.name = root.String("name", "scenario");
  sc.description = root.String("description", "");

  const Node plant_node = root.Object("plant");
  const bool is_vehicle = plant_node.String("type") == "vehicle";
  std::shared_ptr<const VehicleTruthPlant> vehicle_plant;
  std::shared_ptr<const CoupledModel> plant_model;
  double speed = 0.0;
  if (is_vehicle) {
    plant_node.RejectUnknownKeys({"type", "vehicle", "mass_scale", "speed_kmh", "road", "driver"});
    const VehicleParams vehicle = ParseVehicleRef(plant_node, "vehicle");
    speed = plant_node.Number("speed_kmh") / 3.6;
    if (!(speed > 0.0)) plant_node.Fail("speed_kmh", "must be > 0");
    RoadConfig road;
    if (plant_node.Has("road")) road = ParseRoad(plant_node.Object("road"));
    DriverConfig driver;
    if (plant_node.Has("driver")) driver = ParseDriver(plant_node.Object("driver"), speed);
    try {
      vehicle_plant = std::make_shared<VehicleTruthPlant>(vehicle, std::move(road), driver);
    } catch (const ConfigError& e) {
      plant_node.Fail("", e.what());
    }
    sc.plant = vehicle_plant;
    if (root.Has("disturbances")) {
      root.Fail("disturbances", "not for the vehicle plant (use plant.road.bank and crosswind)");
    }
    sc.model = root.Has("model") ? ParseModel(root.Object("model"), speed)
                                 : std::shared_ptr<const CoupledModel>(MakeLateralErrorModel(
                                       LateralErrorCoefficients(vehicle, speed)));
  } else {
    plant_model = ParseModel(plant_node, 0.0, /*is_plant=*/true);
    sc.model = root.Has("model") ? ParseModel(root.Object("model")) : plant_model;
    Disturbance d1, d2;
    if (root.Has("disturbances")) {
      const Node d = root.Object("disturbances");
      d.RejectUnknownKeys({"d1", "d2"});
      d1 = ParseDisturbance(d, "d1", plant_model->n());
      d2 = ParseDisturbance(d, "d2", plant_model->n());
    }
    sc.plant = MakeCoupledTruthPlant(plant_model, std::move(d1), std::move(d2));
  }
  const int n = sc.plant->num_states();

  sc.reference = ParseTimeSignal(root, "reference");

  if (root.Has("w")) {
    const size_t count = root.ArraySize("w");
    for (size_t i = 0; i < count; ++i) {
      const Node w = root.Element("w", i);
      w.RejectUnknownKeys({"name", "signal"});
      sc.w_names.push_back(w.String("name", "w" + std::to_string(i + 1)));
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
  if (vehicle_plant) vehicle_plant->InitialState(speed, x0_default.data());
  sc.x0 = root.Numbers("initial_state", x0_default);
  if (static_cast<int>(sc.x0.size()) != n) {
    root.Fail("initial_state", "needs n = " + std::to_string(n) + " entries (got " +
                                   std::to_string(sc.x0.size()) + ")");
  }

  const Node controller = root.Object("controller");
  controller.RejectUnknownKeys({"type", "gains", "params", "d_hat0", "start_s"});
  const ControllerType ctype = ParseControllerType(controller);
  const bool backstepping = ctype.enabled && ctype.kind == ControllerKind::kBackstepping;
  sc.controller_enabled = ctype.enabled;
  sc.controller_start_s = controller.Number("start_s", 0.0);
  sc.observer = ctype.observer;
  if (!backstepping && sc.controller_enabled) {
    sc.controller_kind = ctype.kind;
    if (!controller.Has("params"))
      controller.Fail("params", "missing (the " + ctype.name + " parameters)");
    sc.baseline =
        ParseBaselineParams(controller.Object("params"), sc.controller_kind, sc.model->n());
  } else if (controller.Has("params")) {
    controller.Fail("params", "only for the baselines lqr, pid and smc");
  }
  if (controller.Has("gains") || (sc.controller_enabled && backstepping)) {
    sc.gains = ParseGainsNode(controller.Object("gains"));
  } else {
    sc.gains = PlaceholderGains(sc.model->r());
  }
  {
    std::string error;
    if (!sc.gains.IsValid(sc.model->r(), &error)) {
      throw ConfigError(origin + ": controller.gains." + error);
    }
  }
  const std::vector<double> d_hat0 = controller.Numbers("d_hat0", {0.0, 0.0});
  if (d_hat0.size() != 2) controller.Fail("d_hat0", "needs 2 entries [d1_hat(0), d2_hat(0)]");
  sc.d1_hat0 = d_hat0[0];
  sc.d2_hat0 = d_hat0[1];

  if (root.Has("timing")) {
    const Node t = root.Object("timing");
    t.RejectUnknownKeys({"duration_s", "controller_period_s", "plant_substeps", "mode"});
    sc.timing.duration_s = t.Number("duration_s", sc.timing.duration_s);
    sc.timing.controller_period_s = t.Number("controller_period_s", sc.timing.controller_period_s);
    sc.timing.plant_substeps = t.Integer("plant_substeps", sc.timing.plant_substeps);
    const std::string mode = t.String("mode", "sampled");
    if (mode == "sampled") {
      sc.timing.mode = SimulationMode::kSampled;
    } else if (mode == "continuous") {
      sc.timing.mode = SimulationMode::kContinuous;
    } else {
      t.Fail("mode", "must be \"sampled\" or \"continuous\" (got \"" + mode + "\")");
    }
  }
  if (vehicle_plant) {
    VehicleSensorConfig config = VehicleSensorConfig::Noiseless();
    if (root.Has("sensors")) {
      const Node s = root.Object("sensors");
      if (s.String("type", "vehicle") != "vehicle") {
        s.Fail("type", "the vehicle plant is measured by the \"vehicle\" sensors");
      }
      config = ParseVehicleSensors(s);
    }
    sc.sensors.seed = config.seed;
    sc.measurement =
        std::make_shared<VehicleSensors>(vehicle_plant, config, sc.timing.controller_period_s);
  } else if (root.Has("sensors")) {
    const Node s = root.Object("sensors");
    s.RejectUnknownKeys({"noise_std", "latency_s", "period_s", "seed"});
    sc.sensors.noise_std = s.Numbers("noise_std", {});
    sc.sensors.latency_s = s.Number("latency_s", 0.0);
    sc.sensors.period_s = s.Number("period_s", 0.0);
    sc.sensors.seed = s.Unsigned("seed", 1);
  }
  if (root.Has("actuator")) {
    const Node a = root.Object("actuator");
    a.RejectUnknownKeys({"u_min", "u_max", "lag_s", "controller_knows_limits"});
    sc.actuator.u_min = a.NumberOrInfinity("u_min", -kInf);
    sc.actuator.u_max = a.NumberOrInfinity("u_max", kInf);
    sc.actuator.lag_s = a.Number("lag_s", 0.0);
    sc.actuator.controller_knows_limits = a.Bool("controller_knows_limits", true);
  }
  if (root.Has("divergence")) {
    const Node d = root.Object("divergence");
    d.RejectUnknownKeys({"state_limit"});
    sc.divergence.state_limit = d.Number("state_limit", sc.divergence.state_limit);
  }
  if (root.Has("metrics")) {
    const Node m = root.Object("metrics");
    m.RejectUnknownKeys({"window_start_s", "window_end_s", "z2_after_s"});
    sc.metrics.window_start_s = m.Number("window_start_s", 0.0);
    sc.metrics.window_end_s = m.NumberOrInfinity("window_end_s", kInf);
    sc.metrics.z2_after_s = m.Number("z2_after_s", sc.metrics.z2_after_s);
  }
  try {
    sc.Validate();
  } catch (const ConfigError& e) {
    throw ConfigError(origin + ": " + e.what());
  }
  return sc;
}

Maneuver ParseManeuver(const std::string& text, const std::string& origin) {
  const Json json = io::ParseJson(text, origin);
  const Node root(json, origin, "");
  root.RejectUnknownKeys({"name", "vehicle", "speed_kmh", "road", "driver", "duration_s",
                          "steering_wheel", "brake_force", "sensors", "log_rate_hz", "timing"});
  Maneuver m;
  Scenario& sc = m.scenario;
  sc.name = root.String("name", "maneuver");
  sc.description = root.String("description", "");
  const VehicleParams vehicle = ParseVehicleRef(root, "vehicle");
  m.vehicle_name = vehicle.name;
  m.speed_kmh = root.Number("speed_kmh");
  if (!(m.speed_kmh > 0.0)) root.Fail("speed_kmh", "must be > 0");
  RoadConfig road;
  if (root.Has("road")) road = ParseRoad(root.Object("road"));
  DriverConfig driver;
  if (root.Has("driver")) driver = ParseDriver(root.Object("driver"), m.speed_kmh / 3.6);
  std::shared_ptr<const VehicleTruthPlant> plant;
  try {
    plant = std::make_shared<VehicleTruthPlant>(vehicle, std::move(road), driver);
  } catch (const ConfigError& e) {
    root.Fail("vehicle", e.what());
  }
  sc.plant = plant;
  sc.model = MakeLateralErrorModel(LateralErrorCoefficients(vehicle, m.speed_kmh / 3.6));
  sc.controller_enabled = false;
  sc.gains = PlaceholderGains(2);
  sc.w = {ParseTimeSignal(root, "steering_wheel", /*input=*/true)};
  sc.w_names = {"steering_wheel"};
  sc.open_loop_u = ParseTimeSignal(root, "brake_force", /*input=*/true);
  sc.timing.duration_s = root.Number("duration_s");
  sc.timing.controller_period_s = 1e-3;
  sc.timing.plant_substeps = 2;
  if (root.Has("timing")) {
    const Node t = root.Object("timing");
    t.RejectUnknownKeys({"controller_period_s", "plant_substeps"});
    sc.timing.controller_period_s = t.Number("controller_period_s", sc.timing.controller_period_s);
    sc.timing.plant_substeps = t.Integer("plant_substeps", sc.timing.plant_substeps);
  }
  m.log_rate_hz = root.Number("log_rate_hz", m.log_rate_hz);
  if (!(m.log_rate_hz > 0.0) || m.log_rate_hz > 1.0 / sc.timing.controller_period_s) {
    root.Fail("log_rate_hz", "must be in (0, 1/controller_period_s]");
  }
  VehicleSensorConfig config;  // default noise
  if (root.Has("sensors")) config = ParseVehicleSensors(root.Object("sensors"));
  sc.sensors.seed = config.seed;
  sc.x0.assign(VehicleTruthPlant::kNumStates, 0.0);
  plant->InitialState(m.speed_kmh / 3.6, sc.x0.data());
  try {
    sc.measurement = std::make_shared<VehicleSensors>(plant, config, sc.timing.controller_period_s);
    sc.Validate();
  } catch (const ConfigError& e) {
    throw ConfigError(origin + ": " + e.what());
  }
  return m;
}

Maneuver LoadManeuver(const std::string& path) {
  return ParseManeuver(io::ReadConfigText(path), path);
}

Scenario LoadScenario(const std::string& path) {
  return ParseScenario(io::ReadConfigText(path), path);
}

Gains ParseGains(const std::string& text, const std::string& origin) {
  const Json json = io::ParseJson(text, origin);
  const Node root(json, origin, "");
  if (root.Has("gains")) return ParseGainsNode(root.Object("gains"));
  return ParseGainsNode(root);
}

Gains LoadGains(const std::string& path) { return ParseGains(io::ReadConfigText(path), path); }

void ApplyGainsFile(const std::string& path, Scenario* scenario) {
  const Json json = io::LoadJsonFile(path);
  const Node root(json, path, "");
  if (root.Has("controller")) {
    const Node c = root.Object("controller");
    const ControllerType type = ParseControllerType(c);
    if (type.kind != ControllerKind::kBackstepping) {
      scenario->controller_kind = type.kind;
      scenario->controller_enabled = true;
      scenario->baseline =
          ParseBaselineParams(c.Object("params"), scenario->controller_kind, scenario->model->n());
      return;
    }
    scenario->controller_kind = ControllerKind::kBackstepping;
    scenario->observer = type.observer;
  }
  scenario->gains = root.Has("gains") ? ParseGainsNode(root.Object("gains")) : ParseGainsNode(root);
}

std::string ControllerToJson(const ControllerSpec& spec, int n) {
  Json j;
  j["type"] = spec.Name();
  const BaselineParams& p = spec.baseline;
  switch (spec.kind) {
    case ControllerKind::kBackstepping:
      j["gains"] = Json::parse(GainsToJson(spec.gains));
      break;
    case ControllerKind::kLqr:
      j["params"] = {{"q_int", p.lqr_q_int},
                     {"q", std::vector<double>(p.lqr_q.begin(), p.lqr_q.begin() + n)},
                     {"r", p.lqr_r}};
      break;
    case ControllerKind::kPid:
      j["params"] = {{"kp", p.pid_kp}, {"ki", p.pid_ki}, {"kd", p.pid_kd}};
      break;
    case ControllerKind::kSmc:
      j["params"] = {{"c", std::vector<double>(p.smc_c.begin(), p.smc_c.begin() + (n - 1))},
                     {"k", p.smc_k},
                     {"phi", p.smc_phi}};
      break;
  }
  return j.dump(2);
}

std::string GainsToJson(const Gains& g, int indent) {
  Json j;
  j["sigma"] = g.sigma;
  j["k_s1"] = g.k_s1;
  j["k_z1"] = g.k_z1;
  j["k_z2"] = g.k_z2;
  j["eps1"] = g.eps1;
  j["eps2"] = g.eps2;
  Json s;
  s["source"] = ToString(g.s2d.kind);
  if (g.s2d.kind == S2dSourceKind::kDifference) s["tau"] = g.s2d.tau;
  if (g.s2d.kind == S2dSourceKind::kLevant) {
    s["L"] = g.s2d.L;
    s["lambda0"] = g.s2d.lambda0;
    s["lambda1"] = g.s2d.lambda1;
    s["substeps"] = g.s2d.substeps;
  }
  j["s2d"] = s;
  return j.dump(indent);
}

}  // namespace bstune

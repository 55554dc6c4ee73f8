#include "bstune/io/scenario_io.h"

#include <cmath>
#include <limits>
#include <numbers>

#include "bstune/model/plants.h"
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
void ParseTerm(const Node& node, bool allow_state, std::vector<TimeTerm>* time_terms,
               std::vector<StateTerm>* state_terms) {
  const std::string type = node.String("type");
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
  } else if (type == "paper") {
    node.RejectUnknownKeys({"type", "a", "omega", "amplitude"});
    const TimeSignal s = TimeSignal::PaperReference(
        node.Number("a", 2.0), node.Number("omega", 0.2), node.Number("amplitude", 1.0));
    for (const TimeTerm& t : s.terms()) time_terms->push_back(t);
  } else {
    node.Fail("type", "unknown term type \"" + type +
                          "\" (expected constant, sin, cos, linear, exp_sin, polynomial, step, "
                          "smooth_step, paper)");
  }
}

void ParseTerms(const Node& parent, const std::string& key, bool allow_state,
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
    ParseTerm(parent.Object(key), allow_state, time_terms, state_terms);
    return;
  }
  const size_t count = parent.ArraySize(key);
  for (size_t i = 0; i < count; ++i) {
    ParseTerm(parent.Element(key, i), allow_state, time_terms, state_terms);
  }
}

TimeSignal ParseTimeSignal(const Node& parent, const std::string& key) {
  std::vector<TimeTerm> terms;
  ParseTerms(parent, key, /*allow_state=*/false, &terms, nullptr);
  return TimeSignal(std::move(terms));
}

Disturbance ParseDisturbance(const Node& parent, const std::string& key, int n) {
  std::vector<TimeTerm> terms;
  std::vector<StateTerm> state_terms;
  ParseTerms(parent, key, /*allow_state=*/true, &terms, &state_terms);
  for (const StateTerm& s : state_terms) {
    if (s.state >= n) {
      parent.Fail(key, "refers to x" + std::to_string(s.state + 1) +
                           " but the plant has n = " + std::to_string(n));
    }
  }
  return Disturbance(TimeSignal(std::move(terms)), std::move(state_terms));
}

std::shared_ptr<const CoupledModel> ParseModel(const Node& node) {
  const std::string type = node.String("type");
  try {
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
  node.Fail("type", "unknown plant type \"" + type + "\" (expected paper_81 or linear)");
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
                          "initial_state", "controller", "timing", "sensors", "actuator",
                          "divergence", "metrics"});
  Scenario sc;
  sc.name = root.String("name", "scenario");
  sc.description = root.String("description", "");

  const std::shared_ptr<const CoupledModel> plant_model = ParseModel(root.Object("plant"));
  sc.model = root.Has("model") ? ParseModel(root.Object("model")) : plant_model;
  const int n = plant_model->n();

  Disturbance d1, d2;
  if (root.Has("disturbances")) {
    const Node d = root.Object("disturbances");
    d.RejectUnknownKeys({"d1", "d2"});
    d1 = ParseDisturbance(d, "d1", n);
    d2 = ParseDisturbance(d, "d2", n);
  }
  sc.plant = MakeCoupledTruthPlant(plant_model, std::move(d1), std::move(d2));

  sc.reference = ParseTimeSignal(root, "reference");

  if (root.Has("w")) {
    const size_t count = root.ArraySize("w");
    for (size_t i = 0; i < count; ++i) {
      const Node w = root.Element("w", i);
      w.RejectUnknownKeys({"name", "signal"});
      sc.w_names.push_back(w.String("name", "w" + std::to_string(i + 1)));
      sc.w.push_back(ParseTimeSignal(w, "signal"));
    }
  }
  if (static_cast<int>(sc.w.size()) != plant_model->num_w()) {
    root.Fail("w", "the plant needs " + std::to_string(plant_model->num_w()) +
                       " exogenous signals (got " + std::to_string(sc.w.size()) + ")");
  }

  sc.x0 = root.Numbers("initial_state", std::vector<double>(static_cast<size_t>(n), 0.0));
  if (static_cast<int>(sc.x0.size()) != n) {
    root.Fail("initial_state", "needs n = " + std::to_string(n) + " entries (got " +
                                   std::to_string(sc.x0.size()) + ")");
  }

  const Node controller = root.Object("controller");
  controller.RejectUnknownKeys({"type", "gains", "d_hat0"});
  const std::string ctype = controller.String("type", "backstepping_dob_sta");
  if (ctype != "backstepping_dob_sta") {
    controller.Fail("type", "unknown controller \"" + ctype + "\" (expected backstepping_dob_sta)");
  }
  sc.gains = ParseGainsNode(controller.Object("gains"));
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
  if (root.Has("sensors")) {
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

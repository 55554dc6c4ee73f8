#include "controller_io.h"

#include <set>
#include <string>
#include <vector>

#include "bstune/io/scenario_io.h"

namespace bstune::io {

namespace {

using Shape = ParamInfo::Shape;

// The keys of a table's parameters in one group ("" or "s2d").
std::set<std::string> KeysOf(ControllerKind kind, const std::string& group) {
  std::set<std::string> keys;
  for (const ParamInfo& p : ParameterTable(kind)) {
    if (group == p.group) keys.insert(p.name);
  }
  return keys;
}

// The table's parameters of `group` from `node` into spec (n, r: array lengths).
void ReadGroup(const Node& node, const std::string& group, int n, int r, ControllerSpec* spec) {
  for (const ParamInfo& p : ParameterTable(spec->kind)) {
    if (group != p.group) continue;
    if (!node.Has(p.name)) {
      // A required one fails here: "missing (a number is required)" (or an array).
      if (p.required)
        p.shape == Shape::kArray ? (void)node.Numbers(p.name) : (void)node.Number(p.name);
      continue;
    }
    switch (p.shape) {
      case Shape::kScalar:
        *p.field(spec, 0) = node.Number(p.name);
        break;
      case Shape::kInteger:
        *p.integer(spec) = node.Integer(p.name, *p.integer(spec));
        break;
      case Shape::kArray: {
        const std::vector<double> v = node.Numbers(p.name);
        if (p.length == ParamInfo::Length::kR) {  // σ: a vector of any size, checked with r
          spec->gains.sigma = v;
          break;
        }
        const int length = ParameterLength(p, n, r);
        if (static_cast<int>(v.size()) != length) {
          node.Fail(p.name, "needs " + std::to_string(length) + " entries (got " +
                                std::to_string(v.size()) + ")");
        }
        for (int i = 0; i < length; ++i) *p.field(spec, i) = v[static_cast<size_t>(i)];
        break;
      }
    }
  }
}

// The table's parameters of `group` as JSON (source-specific ones only for their source).
void WriteGroup(const ControllerSpec& spec, const std::string& group, int n, int r, Json* out) {
  ControllerSpec& s = const_cast<ControllerSpec&>(spec);  // the accessors only read here
  for (const ParamInfo& p : ParameterTable(spec.kind)) {
    if (group != p.group) continue;
    if (p.source_specific && p.source != spec.gains.s2d.kind) continue;
    switch (p.shape) {
      case Shape::kScalar:
        (*out)[p.name] = *p.field(&s, 0);
        break;
      case Shape::kInteger:
        (*out)[p.name] = *p.integer(&s);
        break;
      case Shape::kArray: {
        std::vector<double> v;
        const int length = ParameterLength(p, n, r);
        for (int i = 0; i < length; ++i) v.push_back(*p.field(&s, i));
        (*out)[p.name] = v;
        break;
      }
    }
  }
}

}  // namespace

ControllerKind ParseControllerKind(const Node& node) {
  const std::string name = node.String("type", ToString(ControllerKind::kBackstepping));
  const std::optional<ControllerKind> kind = ControllerKindFromString(name);
  if (!kind) {
    node.Fail("type", "unknown controller \"" + name +
                          "\" (expected one of: " + ControllerKindNames() + ")");
  }
  return *kind;
}

// "schedule": {"speed_kmh": [v…], "k_s1": [one per speed], "sigma": [[σ…] per speed], …}: the
// scheduled gains (the unlisted ones from the fixed gains) at every speed.
std::vector<ScheduledGains> ParseSchedule(const Node& node, const Gains& base) {
  std::set<std::string> keys = {"speed_kmh", "sigma"};
  for (const ScheduledScalar& s : kScheduledScalars) keys.insert(s.name);
  node.RejectUnknownKeys(keys);
  const std::vector<double> speeds = node.Numbers("speed_kmh");
  if (speeds.empty()) node.Fail("speed_kmh", "needs at least one speed");
  if (speeds.size() > kMaxSchedulePoints) {
    node.Fail("speed_kmh", "at most " + std::to_string(kMaxSchedulePoints) + " speeds");
  }
  // Every point starts as the fixed gains; a listed gain gives one value per speed.
  std::vector<ScheduledGains> points(speeds.size());
  for (size_t i = 0; i < speeds.size(); ++i) {
    points[i].speed_mps = speeds[i] / 3.6;
    points[i].sigma = base.sigma;
    for (const ScheduledScalar& s : kScheduledScalars) points[i].*s.point = base.*s.fixed;
  }
  for (const ScheduledScalar& s : kScheduledScalars) {
    if (!node.Has(s.name)) continue;
    const std::vector<double> v = node.Numbers(s.name);
    if (v.size() != speeds.size()) {
      node.Fail(s.name, "needs one value per speed (" + std::to_string(speeds.size()) + ")");
    }
    for (size_t i = 0; i < v.size(); ++i) points[i].*s.point = v[i];
  }
  if (node.Has("sigma")) {
    const size_t count = node.ArraySize("sigma");
    if (count != speeds.size()) {
      node.Fail("sigma", "needs one σ vector per speed (" + std::to_string(speeds.size()) + ")");
    }
    for (size_t i = 0; i < count; ++i) {
      const Json& row = node.json().at("sigma").at(i);
      if (!row.is_array()) node.Fail("sigma", "needs an array of σ values per speed");
      points[i].sigma.clear();
      for (const Json& x : row) {
        if (!x.is_number()) node.Fail("sigma", "needs numbers");
        points[i].sigma.push_back(x.get<double>());
      }
    }
  }
  return points;
}

Gains ParseGainsNode(const Node& node) {
  std::set<std::string> keys = KeysOf(ControllerKind::kBackstepping, "");
  keys.insert("s2d");
  keys.insert("schedule");
  node.RejectUnknownKeys(keys);
  ControllerSpec spec;  // the proposed controller: its table holds the gains
  ReadGroup(node, "", 0, 0, &spec);
  if (node.Has("s2d")) {
    const Node s = node.Object("s2d");
    std::set<std::string> s2d_keys = KeysOf(ControllerKind::kBackstepping, "s2d");
    s2d_keys.insert("source");
    s.RejectUnknownKeys(s2d_keys);
    const std::string source = s.String("source", "model");
    const std::optional<S2dSourceKind> kind = S2dSourceFromString(source);
    if (!kind) {
      s.Fail("source", "unknown s2d source '" + source + "' (expected " + kS2dSourceNames + ")");
    }
    spec.gains.s2d.kind = *kind;
    ReadGroup(s, "s2d", 0, 0, &spec);
  }
  if (node.Has("schedule"))
    spec.gains.schedule = ParseSchedule(node.Object("schedule"), spec.gains);
  return spec.gains;
}

void ParseParams(const Node& node, int n, int r, ControllerSpec* spec) {
  const std::set<std::string> keys = KeysOf(spec->kind, "");
  node.RejectUnknownKeys(keys);
  ReadGroup(node, "", n, r, spec);
}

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

ControllerBlock ParseControllerBlock(const Node& controller, int n, int r) {
  controller.RejectUnknownKeys({"type", "gains", "params", "d_hat0", "start_s"});
  ControllerBlock block;
  ControllerSpec& spec = block.spec;
  spec.kind = ParseControllerKind(controller);
  block.start_s = controller.Number("start_s", 0.0);
  const bool baseline = !IsBackstepping(spec.kind) && spec.kind != ControllerKind::kNone;
  if (baseline) {
    if (!controller.Has("params")) {
      controller.Fail("params",
                      std::string("missing (the ") + ToString(spec.kind) + " parameters)");
    }
    ParseParams(controller.Object("params"), n, r, &spec);
  } else if (controller.Has("params")) {
    controller.Fail("params", "only for the baselines lqr, pid and smc");
  }
  if (controller.Has("gains") || IsBackstepping(spec.kind)) {
    spec.gains = ParseGainsNode(controller.Object("gains"));
  } else {
    spec.gains = PlaceholderGains(r);
  }
  if (auto e = spec.gains.Check(r))
    throw e->Within(controller.FieldName("gains")).In(controller.origin());
  const std::vector<double> d_hat0 = controller.Numbers("d_hat0", {0.0, 0.0});
  if (d_hat0.size() != 2) controller.Fail("d_hat0", "needs 2 entries [d1_hat(0), d2_hat(0)]");
  block.d1_hat0 = d_hat0[0];
  block.d2_hat0 = d_hat0[1];
  return block;
}

EstimatorScales ParseEstimatorScales(const Node& node) {
  std::set<std::string> keys;
  for (const ParamInfo& p : EstimatorParameterTable()) keys.insert(p.name);
  node.RejectUnknownKeys(keys);
  ControllerSpec spec;
  for (const ParamInfo& p : EstimatorParameterTable()) {
    if (!node.Has(p.name)) continue;
    const double v = node.Number(p.name);
    if (!(v > 0.0) || !std::isfinite(v)) node.Fail(p.name, "must be finite and > 0");
    *p.field(&spec, 0) = v;
  }
  return spec.estimator;
}

Json EstimatorScalesJson(const EstimatorScales& scales) {
  ControllerSpec spec;
  spec.estimator = scales;
  Json j = Json::object();
  for (const ParamInfo& p : EstimatorParameterTable()) {
    const double v = *p.field(&spec, 0);
    if (!std::isnan(v)) j[p.name] = v;
  }
  return j;
}

Json GainsJson(const Gains& gains) {
  ControllerSpec spec;
  spec.gains = gains;
  Json j;
  WriteGroup(spec, "", 0, static_cast<int>(gains.sigma.size()), &j);
  Json s;
  s["source"] = ToString(gains.s2d.kind);
  WriteGroup(spec, "s2d", 0, 0, &s);
  j["s2d"] = s;
  if (!gains.schedule.empty()) {
    Json schedule = {{"speed_kmh", Json::array()}, {"sigma", Json::array()}};
    for (const ScheduledGains& p : gains.schedule) {
      schedule["speed_kmh"].push_back(p.speed_mps * 3.6);
      schedule["sigma"].push_back(p.sigma);
      for (const ScheduledScalar& s : kScheduledScalars) schedule[s.name].push_back(p.*s.point);
    }
    j["schedule"] = schedule;
  }
  return j;
}

Json ControllerJson(const ControllerSpec& spec, int n) {
  Json j;
  j["type"] = spec.Name();
  if (IsBackstepping(spec.kind)) {
    j["gains"] = GainsJson(spec.gains);
  } else if (spec.kind != ControllerKind::kNone) {
    Json params;
    WriteGroup(spec, "", n, static_cast<int>(spec.gains.sigma.size()), &params);
    j["params"] = params;
  }
  return j;
}

}  // namespace bstune::io

namespace bstune {

std::string ControllerToJson(const ControllerSpec& spec, int n) {
  return io::ControllerJson(spec, n).dump(2);
}

std::string GainsToJson(const Gains& gains, int indent) {
  return io::GainsJson(gains).dump(indent);
}

}  // namespace bstune

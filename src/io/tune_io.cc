#include "bstune/io/tune_io.h"

#include <ceres/version.h>
#include <nlopt.h>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "bstune/identify/model_io.h"
#include "bstune/io/atomic_file.h"
#include "bstune/io/output.h"
#include "bstune/io/scenario_io.h"
#include "json_config.h"
#include "set_spec.h"

namespace bstune {

using io::Json;
using io::JsonNumber;
using io::Node;

namespace {

std::string Short(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

// Puts `value` at the dotted path ("plant.speed_kmh"; "" = the root) of the merge patch
// `patch`, keeping its nulls (they delete keys when the patch is applied).
void SetAt(Json* patch, const std::string& dotted, const Json& value) {
  if (dotted.empty()) {
    *patch = value;
    return;
  }
  Json* node = patch;
  std::stringstream ss(dotted);
  std::vector<std::string> keys;
  for (std::string k; std::getline(ss, k, '.');) keys.push_back(k);
  for (size_t i = 0; i + 1 < keys.size(); ++i) {
    if (!node->is_object()) *node = Json::object();
    node = &(*node)[keys[i]];
  }
  if (!node->is_object()) *node = Json::object();
  (*node)[keys.back()] = value;
}

// The model-uncertainty values of an axis: the nominal model and ±k standard deviations along
// each principal axis of the (C_f, C_r, I_z) covariance (grey-box), or along each identifiable
// coefficient (free). Each value is the plant node's patch.
void ModelUncertaintyValues(const Node& node, const std::string& job_origin,
                            std::vector<Json>* values, std::vector<std::string>* labels) {
  node.RejectUnknownKeys({"file", "k_sigma", "nominal"});
  const ModelFile f = LoadModelFile(io::ResolvePath(job_origin, node.String("file")));
  const double k = node.Number("k_sigma", 2.0);
  if (!(k >= 0.0)) node.Fail("k_sigma", "must be >= 0");
  auto coefficients_json = [](const LateralCoefficients& c) {
    Json j;
    const auto v = c.Values();
    for (int i = 0; i < 11; ++i) j[LateralCoefficients::kNames[i]] = v[i];
    return j;
  };
  auto vehicle_json = [](const VehicleParams& v) {
    return Json{{"name", v.name}, {"m", v.m},   {"Iz", v.Iz}, {"lf", v.lf},
                {"lr", v.lr},     {"tw", v.tw}, {"Cf", v.Cf}, {"Cr", v.Cr}};
  };
  const std::string ks = Short(k);
  if (f.grey_box) {
    auto patch = [&](const VehicleParams& v) {
      return Json{{"file", nullptr}, {"coefficients", nullptr}, {"vehicle", vehicle_json(v)}};
    };
    if (node.Bool("nominal", true)) {
      values->push_back(patch(f.vehicle));
      labels->push_back("nominal");
    }
    Eigen::Matrix3d cov;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) cov(i, j) = f.physical_covariance[i][j];
    }
    if (!cov.allFinite()) node.Fail("file", f.path + ": the covariance is not finite");
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    for (int d = 2; d >= 0; --d) {  // largest variance first
      const double lambda = eig.eigenvalues()(d);
      if (!(lambda > 0.0)) continue;
      const Eigen::Vector3d step = k * std::sqrt(lambda) * eig.eigenvectors().col(d);
      for (int sign : {+1, -1}) {
        VehicleParams v = f.vehicle;
        v.Cf += sign * step(0);
        v.Cr += sign * step(1);
        v.Iz += sign * step(2);
        if (!(v.Cf > 0.0 && v.Cr > 0.0 && v.Iz > 0.0)) {
          node.Fail("k_sigma", "moves C_f, C_r or I_z of " + f.path + " below zero");
        }
        values->push_back(patch(v));
        labels->push_back((sign > 0 ? "+" : "-") + ks + "σ[" + std::to_string(3 - d) + "]");
      }
    }
    return;
  }
  auto patch = [&](const LateralCoefficients& c) {
    return Json{{"file", nullptr},
                {"vehicle", nullptr},
                {"speed_kmh", nullptr},
                {"coefficients", coefficients_json(c)}};
  };
  if (node.Bool("nominal", true)) {
    values->push_back(patch(f.coefficients));
    labels->push_back("nominal");
  }
  const auto base = f.coefficients.Values();
  for (int i = 0; i < 11; ++i) {
    if (!std::isfinite(f.std[i]) || !(f.std[i] > 0.0)) continue;
    for (int sign : {+1, -1}) {
      LateralCoefficients c = f.coefficients;
      double* fields[] = {&c.a22,  &c.a23,  &c.a24,  &c.a42,  &c.a43, &c.a44,
                          &c.b_d2, &c.b_d4, &c.b_w2, &c.b_w4, &c.b_F4};
      *fields[i] = base[i] + sign * k * f.std[i];
      values->push_back(patch(c));
      labels->push_back(std::string(LateralCoefficients::kNames[i]) + (sign > 0 ? "+" : "-") + ks +
                        "σ");
    }
  }
}

}  // namespace

Json MergePatch(const Node& root, const std::string& key) {
  const Json& v = root.json().at(key);
  if (!v.is_object()) root.Fail(key, "must be an object (a merge patch)");
  return v;
}

std::string PatchedScenarioText(const Node& root, std::string* scenario_path) {
  *scenario_path = io::ResolvePath(root.origin(), root.String("scenario"));
  Json scenario = io::LoadJsonFile(*scenario_path);
  if (root.Has("patch")) scenario.merge_patch(MergePatch(root, "patch"));
  return scenario.dump();
}

ScenarioSetSpec ParseSetSpec(const Node& node, const std::string& job_origin) {
  node.RejectUnknownKeys({"seeds", "seed_per_case", "axes"});
  ScenarioSetSpec spec;
  spec.seed_per_case = node.Bool("seed_per_case", false);
  if (node.Has("seeds")) {
    const size_t count = node.ArraySize("seeds");
    for (size_t i = 0; i < count; ++i) {
      const Json& v = node.json().at("seeds").at(i);
      if (!v.is_number_unsigned() || v.get<uint64_t>() == 0) {
        node.Fail("seeds[" + std::to_string(i) + "]", "must be an integer > 0");
      }
      spec.seeds.push_back(v.get<uint64_t>());
    }
  }
  if (spec.seed_per_case && spec.seeds.size() > 1) {
    node.Fail("seeds", "with seed_per_case, give at most one (the first case's) seed");
  }
  if (node.Has("axes")) {
    const size_t count = node.ArraySize("axes");
    for (size_t a = 0; a < count; ++a) {
      const Node axis = node.Element("axes", a);
      axis.RejectUnknownKeys({"name", "set", "values", "model_uncertainty"});
      ScenarioSetSpec::Axis ax;
      ax.name = axis.String("name", "axis" + std::to_string(a + 1));
      std::vector<std::string> paths;
      if (!axis.Has("set")) axis.Fail("set", "missing (the scenario paths this axis sets)");
      const Json& set = axis.json().at("set");
      if (set.is_string()) {
        paths.push_back(set.get<std::string>());
      } else if (set.is_array()) {
        for (const Json& p : set) {
          if (!p.is_string()) axis.Fail("set", "must be a path or an array of paths");
          paths.push_back(p.get<std::string>());
        }
      } else {
        axis.Fail("set", "must be a path (\"plant.speed_kmh\") or an array of paths");
      }
      std::vector<Json> values;
      std::vector<std::string> labels;
      if (axis.Has("model_uncertainty")) {
        if (axis.Has("values")) axis.Fail("values", "not with model_uncertainty");
        ModelUncertaintyValues(axis.Object("model_uncertainty"), job_origin, &values, &labels);
        ax.model_uncertainty = true;
      } else {
        const size_t nv = axis.ArraySize("values");
        if (nv == 0) axis.Fail("values", "needs at least one value");
        for (size_t i = 0; i < nv; ++i) {
          const Json& v = axis.json().at("values").at(i);
          values.push_back(v);
          labels.push_back(
              v.is_number() ? Short(v.get<double>())
                            : (v.is_string() ? v.get<std::string>() : "#" + std::to_string(i + 1)));
        }
      }
      for (size_t i = 0; i < values.size(); ++i) {
        Json patch = Json::object();
        for (const std::string& p : paths) SetAt(&patch, p, values[i]);
        ax.patches.push_back(patch.dump());
        ax.labels.push_back(ax.name + "=" + labels[i]);
      }
      spec.axes.push_back(std::move(ax));
    }
  }
  return spec;
}

namespace {

TuneVariable ParseVariable(const Node& v, const ControllerSpec& start, int n, int r,
                           const std::vector<S2dSourceKind>& sources) {
  v.RejectUnknownKeys({"name", "min", "max", "log", "fixed", "value", "start"});
  TuneVariable t;
  t.name = v.String("name");
  const auto names = TunableNames(start.kind, n, r);
  if (std::find(names.begin(), names.end(), t.name) == names.end()) {
    std::string list;
    for (const std::string& name : names) list += (list.empty() ? "" : ", ") + name;
    v.Fail("name", "\"" + t.name + "\" is not a tunable parameter of " + start.Name() +
                       " for n = " + std::to_string(n) + ", r = " + std::to_string(r) + " (" +
                       list + ")");
  }
  auto uses = [&](S2dSourceKind k) {
    return std::find(sources.begin(), sources.end(), k) != sources.end();
  };
  if (t.name == "tau" && !uses(S2dSourceKind::kDifference)) {
    v.Fail("name",
           "tau is a parameter of the s2d source \"difference\", which the job does not "
           "use (see s2d_sources)");
  }
  if (t.name == "L" && !uses(S2dSourceKind::kLevant)) {
    v.Fail("name",
           "L is a parameter of the s2d source \"levant\", which the job does not use "
           "(see s2d_sources)");
  }
  t.start = GetGain(start, t.name);
  t.fixed = v.Bool("fixed", false);
  if (v.Has("value")) {
    if (!t.fixed) v.Fail("value", "only for a fixed variable (use \"start\" for a free one)");
    t.start = v.Number("value");
  }
  if (t.fixed) return t;
  if (v.Has("start")) t.start = v.Number("start");
  t.min = v.Number("min");
  t.max = v.Number("max");
  t.log = v.Bool("log", true);
  if (!(t.min < t.max)) v.Fail("max", "must be > min");
  if (t.log && !(t.min > 0.0)) v.Fail("min", "must be > 0 for a log-scaled variable");
  return t;
}

Gains ParseGainsValue(const Node& parent, const std::string& key) {
  const Json& v = parent.json().at(key);
  if (v.is_string()) return LoadGains(io::ResolvePath(parent.origin(), v.get<std::string>()));
  if (!v.is_object()) parent.Fail(key, "must be a gains object or a GAINS.json path");
  return ParseGains(v.dump(), parent.origin() + ": " + parent.FieldName(key));
}

}  // namespace

TuneJob ParseTuneJob(const std::string& text, const std::string& origin) {
  const Json json = io::ParseJson(text, origin);
  const Node root(json, origin, "");
  root.RejectUnknownKeys({"name", "scenario", "patch", "start", "compare", "variables",
                          "s2d_sources", "set", "validation", "cost", "algorithm", "pareto"});
  TuneJob job;
  job.path = origin;
  job.name = root.String("name", std::filesystem::path(origin).stem().string());
  job.description = root.String("description", "");
  job.scenario_text = PatchedScenarioText(root, &job.scenario_path);
  const Json scenario = Json::parse(job.scenario_text);
  const Scenario nominal = NominalScenario(job);
  const int r = nominal.model->r();
  const int n = nominal.model->n();
  // The controller to tune is the scenario's (the proposed one, or a baseline with its params);
  // "start" replaces its gains.
  job.start = nominal.Controller();
  if (root.Has("start")) job.start.gains = ParseGainsValue(root, "start");
  {
    std::string error;
    if (!job.start.gains.IsValid(r, &error)) root.Fail("start", error);
  }
  if (root.Has("compare")) {
    const size_t count = root.ArraySize("compare");
    for (size_t i = 0; i < count; ++i) {
      const Node c = root.Element("compare", i);
      c.RejectUnknownKeys({"name", "gains"});
      if (!c.Has("gains")) c.Fail("gains", "missing");
      ControllerSpec spec;  // the proposed controller with these gains
      spec.gains = ParseGainsValue(c, "gains");
      job.compare.emplace_back(c.String("name", "compare" + std::to_string(i + 1)), spec);
    }
  }
  // Every tunable gain, fixed at the start unless the job frees it.
  for (const std::string& name : TunableNames(job.start.kind, n, r)) {
    TuneVariable v;
    v.name = name;
    v.start = GetGain(job.start, name);
    v.fixed = true;
    job.variables.push_back(v);
  }
  // The ṡ₂d sources to tune (each on its own, the best kept); the start's source first.
  job.sources = {job.start.gains.s2d.kind};
  if (root.Has("s2d_sources")) {
    const size_t count = root.ArraySize("s2d_sources");
    for (size_t i = 0; i < count; ++i) {
      const Json& v = json.at("s2d_sources").at(i);
      if (!v.is_string()) root.Fail("s2d_sources", "must be an array of source names");
      S2dSourceKind kind;
      try {
        kind = S2dSourceFromString(v.get<std::string>());
      } catch (const ConfigError& e) {
        root.Fail("s2d_sources[" + std::to_string(i) + "]", e.what());
      }
      if (std::find(job.sources.begin(), job.sources.end(), kind) == job.sources.end()) {
        job.sources.push_back(kind);
      }
    }
  }
  if (!root.Has("variables")) root.Fail("variables", "missing (the gains to tune)");
  const size_t nv = root.ArraySize("variables");
  for (size_t i = 0; i < nv; ++i) {
    const Node v = root.Element("variables", i);
    TuneVariable t = ParseVariable(v, job.start, n, r, job.sources);
    for (TuneVariable& existing : job.variables) {
      if (existing.name == t.name) existing = t;
    }
    SetGain(&job.start, t.name, t.start);  // a fixed value, or a free variable's "start"
    if (!t.fixed) {
      const double s = t.start;
      if (s < t.min || s > t.max) {
        job.warnings.push_back(t.name + ": the start " + Short(s) + " is outside [" + Short(t.min) +
                               ", " + Short(t.max) +
                               "]; the search starts from the nearest bound, the start is still "
                               "evaluated as it is");
      }
    }
  }
  if (root.Has("set")) job.set_spec = ParseSetSpec(root.Object("set"), origin);
  if (root.Has("validation")) {
    job.validation_spec = ParseSetSpec(root.Object("validation"), origin);
    job.has_validation = true;
  }
  for (const ScenarioSetSpec* spec : {&job.set_spec, &job.validation_spec}) {
    for (const ScenarioSetSpec::Axis& axis : spec->axes) {
      if (axis.model_uncertainty && !scenario.contains("model")) {
        root.Fail(spec == &job.set_spec ? "set" : "validation",
                  "axis \"" + axis.name + "\" varies the plant's model, but " + job.scenario_path +
                      " has no \"model\": the controller would know the varied plant; give it "
                      "the nominal model");
      }
    }
  }

  if (root.Has("cost")) {
    const Node c = root.Object("cost");
    c.RejectUnknownKeys({"aggregate", "tracking", "effort", "noise", "saturation",
                         "divergence_penalty", "max_rate_times_period", "normalise_with"});
    CostOptions& o = job.cost;
    const std::string agg = c.String("aggregate", "mean");
    if (agg == "mean") {
      o.aggregate = Aggregate::kMean;
    } else if (agg == "worst") {
      o.aggregate = Aggregate::kWorst;
    } else {
      c.Fail("aggregate", "must be \"mean\" or \"worst\" (got \"" + agg + "\")");
    }
    if (c.Has("tracking")) {
      const Node t = c.Object("tracking");
      t.RejectUnknownKeys({"weight", "metric", "scale"});
      o.w_track = t.Number("weight", o.w_track);
      const std::string m = t.String("metric", "e1_rms");
      if (m == "e1_rms") {
        o.tracking = TrackingMetric::kE1Rms;
      } else if (m == "e1_max_abs") {
        o.tracking = TrackingMetric::kE1MaxAbs;
      } else {
        t.Fail("metric", "must be \"e1_rms\" or \"e1_max_abs\"");
      }
      o.tracking_scale = t.Number("scale", o.tracking_scale);
    }
    if (c.Has("effort")) {
      const Node e = c.Object("effort");
      e.RejectUnknownKeys({"weight", "metric", "scale"});
      o.w_effort = e.Number("weight", o.w_effort);
      const std::string m = e.String("metric", "u_rms");
      if (m == "u_rms") {
        o.effort = EffortMetric::kURms;
      } else if (m == "u_integral_sq") {
        o.effort = EffortMetric::kUIntegralSq;
      } else {
        e.Fail("metric", "must be \"u_rms\" or \"u_integral_sq\"");
      }
      o.effort_scale = e.Number("scale", o.effort_scale);
    }
    if (c.Has("noise")) {
      const Node n = c.Object("noise");
      n.RejectUnknownKeys({"weight", "scale"});
      o.w_noise = n.Number("weight", o.w_noise);
      o.noise_scale = n.Number("scale", o.noise_scale);
    }
    if (c.Has("saturation")) {
      const Node s = c.Object("saturation");
      s.RejectUnknownKeys({"weight"});
      o.w_saturation = s.Number("weight", o.w_saturation);
    }
    o.normalise_with = c.String("normalise_with", "");
    if (!o.normalise_with.empty()) {
      bool found = false;
      for (const auto& [name, spec] : job.compare) found = found || name == o.normalise_with;
      if (!found) c.Fail("normalise_with", "\"" + o.normalise_with + "\" is not a compare entry");
    }
    o.divergence_penalty = c.Number("divergence_penalty", o.divergence_penalty);
    o.max_rate_times_period = c.Number("max_rate_times_period", o.max_rate_times_period);
    for (const auto& [key, value] : {std::pair<const char*, double>{"tracking.weight", o.w_track},
                                     {"effort.weight", o.w_effort},
                                     {"noise.weight", o.w_noise},
                                     {"saturation.weight", o.w_saturation}}) {
      if (!(value >= 0.0)) c.Fail(key, "must be >= 0");
    }
    if (!(o.divergence_penalty > 0.0)) c.Fail("divergence_penalty", "must be > 0");
    if (!(o.max_rate_times_period > 0.0)) c.Fail("max_rate_times_period", "must be > 0");
    if (o.w_track + o.w_effort + o.w_noise <= 0.0) c.Fail("", "all weights are zero");
  }

  if (root.Has("algorithm")) {
    const Node a = root.Object("algorithm");
    a.RejectUnknownKeys({"global", "local", "global_evaluations", "local_evaluations", "max_time_s",
                         "stop_value", "seed", "x_tolerance", "local_step"});
    TuneOptions& t = job.algorithm;
    try {
      t.global = AlgorithmFromString(a.String("global", ToString(t.global)));
    } catch (const ConfigError& e) {
      a.Fail("global", e.what());
    }
    try {
      t.local = AlgorithmFromString(a.String("local", ToString(t.local)));
    } catch (const ConfigError& e) {
      a.Fail("local", e.what());
    }
    t.global_evaluations = a.Integer("global_evaluations", t.global_evaluations);
    t.local_evaluations = a.Integer("local_evaluations", t.local_evaluations);
    t.max_time_s = a.Number("max_time_s", t.max_time_s);
    t.stop_value = a.Number("stop_value", t.stop_value);
    t.seed = a.Unsigned("seed", t.seed);
    t.x_tolerance = a.Number("x_tolerance", t.x_tolerance);
    t.local_step = a.Number("local_step", t.local_step);
    std::string error;
    if (!t.IsValid(&error)) root.Fail("algorithm", error);
  }

  if (root.Has("pareto")) {
    const Node p = root.Object("pareto");
    p.RejectUnknownKeys({"between", "weights", "evaluations_per_point"});
    job.pareto.enabled = true;
    job.pareto.between = p.String("between", "noise");
    if (job.pareto.between != "noise" && job.pareto.between != "effort") {
      p.Fail("between", "must be \"noise\" or \"effort\"");
    }
    job.pareto.weights = p.Numbers("weights");
    if (job.pareto.weights.empty()) p.Fail("weights", "needs at least one weight");
    for (double w : job.pareto.weights) {
      if (!(w >= 0.0)) p.Fail("weights", "must be >= 0");
    }
    job.pareto.evaluations_per_point =
        p.Integer("evaluations_per_point", job.pareto.evaluations_per_point);
    if (job.pareto.evaluations_per_point < 1) p.Fail("evaluations_per_point", "must be >= 1");
  }
  job.set = BuildScenarioSet(job, job.set_spec);
  if (job.has_validation) job.validation = BuildScenarioSet(job, job.validation_spec);
  return job;
}

TuneJob LoadTuneJob(const std::string& path) {
  return ParseTuneJob(io::ReadConfigText(path), path);
}

Scenario NominalScenario(const TuneJob& job) {
  return ParseScenario(job.scenario_text, job.scenario_path);
}

ScenarioSet BuildScenarioSet(const TuneJob& job, const ScenarioSetSpec& spec) {
  return BuildScenarioSet(job.scenario_text, job.scenario_path, job.path, spec, &job.start.gains);
}

ScenarioSet BuildScenarioSet(const std::string& scenario_text, const std::string& scenario_path,
                             const std::string& job_path, const ScenarioSetSpec& spec,
                             const Gains* gains) {
  ScenarioSet set;
  if (!spec.seed_per_case) set.seeds = spec.seeds;
  const uint64_t first_seed = spec.seeds.empty() ? 1 : spec.seeds.front();
  const Json base = Json::parse(scenario_text);
  // Odometer over the axes' values.
  std::vector<size_t> index(spec.axes.size(), 0);
  for (;;) {
    Json scenario = base;
    TuneCase c;
    for (size_t a = 0; a < spec.axes.size(); ++a) {
      scenario.merge_patch(Json::parse(spec.axes[a].patches[index[a]]));
      const std::string& l = spec.axes[a].labels[index[a]];
      c.label += (c.label.empty() ? "" : " ") + l;
      c.axis_values.push_back(l.substr(l.find('=') + 1));
    }
    if (c.label.empty()) c.label = "nominal";
    if (spec.seed_per_case) {
      const uint64_t seed = first_seed + set.cases.size();
      scenario.merge_patch(Json{{"sensors", {{"seed", seed}}}});
      c.label += " seed=" + std::to_string(seed);
    }
    try {
      Scenario sc = ParseScenario(scenario.dump(), scenario_path);
      if (gains) sc.gains = *gains;
      c.simulator = std::make_shared<const Simulator>(std::move(sc));
    } catch (const ConfigError& e) {
      throw ConfigError(job_path + ": scenario case \"" + c.label + "\": " + e.what());
    }
    set.cases.push_back(std::move(c));
    size_t a = 0;
    for (; a < spec.axes.size(); ++a) {
      if (++index[a] < spec.axes[a].patches.size()) break;
      index[a] = 0;
    }
    if (a == spec.axes.size()) break;
  }
  return set;
}

std::vector<std::pair<std::string, std::string>> LibraryVersions() {
  int major = 0, minor = 0, bugfix = 0;
  nlopt_version(&major, &minor, &bugfix);
  return {
      {"bstune", kVersion},
      {"nlopt", std::to_string(major) + "." + std::to_string(minor) + "." + std::to_string(bugfix)},
      {"ceres", CERES_VERSION_STRING},
      {"eigen", std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) +
                    "." + std::to_string(EIGEN_MINOR_VERSION)}};
}

namespace {

Json BreakdownJson(const CostBreakdown& b, const CostEvaluator* evaluator, bool per_run) {
  Json j = {{"total", JsonNumber(b.total)},
            {"feasible", b.feasible},
            {"diverged_runs", b.diverged},
            {"terms",
             {{"tracking", JsonNumber(b.tracking)},
              {"effort", JsonNumber(b.effort)},
              {"noise", JsonNumber(b.noise)},
              {"saturation", JsonNumber(b.saturation)}}},
            {"raw",
             {{"tracking", JsonNumber(b.tracking_raw)},
              {"effort", JsonNumber(b.effort_raw)},
              {"noise_amplification", JsonNumber(b.noise_raw)}}}};
  if (!b.feasible) j["infeasible"] = b.infeasible_reason;
  if (per_run && evaluator) {
    Json runs = Json::array();
    for (const CostBreakdown::Run& r : b.runs) {
      runs.push_back({{"case", evaluator->set().cases[static_cast<size_t>(r.case_index)].label},
                      {"seed", r.seed},
                      {"status", ToString(r.status)},
                      {"t_end", r.t_end},
                      {"cost", JsonNumber(r.cost)},
                      {"tracking", JsonNumber(r.tracking)},
                      {"effort", JsonNumber(r.effort)},
                      {"noise_amplification", JsonNumber(r.noise)},
                      {"saturation", JsonNumber(r.saturation)}});
    }
    j["per_scenario"] = runs;
  }
  return j;
}

}  // namespace

std::string TuneResultJson(const TuneReport& rep) {
  const TuneJob& job = *rep.job;
  const TuneSummary& s = *rep.summary;
  const CostOptions& c = rep.evaluator->options();
  Json j;
  j["gains"] = Json::parse(GainsToJson(s.best.gains));
  const int n = rep.evaluator->set().cases.front().simulator->scenario().model->n();
  j["controller"] = Json::parse(ControllerToJson(s.best, n));
  j["job"] = {{"path", job.path}, {"name", job.name}, {"scenario", job.scenario_path}};
  j["seed"] = job.algorithm.seed;
  j["threads"] = rep.threads;
  j["algorithm"] = {{"global", ToString(job.algorithm.global)},
                    {"local", ToString(job.algorithm.local)},
                    {"global_evaluations", job.algorithm.global_evaluations},
                    {"local_evaluations", job.algorithm.local_evaluations},
                    {"max_time_s", job.algorithm.max_time_s}};
  j["termination"] = s.termination;
  j["evaluations"] = s.evaluations;
  j["time_s"] = s.time_in_seconds;
  Json free = Json::array();
  for (const TuneVariable& v : job.variables) {
    if (v.fixed) continue;
    free.push_back({{"name", v.name},
                    {"min", v.min},
                    {"max", v.max},
                    {"log", v.log},
                    {"start", GetGain(s.start, v.name)},
                    {"tuned", GetGain(s.best, v.name)}});
  }
  j["variables"] = free;
  j["cost"] = {{"weights",
                {{"tracking", c.w_track},
                 {"effort", c.w_effort},
                 {"noise", c.w_noise},
                 {"saturation", c.w_saturation}}},
               {"metrics",
                {{"tracking", c.tracking == TrackingMetric::kE1Rms ? "e1_rms" : "e1_max_abs"},
                 {"effort", c.effort == EffortMetric::kURms ? "u_rms" : "u_integral_sq"},
                 {"noise", "noise_amplification"}}},
               {"aggregate", c.aggregate == Aggregate::kMean ? "mean" : "worst"},
               {"normalisation",
                {{"tracking", rep.evaluator->tracking_scale()},
                 {"effort", rep.evaluator->effort_scale()},
                 {"noise", rep.evaluator->noise_scale()}}},
               {"divergence_penalty", c.divergence_penalty},
               {"start", BreakdownJson(s.start_cost, rep.evaluator, true)},
               {"tuned", BreakdownJson(s.best_cost, rep.evaluator, true)}};
  if (std::isfinite(s.start_cost.total) && s.start_cost.total > 0.0) {
    j["cost"]["improvement_percent"] = 100.0 * (1.0 - s.best_cost.total / s.start_cost.total);
  }
  Json compare = Json::array();
  const int n_states = n;
  for (const NamedCost& n : rep.compare) {
    compare.push_back({{"name", n.name},
                       {"controller", Json::parse(ControllerToJson(n.spec, n_states))},
                       {"cost", BreakdownJson(n.cost, rep.evaluator, false)}});
  }
  j["compare"] = compare;
  Json sources = Json::array();
  for (const NamedCost& n : rep.per_source) {
    sources.push_back({{"source", n.name},
                       {"gains", Json::parse(GainsToJson(n.spec.gains))},
                       {"cost", BreakdownJson(n.cost, rep.evaluator, false)}});
  }
  j["s2d_sources"] = sources;
  if (!rep.validation.empty()) {
    Json v = Json::array();
    for (const NamedCost& n : rep.validation) {
      v.push_back({{"name", n.name}, {"cost", BreakdownJson(n.cost, nullptr, false)}});
    }
    j["validation"] = {{"cases", rep.validation_labels}, {"results", v}};
  }
  Json versions;
  for (const auto& [name, version] : LibraryVersions()) versions[name] = version;
  j["versions"] = versions;
  j["warnings"] = s.warnings;
  j["files"] = rep.files;
  return j.dump(2) + "\n";
}

std::string TuneHistoryCsv(const TuneSummary& s) {
  std::ostringstream o;
  o << "evaluation,phase,elapsed_s,cost,tracking,effort,noise,saturation,tracking_raw,effort_raw,"
       "noise_raw,diverged,feasible,best_so_far";
  for (const std::string& n : s.free_names) o << "," << n;
  o << "\n";
  char b[64];
  auto num = [&](double v) {
    std::snprintf(b, sizeof b, ",%.10g", v);
    return std::string(std::isfinite(v) ? b : ",");
  };
  for (const TuneHistoryRow& r : s.history) {
    o << r.evaluation << "," << r.phase << num(r.elapsed_s) << num(r.cost.total)
      << num(r.cost.tracking) << num(r.cost.effort) << num(r.cost.noise) << num(r.cost.saturation)
      << num(r.cost.tracking_raw) << num(r.cost.effort_raw) << num(r.cost.noise_raw) << ","
      << r.cost.diverged << "," << (r.cost.feasible ? 1 : 0) << "," << (r.best_so_far ? 1 : 0);
    for (const std::string& n : s.free_names) o << num(GetGain(r.spec, n));
    o << "\n";
  }
  return o.str();
}

std::vector<std::string> PlotConvergence(const std::filesystem::path& dir, const std::string& stem,
                                         const TuneSummary& s) {
  const std::string csv = stem + "_convergence.csv";
  std::ostringstream data;
  data << "evaluation,cost,best\n";
  double best = std::numeric_limits<double>::infinity();
  for (const TuneHistoryRow& r : s.history) {
    best = std::min(best, r.cost.total);
    data << r.evaluation << "," << r.cost.total << "," << best << "\n";
  }
  WriteFileAtomic(dir / csv, data.str());
  const std::string png = stem + "_convergence.png";
  std::ostringstream gp;
  gp << "set datafile separator ','\n"
        "set terminal pngcairo size 900,500 enhanced font 'DejaVu Sans,10'\n"
        "set grid\nset logscale y\nset key top right opaque box\n"
        "set xlabel 'evaluation'\nset ylabel 'cost J (normalised)'\n"
     << "set output " << GnuplotQuote(png + ".tmp") << "\n"
     << "set title "
     << GnuplotQuote("tuning: cost per evaluation and best so far (" + s.termination + ")")
     << " noenhanced\n"
     << "plot " << GnuplotQuote(csv)
     << " every ::1 using 1:2 with points pt 7 ps 0.3 lc rgb '#999999' "
     << "title 'evaluation', '' every ::1 using 1:3 with lines lw 2 lc rgb '#0060ad' "
        "title 'best so far'\n";
  RunGnuplot(dir, gp.str(), {png});
  return {csv, png};
}

std::vector<std::string> PlotBeforeAfter(
    const std::filesystem::path& dir, const std::string& stem, const Scenario& nominal,
    const std::vector<std::pair<std::string, ControllerSpec>>& gains) {
  const Simulator sim(nominal);
  std::vector<Trace> traces;
  std::vector<std::string> names;
  for (const auto& [name, g] : gains) {
    Simulator::Workspace ws = sim.MakeWorkspace(true);
    std::unique_ptr<ControlLaw> ctrl;
    try {
      ctrl = sim.MakeController(g);
    } catch (const ConfigError&) {
      continue;  // infeasible gains have no trace
    }
    sim.Evaluate(&ws, true, 0, ctrl.get());
    traces.push_back(ws.trace);
    names.push_back(name);
  }
  if (traces.empty()) return {};
  const std::string csv = stem + "_before_after.csv";
  std::ostringstream data;
  data << "t";
  for (const std::string& n : names) data << ",e1_" << n << ",u_" << n << ",z2_" << n;
  data << "\n";
  int rows = traces.front().rows();
  for (const Trace& t : traces) rows = std::min(rows, t.rows());
  char b[40];
  for (int k = 0; k < rows; ++k) {
    std::snprintf(b, sizeof b, "%.9g", traces.front()(k, traces.front().Column("t")));
    data << b;
    for (const Trace& t : traces) {
      for (const char* col : {"e1", "u", "z2"}) {
        std::snprintf(b, sizeof b, ",%.9g", t(k, t.Column(col)));
        data << b;
      }
    }
    data << "\n";
  }
  WriteFileAtomic(dir / csv, data.str());
  const std::string png = stem + "_before_after.png";
  std::ostringstream gp;
  gp << "set datafile separator ','\n"
        "set terminal pngcairo size 900,800 enhanced font 'DejaVu Sans,10'\n"
        "set grid\nset key top right opaque box\n"
     << "set output " << GnuplotQuote(png + ".tmp") << "\n"
     << "set multiplot layout 3,1 title "
     << GnuplotQuote(nominal.name + " — before and after tuning") << " noenhanced\n";
  const char* ylabels[] = {"e_1", "u", "z_2"};
  for (int panel = 0; panel < 3; ++panel) {
    if (panel == 2) gp << "set xlabel 'time [s]'\n";
    gp << "set ylabel '" << ylabels[panel] << "'\nplot ";
    for (size_t i = 0; i < names.size(); ++i) {
      gp << (i ? ", " : "") << GnuplotQuote(csv) << " every ::1 using 1:" << 2 + 3 * i + panel
         << " with lines lw " << (i + 1 == names.size() ? 2 : 1) << " title "
         << GnuplotQuote(names[i]) << " noenhanced";
    }
    gp << "\n";
  }
  gp << "unset multiplot\n";
  RunGnuplot(dir, gp.str(), {png});
  return {csv, png};
}

std::vector<std::string> WritePareto(const std::filesystem::path& dir, const std::string& stem,
                                     const std::string& between,
                                     const std::vector<ParetoPoint>& points,
                                     const std::vector<TuneHistoryRow>& evaluated,
                                     const std::vector<NamedCost>& marked) {
  auto other = [&](const CostBreakdown& b) { return between == "noise" ? b.noise : b.effort; };
  // Non-dominated completed evaluations in (tracking, other), both normalised.
  std::vector<std::pair<double, double>> all;
  for (const TuneHistoryRow& r : evaluated) {
    if (r.cost.feasible && r.cost.diverged == 0 && std::isfinite(r.cost.tracking) &&
        std::isfinite(other(r.cost))) {
      all.emplace_back(r.cost.tracking, other(r.cost));
    }
  }
  std::sort(all.begin(), all.end());
  std::vector<std::pair<double, double>> front;
  double best_other = std::numeric_limits<double>::infinity();
  for (const auto& p : all) {
    if (p.second < best_other) {
      front.push_back(p);
      best_other = p.second;
    }
  }
  const std::string csv = stem + "_pareto.csv";
  std::ostringstream data;
  data << "kind,weight,tracking," << between << ",cost\n";
  for (const ParetoPoint& p : points) {
    data << "tuned," << p.weight << "," << p.cost.tracking << "," << other(p.cost) << ","
         << p.cost.total << "\n";
  }
  for (const auto& [t, o] : front) data << "front,," << t << "," << o << ",\n";
  for (const auto& [t, o] : all) data << "evaluated,," << t << "," << o << ",\n";
  for (const NamedCost& m : marked) {
    data << "marked:" << m.name << ",," << m.cost.tracking << "," << other(m.cost) << ","
         << m.cost.total << "\n";
  }
  WriteFileAtomic(dir / csv, data.str());
  const std::string png = stem + "_pareto.png";
  std::ostringstream gp;
  gp << "set datafile separator ','\n"
        "set terminal pngcairo size 900,650 enhanced font 'DejaVu Sans,10'\n"
        "set grid\nset logscale xy\nset key top right opaque box\n"
     << "set xlabel 'tracking (normalised by the start)'\n"
     << "set ylabel '" << between << " (normalised by the start)'\n"
     << "set output " << GnuplotQuote(png + ".tmp") << "\n"
     << "set title 'Pareto front: tracking against " << between << "'\n"
     << "plot " << GnuplotQuote(csv)
     << " using (strcol(1) eq 'evaluated' ? $3 : 1/0):4 with points pt 7 "
        "ps 0.3 lc rgb '#bbbbbb' title 'evaluated', '' using (strcol(1) eq 'front' ? $3 : 1/0):4 "
        "with linespoints lw 2 pt 7 ps 0.6 lc rgb '#0060ad' title 'non-dominated', '' using "
        "(strcol(1) eq 'tuned' ? $3 : 1/0):4 with points pt 9 ps 2 lc rgb '#dd181f' title "
        "'tuned per weight'";
  for (size_t i = 0; i < marked.size(); ++i) {
    gp << ", '' using (strcol(1) eq " << GnuplotQuote("marked:" + marked[i].name)
       << " ? $3 : 1/0):4 with points pt " << 5 + 2 * static_cast<int>(i) << " ps 2.5 title "
       << GnuplotQuote(marked[i].name) << " noenhanced";
  }
  gp << "\n";
  RunGnuplot(dir, gp.str(), {png});
  return {csv, png};
}

}  // namespace bstune

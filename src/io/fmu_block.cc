#include "fmu_block.h"

#include <string>
#include <vector>

#include "bstune/common.h"
#include "bstune/fmi/fmu_plant.h"

namespace bstune::io {

namespace {

// The SI unit of a loop signal of eq. (83); empty for other models' signals.
std::string SiUnit(const std::string& loop_name, bool lateral) {
  if (!lateral) return "";
  if (loop_name == "F_bs" || loop_name == "u") return "N";
  if (loop_name == "e1") return "m";
  if (loop_name == "e2" || loop_name == "vx") return "m/s";
  if (loop_name == "e3" || loop_name == "delta") return "rad";
  if (loop_name == "e4" || loop_name == "psi_dot_des") return "rad/s";
  return "";
}

std::string VariableName(const Node& block, const std::string& key) {
  const Json& v = block.json().at(key);
  if (!v.is_string() || v.get<std::string>().empty()) {
    block.Fail(key, "expected the name of an FMU variable");
  }
  return v.get<std::string>();
}

std::vector<std::string> WNames(const Node& root) {
  std::vector<std::string> names;
  if (!root.Has("w")) return names;
  for (size_t i = 0; i < root.ArraySize("w"); ++i) {
    names.push_back(root.Element("w", i).String("name", "w" + std::to_string(i + 1)));
  }
  return names;
}

void ParseInputs(const Node& inputs, const Node& root, bool lateral, FmuPlantConfig* c) {
  const std::vector<std::string> w_names = WNames(root);
  std::vector<bool> mapped(w_names.size(), false);
  bool has_u = false;
  c->w.resize(w_names.size());
  for (const auto& [key, value] : inputs.json().items()) {
    const std::string variable = VariableName(inputs, key);
    if (key == "F_bs" || key == "u") {
      if (has_u) inputs.Fail(key, "the controller's input is mapped twice (F_bs and u)");
      has_u = true;
      c->u = {key, variable, SiUnit(key, lateral)};
      continue;
    }
    size_t i = 0;
    while (i < w_names.size() && w_names[i] != key) ++i;
    if (i == w_names.size()) {
      std::string known;
      for (const std::string& n : w_names) known += ", " + n;
      inputs.Fail(key,
                  "neither the controller's input (F_bs or u) nor a signal of the "
                  "scenario's w (" +
                      (known.empty() ? "none" : known.substr(2)) + ")");
    }
    mapped[i] = true;
    c->w[i] = {key, variable, SiUnit(key, lateral)};
  }
  if (!has_u) root.Object("plant").Fail("inputs", "missing the controller's input (F_bs or u)");
  for (size_t i = 0; i < w_names.size(); ++i) {
    if (!mapped[i]) {
      root.Object("plant").Fail(
          "inputs", "the scenario's w \"" + w_names[i] + "\" is not mapped to an FMU input");
    }
  }
}

void ParseOutputs(const Node& outputs, int n, bool lateral, FmuPlantConfig* c) {
  c->outputs.resize(static_cast<size_t>(n));
  std::vector<bool> mapped(static_cast<size_t>(n), false);
  for (const auto& [key, value] : outputs.json().items()) {
    const std::string variable = VariableName(outputs, key);
    if (key == "vx") {
      c->speed = FmuSignal{key, variable, "m/s"};
      continue;
    }
    if (key == "e_y" || key == "e_psi" || key == "yaw_rate" || key == "ay" || key == "delta" ||
        key == "kappa") {
      c->vehicle.push_back({key, variable, ""});  // their SI units: MakeFmuPlant's
      continue;
    }
    int i = 0;
    if (key.size() >= 2 && (key[0] == 'x' || (lateral && key[0] == 'e'))) {
      i = std::atoi(key.c_str() + 1);
      if (std::to_string(i) != key.substr(1)) i = 0;
    }
    if (i < 1 || i > n) {
      outputs.Fail(key, "not a model coordinate (" + std::string(lateral ? "e1 … e4" : "x1 … xn") +
                            " of the controller's model), vx, or a signal of the vehicle's "
                            "sensors (e_y, e_psi, yaw_rate, ay, delta, kappa)");
    }
    if (mapped[static_cast<size_t>(i - 1)]) outputs.Fail(key, "the coordinate is mapped twice");
    mapped[static_cast<size_t>(i - 1)] = true;
    c->outputs[static_cast<size_t>(i - 1)] = {key, variable, SiUnit(key, lateral)};
  }
  for (int i = 0; i < n; ++i) {
    if (!mapped[static_cast<size_t>(i)]) {
      outputs.Fail("", std::string("missing ") + (lateral ? "e" : "x") + std::to_string(i + 1) +
                           ": every model coordinate comes from an FMU output");
    }
  }
}

}  // namespace

std::shared_ptr<const Plant> ParseFmuPlant(const Node& plant, const Node& root,
                                           const CoupledModel& model, bool lateral) {
  plant.RejectUnknownKeys({"type", "path", "interface", "inputs", "outputs", "parameters"});
  FmuPlantConfig c;
  c.path = ResolvePath(plant.origin(), plant.String("path"));
  c.kind = plant.String("interface", "");
  ParseInputs(plant.Object("inputs"), root, lateral, &c);
  ParseOutputs(plant.Object("outputs"), model.n(), lateral, &c);
  if (plant.Has("parameters")) {
    const Node params = plant.Object("parameters");
    for (const auto& [key, value] : params.json().items()) {
      c.parameters.emplace_back(key, params.Number(key));
    }
  }
  try {
    return MakeFmuPlant(c);
  } catch (const ConfigError& e) {
    const std::string& f = e.field();
    const bool ours = f == "interface" || f == "inputs" || f == "outputs" ||
                      f.rfind("inputs.", 0) == 0 || f.rfind("outputs.", 0) == 0 ||
                      f.rfind("parameters.", 0) == 0;
    if (ours) plant.Fail(f, "FMU " + c.path + ": " + e.message());
    plant.Fail("path", e.what());
  }
}

}  // namespace bstune::io

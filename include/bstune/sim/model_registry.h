// Models registered by name from outside the scenario files: the Python module's plants written
// in Python (bstune.PythonModel), and any C++ program's own. A scenario names one as
// {"type": "python", "name": NAME} for its plant or its controller's model.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "bstune/model/coupled_model.h"
#include "bstune/sim/plant.h"

namespace bstune {

/// Registers `model` under `name` (replacing one of that name). Thread-safe. A registry holds at
/// most kMaxRegisteredModels models (ConfigError beyond).
void RegisterModel(const std::string& name, std::shared_ptr<const CoupledModel> model);
/// The model registered under `name`; ConfigError (field "name", the names registered) if none.
std::shared_ptr<const CoupledModel> RegisteredModel(const std::string& name);
/// Removes the model or plant `name` (nothing if absent); with an empty name, every one.
void UnregisterModel(const std::string& name);
/// The names registered, sorted.
std::vector<std::string> RegisteredModelNames();

/// A whole plant registered under `name` (bstune.PythonPlant: ẋ = dxdt(x, u, w, t) with an output
/// map), for a scenario's {"type": "python", "name": NAME} plant; a name is a model or a plant,
/// not both (registering one removes the other). The same bound and thread safety.
void RegisterPlant(const std::string& name, std::shared_ptr<const Plant> plant);
/// The plant registered under `name`, or null.
std::shared_ptr<const Plant> FindRegisteredPlant(const std::string& name);

inline constexpr size_t kMaxRegisteredModels = 1024;

}  // namespace bstune

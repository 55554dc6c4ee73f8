// Models registered by name from outside the scenario files: the Python module's plants written
// in Python (bstune.PythonModel), and any C++ program's own. A scenario names one as
// {"type": "python", "name": NAME} for its plant or its controller's model.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "bstune/model/coupled_model.h"

namespace bstune {

/// Registers `model` under `name` (replacing one of that name). Thread-safe. A registry holds at
/// most kMaxRegisteredModels models (ConfigError beyond).
void RegisterModel(const std::string& name, std::shared_ptr<const CoupledModel> model);
/// The model registered under `name`; ConfigError (field "name", the names registered) if none.
std::shared_ptr<const CoupledModel> RegisteredModel(const std::string& name);
/// Removes `name` (nothing if absent); with an empty name, every model. Thread-safe.
void UnregisterModel(const std::string& name);
/// The names registered, sorted.
std::vector<std::string> RegisteredModelNames();

inline constexpr size_t kMaxRegisteredModels = 1024;

}  // namespace bstune

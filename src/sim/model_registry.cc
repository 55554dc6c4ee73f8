#include "bstune/sim/model_registry.h"

#include <map>
#include <mutex>

#include "bstune/common.h"

namespace bstune {

namespace {

std::mutex g_mutex;
std::map<std::string, std::shared_ptr<const CoupledModel>>& Registry() {
  static auto* registry = new std::map<std::string, std::shared_ptr<const CoupledModel>>();
  return *registry;  // never destroyed: a model may need its language's runtime to go
}

}  // namespace

void RegisterModel(const std::string& name, std::shared_ptr<const CoupledModel> model) {
  if (name.empty() || !model) throw ConfigError("", "name", "a registered model needs a name");
  std::shared_ptr<const CoupledModel> replaced;  // released outside the lock
  std::lock_guard<std::mutex> lock(g_mutex);
  auto& r = Registry();
  if (!r.count(name) && r.size() >= kMaxRegisteredModels) {
    throw ConfigError("", "name",
                      "more than " + std::to_string(kMaxRegisteredModels) + " registered models");
  }
  replaced = std::move(r[name]);
  r[name] = std::move(model);
}

std::shared_ptr<const CoupledModel> RegisteredModel(const std::string& name) {
  std::lock_guard<std::mutex> lock(g_mutex);
  const auto& r = Registry();
  const auto it = r.find(name);
  if (it != r.end()) return it->second;
  std::string names;
  for (const auto& [n, m] : r) names += (names.empty() ? "" : ", ") + n;
  throw ConfigError("", "name",
                    "no model registered as \"" + name +
                        "\" (registered: " + (names.empty() ? "none" : names) + ")");
}

void UnregisterModel(const std::string& name) {
  std::map<std::string, std::shared_ptr<const CoupledModel>> removed;  // released outside
  std::lock_guard<std::mutex> lock(g_mutex);
  auto& r = Registry();
  if (name.empty()) {
    removed.swap(r);
  } else if (auto it = r.find(name); it != r.end()) {
    removed.emplace(it->first, std::move(it->second));
    r.erase(it);
  }
}

std::vector<std::string> RegisteredModelNames() {
  std::lock_guard<std::mutex> lock(g_mutex);
  std::vector<std::string> names;
  for (const auto& [n, m] : Registry()) names.push_back(n);
  return names;
}

}  // namespace bstune

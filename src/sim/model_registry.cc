#include "bstune/sim/model_registry.h"

#include <algorithm>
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

std::map<std::string, std::shared_ptr<const Plant>>& Plants() {
  static auto* plants = new std::map<std::string, std::shared_ptr<const Plant>>();
  return *plants;
}

}  // namespace

void RegisterPlant(const std::string& name, std::shared_ptr<const Plant> plant) {
  if (name.empty() || !plant) throw ConfigError("", "name", "a registered plant needs a name");
  std::shared_ptr<const Plant> replaced;
  std::shared_ptr<const CoupledModel> model;  // released outside the lock
  std::lock_guard<std::mutex> lock(g_mutex);
  auto& p = Plants();
  if (!p.count(name) && p.size() + Registry().size() >= kMaxRegisteredModels) {
    throw ConfigError("", "name",
                      "more than " + std::to_string(kMaxRegisteredModels) + " registered models");
  }
  if (auto it = Registry().find(name); it != Registry().end()) {
    model = std::move(it->second);
    Registry().erase(it);
  }
  replaced = std::move(p[name]);
  p[name] = std::move(plant);
}

std::shared_ptr<const Plant> FindRegisteredPlant(const std::string& name) {
  std::lock_guard<std::mutex> lock(g_mutex);
  const auto it = Plants().find(name);
  return it == Plants().end() ? nullptr : it->second;
}

void RegisterModel(const std::string& name, std::shared_ptr<const CoupledModel> model) {
  if (name.empty() || !model) throw ConfigError("", "name", "a registered model needs a name");
  std::shared_ptr<const CoupledModel> replaced;  // released outside the lock
  std::shared_ptr<const Plant> plant;
  std::lock_guard<std::mutex> lock(g_mutex);
  auto& r = Registry();
  if (!r.count(name) && r.size() + Plants().size() >= kMaxRegisteredModels) {
    throw ConfigError("", "name",
                      "more than " + std::to_string(kMaxRegisteredModels) + " registered models");
  }
  if (auto it = Plants().find(name); it != Plants().end()) {
    plant = std::move(it->second);
    Plants().erase(it);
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
  for (const auto& [n, p] : Plants()) names += (names.empty() ? "" : ", ") + n + " (a plant)";
  throw ConfigError("", "name",
                    "no model registered as \"" + name +
                        "\" (registered: " + (names.empty() ? "none" : names) + ")");
}

void UnregisterModel(const std::string& name) {
  std::map<std::string, std::shared_ptr<const CoupledModel>> removed;  // released outside
  std::map<std::string, std::shared_ptr<const Plant>> removed_plants;
  std::lock_guard<std::mutex> lock(g_mutex);
  auto& r = Registry();
  if (name.empty()) {
    removed.swap(r);
    removed_plants.swap(Plants());
  } else {
    if (auto it = r.find(name); it != r.end()) {
      removed.emplace(it->first, std::move(it->second));
      r.erase(it);
    }
    if (auto it = Plants().find(name); it != Plants().end()) {
      removed_plants.emplace(it->first, std::move(it->second));
      Plants().erase(it);
    }
  }
}

std::vector<std::string> RegisteredModelNames() {
  std::lock_guard<std::mutex> lock(g_mutex);
  std::vector<std::string> names;
  for (const auto& [n, m] : Registry()) names.push_back(n);
  for (const auto& [n, p] : Plants()) names.push_back(n);
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace bstune

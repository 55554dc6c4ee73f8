// Internal: reading the "set" / "validation" / "sweep" object of a tuning or bench job.
#pragma once

#include <string>

#include "bstune/io/scenario_set_io.h"
#include "json_config.h"

namespace bstune {

/// {"seeds": [...], "seed_per_case": bool, "axes": [...]}; paths in it relative to job_origin.
ScenarioSetSpec ParseSetSpec(const io::Node& node, const std::string& job_origin);

/// A job's scenario: the file named by its "scenario" (resolved to *scenario_path) with its
/// optional "patch" (a merge patch) applied, as JSON text.
std::string PatchedScenarioText(const io::Node& root, std::string* scenario_path);

/// The merge patch under `key` (an object is required), as JSON.
io::Json MergePatch(const io::Node& root, const std::string& key);

}  // namespace bstune

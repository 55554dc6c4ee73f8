// Internal: reading the "set" / "validation" / "sweep" object of a tuning or bench job.
#pragma once

#include <string>

#include "bstune/io/tune_io.h"
#include "json_config.h"

namespace bstune {

/// {"seeds": [...], "seed_per_case": bool, "axes": [...]}; paths in it relative to job_origin.
ScenarioSetSpec ParseSetSpec(const io::Node& node, const std::string& job_origin);

}  // namespace bstune

// A scenario's {"type": "fmu"} plant block: the FMU's path, its interface, the mapping of its
// variables onto the loop's signals, and its parameters (docs/fmi.md).
#pragma once

#include <memory>

#include "bstune/model/coupled_model.h"
#include "bstune/sim/plant.h"
#include "json_config.h"

namespace bstune::io {

/// The plant of `plant` (the scenario's "plant" object) for the controller's `model`; `lateral`:
/// the model is eq. (83), whose signals have SI units to check. The w names come from the
/// scenario's "w". Throws ConfigError naming the scenario's field, and the FMU's where it is
/// the FMU that is wrong.
std::shared_ptr<const Plant> ParseFmuPlant(const Node& plant, const Node& root,
                                           const CoupledModel& model, bool lateral);

}  // namespace bstune::io

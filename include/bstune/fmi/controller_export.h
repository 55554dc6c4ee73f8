// `bstune export-fmu`: a scenario's controller (the proposed one or a baseline, with its gains,
// its model and the limits it knows) as an FMI 2.0 co-simulation FMU, whose binary is the
// generic controller of src/fmi/controller_fmu/ on bstune::control. docs/fmi.md.
#pragma once

#include <string>

#include "bstune/sim/scenario.h"

namespace bstune {

struct ControllerFmu {
  std::string archive;            ///< the FMU's bytes
  std::string model_description;  ///< its modelDescription.xml
  std::string controller;         ///< the kind's name
  int inputs = 0, outputs = 0, parameters = 0;
};

/// The FMU of the scenario's controller, FMI 2.0 or 3.0 co-simulation (`fmi_version`), with
/// `binary` (the bytes of bstune_controller.so, which has both versions' functions) and a
/// description. Throws ConfigError naming the field: no controller, a model that is not linear
/// coupled (lateral_error, linear), a model that follows the speed, a gain schedule.
ControllerFmu ExportControllerFmu(const Scenario& scenario, const std::string& binary,
                                  const std::string& description, int fmi_version = 2);

}  // namespace bstune

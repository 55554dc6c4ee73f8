// A plant from the user's own simulator: an FMU (FMI 2.0, co-simulation or model exchange) whose
// variables are mapped onto the loop's signals — the controller's input, the scenario's
// exogenous signals, and the model coordinates x₁ … x_n that the controller's sensors read.
// docs/fmi.md: the mapping, the units, what is supported.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "bstune/sim/plant.h"

namespace bstune {

/// One signal of the loop and the FMU variable that carries it.
struct FmuSignal {
  std::string loop_name;  ///< "F_bs", "delta", "e1", … (for the error messages)
  std::string variable;   ///< the FMU variable's name
  /// The SI unit the loop uses ("N", "m", "m/s", "rad", "rad/s"); the variable's unit must have
  /// its dimension, and its values are converted by the model description's factor and offset.
  /// Empty: not checked.
  std::string si_unit;
};

/// The most signals an FMU plant maps (inputs and outputs each) and parameters it sets.
inline constexpr size_t kMaxFmuSignals = 32;
inline constexpr size_t kMaxFmuParameters = 1000;

struct FmuPlantConfig {
  std::string path;
  /// "co-simulation" (stepped by the FMU's own solver at the plant sub-step), "model-exchange"
  /// (integrated by bstune's RK4 on the FMU's derivatives), or empty: co-simulation where the
  /// FMU offers it, else model exchange.
  std::string kind;
  FmuSignal u;                     ///< the controller's input (the actuator's output)
  std::vector<FmuSignal> w;        ///< the scenario's exogenous signals, in its order
  std::vector<FmuSignal> outputs;  ///< x₁ … x_n
  std::optional<FmuSignal> speed;  ///< the forward speed [m/s], where the FMU has one
  /// The signals the vehicle's sensors read ("e_y", "e_psi", "yaw_rate", "ay", and optionally
  /// "delta", "kappa"; the speed is `speed`): with them the scenario's "sensors": {"type":
  /// "vehicle"} (and the Kalman filter) run on the FMU. Empty: none.
  std::vector<FmuSignal> vehicle;
  /// Real parameters set before each run's initialisation, in the FMU's own units.
  std::vector<std::pair<std::string, double>> parameters;
};

/// Opens the FMU (unpacked once per process and file while a plant holds it) and checks the
/// mapping against its model description: every variable present, Real, of the right causality
/// (inputs "input", parameters "parameter", outputs anything but a parameter) and unit. Probes one
/// initialisation, so that an FMU that cannot start fails here. Throws ConfigError naming the
/// FMU, the variable and the field ("inputs.delta", "parameters.mu", …).
std::shared_ptr<const Plant> MakeFmuPlant(const FmuPlantConfig& config);

}  // namespace bstune

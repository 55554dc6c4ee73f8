// An FMU's modelDescription.xml (FMI 2.0, section 2.2): what bstune reads of it to drive the FMU
// as a plant — its kinds and their model identifiers, the variables with their value references,
// causality and units, the unit definitions, and the number of continuous states.
#pragma once

#include <array>
#include <map>
#include <string>
#include <string_view>
#include <vector>

namespace bstune::fmi {

/// The most variables, units and type definitions a model description may declare (a vehicle
/// model of CarMaker or Dymola declares a few thousand variables).
inline constexpr size_t kMaxVariables = 200000;
inline constexpr size_t kMaxUnits = 10000;
/// The most bytes of a model description read.
inline constexpr size_t kMaxModelDescriptionBytes = size_t{64} << 20;

/// A unit of <UnitDefinitions>: value_in_base = factor · value + offset, in the base units'
/// exponents (kg, m, s, A, K, mol, cd, rad).
struct Unit {
  std::array<int, 8> exponents{};
  double factor = 1.0, offset = 0.0;
  bool has_base = false;  ///< whether a <BaseUnit> defines it
};

struct Variable {
  std::string name;
  unsigned value_reference = 0;
  std::string causality = "local";  ///< parameter, calculatedParameter, input, output, local, …
  std::string variability = "continuous";
  std::string type;  ///< Real, Integer, Boolean, String, Enumeration
  std::string unit;  ///< its own or its declared type's; empty: none
  bool has_start = false;
  double start = 0.0;  ///< Real, Integer and Boolean starts
  int line = 0;        ///< where it is declared
  /// A Real's `derivative` attribute: the 1-based index of the state it is the derivative of
  /// (0: none).
  int derivative_of = 0;
};

/// One of <CoSimulation> and <ModelExchange>.
struct Interface {
  bool present = false;
  std::string model_identifier;
  bool once_per_process = false;  ///< canBeInstantiatedOnlyOncePerProcess
  bool provides_directional_derivative = false;
  bool completed_integrator_step_not_needed = false;
};

struct ModelDescription {
  std::string fmi_version, model_name, guid;
  Interface co_simulation, model_exchange;
  int num_event_indicators = 0;
  std::vector<Variable> variables;
  std::map<std::string, Unit> units;
  /// <ModelStructure><Derivatives>: the derivatives' variable indices (1-based, document order);
  /// their count is the number of continuous states.
  std::vector<int> derivatives;

  /// The variable of that name, or null.
  const Variable* Find(std::string_view name) const;
};

/// Reads a model description. Throws ConfigError naming `origin`, the line and the element or
/// attribute for XML that does not parse, a missing or malformed required attribute, a
/// derivative index out of range, or more than the bounds above.
ModelDescription ParseModelDescription(std::string_view text, const std::string& origin);

}  // namespace bstune::fmi

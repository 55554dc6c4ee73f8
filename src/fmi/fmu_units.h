// The units of an FMU's variables against the SI units of the loop (FMI 2.0, 2.2.2): a unit of
// the model description's UnitDefinitions converts by its BaseUnit's factor and offset, and
// must have the dimension the loop expects.
#pragma once

#include <string>

#include "fmi/model_description.h"

namespace bstune::fmi {

/// value in SI = factor · value in the FMU's unit + offset.
struct Conversion {
  double factor = 1.0, offset = 0.0;
  double FromFmu(double v) const { return factor * v + offset; }
  double ToFmu(double si) const { return (si - offset) / factor; }
};

/// The conversion of `variable` to `si_unit` ("N", "m", "m/s", "rad", "rad/s", "1", "kg", …;
/// empty: not checked, none). A variable without a unit is taken as SI. Throws ConfigError
/// (origin, field) naming the variable, its unit and the one expected when the dimensions
/// differ or the unit is neither defined in UnitDefinitions nor spelled as the SI one. Angles
/// may be declared with or without the rad exponent.
Conversion CheckUnit(const ModelDescription& md, const Variable& variable,
                     const std::string& si_unit, const std::string& origin,
                     const std::string& field);

}  // namespace bstune::fmi

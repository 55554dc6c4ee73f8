#include "fmi/fmu_units.h"

#include <array>
#include <map>
#include <vector>

#include "bstune/common.h"

namespace bstune::fmi {

namespace {

using Exponents = std::array<int, 8>;  // kg m s A K mol cd rad
constexpr int kRad = 7;

// The loop's SI units, with the spellings of the same unit that need no UnitDefinitions entry.
struct SiUnit {
  Exponents exponents;
  std::vector<std::string> spellings;
};

const std::map<std::string, SiUnit>& SiUnits() {
  static const std::map<std::string, SiUnit> units = {
      {"1", {{0, 0, 0, 0, 0, 0, 0, 0}, {"1", ""}}},
      {"N", {{1, 1, -2, 0, 0, 0, 0, 0}, {"N", "kg.m/s2", "kg.m.s-2"}}},
      {"m", {{0, 1, 0, 0, 0, 0, 0, 0}, {"m"}}},
      {"m/s", {{0, 1, -1, 0, 0, 0, 0, 0}, {"m/s", "m.s-1"}}},
      {"m/s2", {{0, 1, -2, 0, 0, 0, 0, 0}, {"m/s2", "m.s-2"}}},
      {"rad", {{0, 0, 0, 0, 0, 0, 0, 1}, {"rad"}}},
      {"rad/s", {{0, 0, -1, 0, 0, 0, 0, 1}, {"rad/s", "rad.s-1"}}},
      {"kg", {{1, 0, 0, 0, 0, 0, 0, 0}, {"kg"}}},
      {"s", {{0, 0, 1, 0, 0, 0, 0, 0}, {"s"}}},
      {"1/m", {{0, -1, 0, 0, 0, 0, 0, 0}, {"1/m", "m-1"}}},
  };
  return units;
}

bool SameDimension(Exponents a, Exponents b) {
  a[kRad] = b[kRad] = 0;  // an angle may be declared dimensionless
  return a == b;
}

}  // namespace

Conversion CheckUnit(const ModelDescription& md, const Variable& variable,
                     const std::string& si_unit, const std::string& origin,
                     const std::string& field) {
  if (si_unit.empty() || variable.unit.empty()) return {};
  const auto si = SiUnits().find(si_unit);
  if (si == SiUnits().end()) {
    throw ConfigError(origin, field, "bstune has no SI unit \"" + si_unit + "\"");
  }
  const auto defined = md.units.find(variable.unit);
  if (defined != md.units.end() && defined->second.has_base) {
    const Unit& u = defined->second;
    if (!SameDimension(u.exponents, si->second.exponents)) {
      throw ConfigError(origin, field,
                        "\"" + variable.name + "\" has the unit \"" + variable.unit +
                            "\", which is not a unit of " + si_unit);
    }
    return {u.factor, u.offset};
  }
  for (const std::string& spelling : si->second.spellings) {
    if (variable.unit == spelling) return {};
  }
  throw ConfigError(origin, field,
                    "\"" + variable.name + "\" has the unit \"" + variable.unit +
                        "\", which the FMU's UnitDefinitions do not define and which is not " +
                        si_unit);
}

}  // namespace bstune::fmi

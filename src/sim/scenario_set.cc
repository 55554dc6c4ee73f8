#include "bstune/sim/scenario_set.h"

#include <algorithm>

namespace bstune {

int ScenarioSet::runs() const {
  int total = 0;
  for (const ScenarioCase& c : cases) {
    total +=
        c.simulator->scenario().HasNoise() ? std::max<int>(1, static_cast<int>(seeds.size())) : 1;
  }
  return total;
}

double ScenarioSet::plant_steps() const {
  double total = 0.0;
  for (const ScenarioCase& c : cases) {
    const bool noisy = c.simulator->scenario().HasNoise();
    const double runs = noisy ? std::max<double>(1.0, static_cast<double>(seeds.size())) + 1 : 1;
    total += runs * c.simulator->plant_steps();
  }
  return total;
}

}  // namespace bstune

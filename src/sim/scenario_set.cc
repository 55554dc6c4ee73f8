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

}  // namespace bstune

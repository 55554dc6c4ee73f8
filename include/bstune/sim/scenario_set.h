// A scenario set: the cases (plant variations, each its own Simulator) and the noise seeds that
// a tuning job's cost and a bench sweep run over. How a set is built from a nominal scenario and
// its axes is a file format (io/scenario_set_io.h).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "bstune/sim/simulator.h"
#include "bstune/sim/substeps.h"

namespace bstune {

/// One member of a scenario set: a plant variation, run with every seed of the set.
struct ScenarioCase {
  std::string label;                     ///< e.g. "speed=60 model=+2σ[1]"
  std::vector<std::string> axis_values;  ///< the value label of each axis ("60", "+2σ[1]")
  std::shared_ptr<const Simulator> simulator;
  double weight = 1.0;
};

struct ScenarioSet {
  std::vector<ScenarioCase> cases;
  /// Noise seeds; each noisy case runs once per seed (its clean run for the noise amplification
  /// is shared by the seeds). Empty = the scenario's own seed.
  std::vector<uint64_t> seeds;
  /// With timing.plant_substeps "auto": the sub-steps every case runs with, chosen over the
  /// cases at the set's gains (ChooseSubsteps), and how well they agree.
  std::optional<SubstepsChoice> substeps;
  /// Runs of one pass over the set: a noisy case once per seed (at least once), a noise-free one
  /// once.
  int runs() const;
  /// The plant steps of one pass over the set, the noise-free runs of the noise amplification
  /// included (Simulator::plant_steps summed).
  double plant_steps() const;
};

}  // namespace bstune

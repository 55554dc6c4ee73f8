// Internal: the simulator's plain sensors' noise on one run's reading (the scalar path and each
// lock-step lane call it): a seeded normal per state, scaled by its standard deviation, and the
// tally of what a noisy channel injected.
#pragma once

#include "bstune/sim/measurement.h"
#include "bstune/sim/rng.h"

namespace bstune::sim_internal {

inline void AddSensorNoise(int n, const double* noise_std, Rng* rng, double* y,
                           MeasurementModel::NoiseTally* tally) {
  for (int i = 0; i < n; ++i) {
    const double sd = noise_std[i];
    const double v = sd * rng->Normal();
    y[i] += v;
    if (sd > 0.0) {
      tally->sum_sq += v * v;
      ++tally->count;
    }
  }
}

}  // namespace bstune::sim_internal

// Internal: the sampled loop's clock, the one rule for the scalar path, its signal tables and the
// lock-step lanes: sample k is at t = k T, and the controller acts from its start (to 1e-9 T).
#pragma once

namespace bstune::sim_internal {

inline double SampleTime(int k, double period_s) { return k * period_s; }

inline bool ControllerActive(double t, double controller_start_s, double period_s) {
  return t >= controller_start_s - 1e-9 * period_s;
}

}  // namespace bstune::sim_internal

// Internal: one controller sample as the simulator records it (Simulator::Record: the trace row and
// the metrics), for the sampled loop and the continuous mode alike.
#pragma once

#include "bstune/sim/simulator.h"

namespace bstune {

// One controller sample as recorded: true values, what the controller measured, its output.
struct Simulator::Sample {
  double t = 0.0;
  const double* x_true = nullptr;  // model coordinates
  const double* y_d = nullptr;
  double u = 0.0;          // the command
  double u_applied = 0.0;  // the actuator's output
  double d1 = kNaN, d2 = kNaN;
  const double* w = nullptr;   // the plant's exogenous signals
  const double* cw = nullptr;  // the controller's measured w (sensor model only)
  int num_cw = 0;
  const double* y_meas = nullptr;
  const double* extra = nullptr;  // sensor model columns
  int num_extra = 0;
  const double* plant_x = nullptr;  // the plant's own states
  const ControlOutput* out = nullptr;
  bool active = false;  // the controller acted (else its columns are NaN)
  double hold_s = 0.0;
};

}  // namespace bstune

// One instruction set's region of the lock-step kernel (lockstep_kernel.cc includes this file in
// each): the lane operations, the bodies of the laws the loop instantiates, then the loop, in that
// order, so that all of it is compiled for the region's set.
// clang-format off
#include "vector_lane_ops.inc"
#include "control/backstepping_step.inc"
#include "control/baseline_step.inc"
#include "control/lateral_kalman_step.inc"
#include "sim/metrics_add.inc"
#include "sim/braking_rhs.inc"
#include "vehicle/lateral_truth.inc"
#include "lockstep_kernel.inc"
// clang-format on

// Internal: LateralKalman's step (lateral_kalman.h) written once on any lane type (lane_ops.h), in
// lateral_kalman_step.inc: LateralKalman::Step instantiates it on double (one_run:: below), the
// lock-step kernel on its lane vectors. Each lane does the one-run filter's IEEE operations in its
// order: the branches on the data (an innovation covariance that is not positive, a dropped frame,
// a non-finite reading) are masks, those on time (the first sample, a frame captured or delivered)
// shared. Every sum is in the order Eigen 3.4 gave it in the filter's first form
// (docs/estimation.md).
#pragma once

#include <array>

#include "bstune/control/lateral_kalman.h"
#include "lane_ops.h"

// The step for one run.
namespace bstune::one_run {
#include "lateral_kalman_step.inc"
}  // namespace bstune::one_run

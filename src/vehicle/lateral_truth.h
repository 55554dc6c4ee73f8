// Internal: what the vehicle's sensors read of a lateral error plant (83) (LateralPlantTruth,
// sensors.h), written once on any lane type (lane_ops.h): the sensors' truth source on double,
// the lock-step kernel on its lane vectors.
#pragma once

#include "bstune/sim/plant.h"
#include "bstune/vehicle/sensors.h"
#include "lane_ops.h"

namespace bstune::vehicle_internal {

/// SensorTruth on a lane type T.
template <class T>
struct SensorTruthT {
  T e_y, e_psi, kappa, kappa_rate, yaw_rate, vx, ay, delta;
};
/// Lane l of it.
template <class T>
SensorTruth LaneOf(const SensorTruthT<T>& t, int l) {
  SensorTruth s;
  s.e_y = t.e_y[l], s.e_psi = t.e_psi[l], s.kappa = t.kappa[l], s.kappa_rate = t.kappa_rate[l];
  s.yaw_rate = t.yaw_rate[l], s.vx = t.vx[l], s.ay = t.ay[l], s.delta = t.delta[l];
  return s;
}

}  // namespace bstune::vehicle_internal

// LateralTruth (lateral_truth.inc) for one run.
namespace bstune::one_run {
#include "lateral_truth.inc"
}  // namespace bstune::one_run

// Internal: the vehicle's sensors sampled in two halves around the Kalman filter's step
// (VehicleSensors' private SampleFront and SampleBack), for the tuner's lock-step kernel, which
// steps the filters of several runs at once on its lanes.
#pragma once

#include "bstune/vehicle/sensors.h"

namespace bstune::vehicle_internal {

struct SensorHalves {
  using Front = VehicleSensors::Front;
  static void SampleFront(const VehicleSensors& s, double t, double period_s, const double* plant_x,
                          const double* plant_w, double u_applied, bool noise, Rng* rng,
                          double* state, MeasurementModel::NoiseTally* tally, Front* front) {
    s.SampleFront(t, period_s, plant_x, plant_w, u_applied, noise, rng, state, tally, front);
  }
  static void SampleFrontGiven(const VehicleSensors& s, const SensorTruth& truth, double period_s,
                               double u_applied, bool noise, Rng* rng, double* state,
                               MeasurementModel::NoiseTally* tally, Front* front) {
    s.SampleFrontGiven(truth, period_s, u_applied, noise, rng, state, tally, front);
  }
  static void SampleBack(const VehicleSensors& s, const Front& front,
                         const LateralKalman::Estimate* estimate, double period_s, double* state,
                         double* x_meas, double* w_meas, double* w_dot_meas) {
    s.SampleBack(front, estimate, period_s, state, x_meas, w_meas, w_dot_meas);
  }
  static const LateralKalman::State* KalmanState(const VehicleSensors& s, const double* state) {
    return s.kalman_state(state);
  }
};

}  // namespace bstune::vehicle_internal

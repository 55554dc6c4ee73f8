// Internal: the field tables of the config objects (SCENARIO.json's timing, sensors, actuator,
// divergence, metrics and estimator blocks, the truth vehicle's road and driver, VEHICLE.json, a
// tuning job's cost, algorithm and pareto blocks). docs/formats.md and docs/tuning.md describe
// them; a test checks that every key is documented and that the writer's output reads back.
#pragma once

#include <span>

#include "bstune/control/lateral_kalman.h"
#include "bstune/io/scenario_io.h"
#include "bstune/io/tune_io.h"
#include "bstune/sim/scenario.h"
#include "bstune/vehicle/sensors.h"
#include "bstune/vehicle/truth_plant.h"
#include "bstune/vehicle/vehicle.h"
#include "config_fields.h"

namespace bstune::io {

/// timing: "plant_substeps" may also be "auto" (read by the caller).
std::span<const ConfigField<TimingConfig>> TimingFields();
/// A maneuver's own (its vehicle, road, driver, inputs and sensors are read as a scenario's).
std::span<const ConfigField<Maneuver>> ManeuverFields();
/// sensors on a model plant (the state's noise, latency, period and seed).
std::span<const ConfigField<SensorConfig>> SensorFields();
std::span<const ConfigField<ActuatorConfig>> ActuatorFields();
std::span<const ConfigField<DivergenceConfig>> DivergenceFields();
std::span<const ConfigField<MetricsOptions>> MetricsFields();
/// sensors {"type": "vehicle"}: the camera, gyro, speed, steering and accelerometer.
std::span<const ConfigField<VehicleSensorConfig>> VehicleSensorFields();
/// estimator {"type": "kalman"}: the filter's settings a scenario gives.
std::span<const ConfigField<LateralKalmanConfig>> KalmanFields();
/// plant.road: the scalars (curvature, bank and crosswind are time signals).
std::span<const ConfigField<RoadConfig>> RoadFields();
std::span<const ConfigField<DriverConfig>> DriverFields();
std::span<const ConfigField<VehicleParams>> VehicleFields();
std::span<const ConfigField<CostOptions>> CostFields();
/// algorithm: the budgets and tolerances ("global" and "local" name NLopt algorithms, read by the
/// caller).
std::span<const ConfigField<TuneOptions>> AlgorithmFields();
std::span<const ConfigField<ParetoSpec>> ParetoFields();

}  // namespace bstune::io

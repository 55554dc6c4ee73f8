#include "bstune/sim/scenario.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace bstune {

const char* ToString(ContinuousIntegrator integrator) {
  switch (integrator) {
    case ContinuousIntegrator::kRk4:
      return "rk4";
    case ContinuousIntegrator::kDopri5:
      return "dopri5";
    case ContinuousIntegrator::kRadau5:
      return "radau5";
  }
  return "?";
}

bool Scenario::HasNoise() const {
  if (measurement) return measurement->HasNoise();
  return std::any_of(sensors.noise_std.begin(), sensors.noise_std.end(),
                     [](double s) { return s > 0.0; });
}

namespace {

// The shapes of the plant, the model, the sensors and the initial state.
void CheckStructure(const Scenario& sc) {
  const auto& plant = sc.plant;
  const auto& model = sc.model;
  const auto& w = sc.w;
  const auto& measurement = sc.measurement;
  const double controller_start_s = sc.controller_start_s;
  const auto& x0 = sc.x0;
  if (!plant) throw ConfigError("", "plant", "missing");
  if (!model) throw ConfigError("", "model", "missing");
  const int n = model->n();
  if (plant->num_outputs() != n) {
    throw ConfigError("", "model",
                      "the controller's model has n = " + std::to_string(n) +
                          " but the plant outputs " + std::to_string(plant->num_outputs()) +
                          " model coordinates");
  }
  if (static_cast<int>(w.size()) != plant->num_w()) {
    throw ConfigError("", "w",
                      "the plant reads " + std::to_string(plant->num_w()) +
                          " exogenous signals (got " + std::to_string(w.size()) + ")");
  }
  if (measurement) {
    if (measurement->num_x() != n) {
      throw ConfigError("", "sensors",
                        "measure " + std::to_string(measurement->num_x()) +
                            " states but the model has n = " + std::to_string(n));
    }
    if (measurement->num_w() != model->num_w()) {
      throw ConfigError("", "sensors",
                        "measure " + std::to_string(measurement->num_w()) +
                            " exogenous signals but the model reads " +
                            std::to_string(model->num_w()));
    }
  } else if (plant->num_w() != model->num_w()) {
    throw ConfigError("", "w",
                      "the plant reads " + std::to_string(plant->num_w()) +
                          " exogenous signals, the model " + std::to_string(model->num_w()));
  }
  if (!std::isfinite(controller_start_s) || controller_start_s < 0.0) {
    throw ConfigError("", "controller.start_s", "must be finite and >= 0");
  }
  if (static_cast<int>(x0.size()) != plant->num_states()) {
    throw ConfigError("", "initial_state",
                      "needs " + std::to_string(plant->num_states()) + " entries (got " +
                          std::to_string(x0.size()) + ")");
  }
  for (size_t i = 0; i < x0.size(); ++i) {
    if (!std::isfinite(x0[i])) {
      throw ConfigError("", "initial_state[" + std::to_string(i) + "]", "not finite");
    }
  }
}

void CheckTiming(const TimingConfig& tm) {
  if (!std::isfinite(tm.duration_s) || tm.duration_s <= 0.0) {
    throw ConfigError("", "timing.duration_s", "must be finite and > 0");
  }
  if (!std::isfinite(tm.controller_period_s) || tm.controller_period_s <= 0.0) {
    throw ConfigError("", "timing.controller_period_s", "must be finite and > 0");
  }
  if (tm.controller_period_s > tm.duration_s) {
    throw ConfigError("", "timing.controller_period_s", "longer than the duration");
  }
  if (tm.duration_s / tm.controller_period_s > 5e7) {
    throw ConfigError("", "timing.duration_s", "more than 5e7 controller samples");
  }
  if (tm.plant_substeps < 1 || tm.plant_substeps > 10000) {
    throw ConfigError("", "timing.plant_substeps", "must be in [1, 10000]");
  }
  if (tm.adaptive()) {
    if (!(tm.rtol >= 1e-13 && tm.rtol <= 0.1)) {
      throw ConfigError("", "timing.rtol", "must be in [1e-13, 0.1]");
    }
    if (!(tm.atol >= 1e-15 && tm.atol <= 1.0)) {
      throw ConfigError("", "timing.atol", "must be in [1e-15, 1]");
    }
  }
  if (tm.auto_substeps && !(tm.substeps_tolerance > 0.0 && tm.substeps_tolerance < 1.0)) {
    throw ConfigError("", "timing.plant_substeps_tolerance", "must be in (0, 1)");
  }
}

// The sensors, the metrics' window, the actuator and the divergence bound.
void CheckLimits(const Scenario& sc, int n) {
  const TimingConfig& tm = sc.timing;
  const auto& sensors = sc.sensors;
  const auto& metrics = sc.metrics;
  const auto& actuator = sc.actuator;
  const auto& divergence = sc.divergence;
  if (!sensors.noise_std.empty() && static_cast<int>(sensors.noise_std.size()) != n) {
    throw ConfigError("", "sensors.noise_std",
                      "needs n = " + std::to_string(n) + " entries (got " +
                          std::to_string(sensors.noise_std.size()) + ")");
  }
  for (size_t i = 0; i < sensors.noise_std.size(); ++i) {
    if (!std::isfinite(sensors.noise_std[i]) || sensors.noise_std[i] < 0.0) {
      throw ConfigError("", "sensors.noise_std[" + std::to_string(i) + "]",
                        "must be finite and >= 0");
    }
  }
  if (!std::isfinite(sensors.latency_s) || sensors.latency_s < 0.0 || sensors.latency_s > 10.0) {
    throw ConfigError("", "sensors.latency_s", "must be in [0, 10] s");
  }
  if (!(sensors.period_s >= 0.0 && sensors.period_s <= tm.duration_s)) {
    throw ConfigError("", "sensors.period_s", "must be in [0, timing.duration_s]");
  }
  if (!(metrics.window_start_s >= 0.0 && metrics.window_start_s < tm.duration_s)) {
    throw ConfigError("", "metrics.window_start_s",
                      "must be in [0, timing.duration_s) (a window with no sample has no metrics)");
  }
  if (!(metrics.window_end_s > metrics.window_start_s)) {
    throw ConfigError("", "metrics.window_end_s", "must be after window_start_s");
  }
  if (!(metrics.z2_after_s >= 0.0 && std::isfinite(metrics.z2_after_s))) {
    throw ConfigError("", "metrics.z2_after_s", "must be finite and >= 0");
  }
  if (std::isnan(actuator.u_min) || std::isnan(actuator.u_max) ||
      !(actuator.u_min < actuator.u_max)) {
    throw ConfigError("", "actuator", "need u_min < u_max");
  }
  if (!(actuator.rate_max > 0.0)) {
    throw ConfigError("", "actuator.rate_max", "must be > 0 (or absent: no rate limit)");
  }
  if (!std::isfinite(actuator.lag_s) || actuator.lag_s < 0.0) {
    throw ConfigError("", "actuator.lag_s", "must be finite and >= 0");
  }
  if (!(divergence.state_limit > 0.0)) {
    throw ConfigError("", "divergence.state_limit", "must be > 0");
  }
}

// What the continuous mode cannot run.
void CheckContinuous(const Scenario& sc) {
  const auto& measurement = sc.measurement;
  const auto& sensors = sc.sensors;
  const auto& actuator = sc.actuator;
  const auto& controller = sc.controller;
  const double controller_start_s = sc.controller_start_s;
  if (measurement) throw ConfigError("", "sensors", "a sensor model needs the sampled mode");
  if (sc.plant && sc.plant->HidesState()) {
    throw ConfigError(
        "", "timing.mode",
        "the continuous mode needs the plant's derivatives: a co-simulation FMU steps "
        "itself (use its model-exchange interface, or the sampled mode)");
  }
  if (!sc.HasController() || controller_start_s > 0.0) {
    throw ConfigError("", "controller", "continuous mode needs the controller active from t = 0");
  }
  if (sc.HasNoise()) throw ConfigError("", "sensors.noise_std", "not available in continuous mode");
  if (sensors.latency_s > 0.0) {
    throw ConfigError("", "sensors.latency_s", "not available in continuous mode");
  }
  if (actuator.lag_s > 0.0)
    throw ConfigError("", "actuator.lag_s", "not available in continuous mode");
  if (!controller.gains.schedule.empty() && IsBackstepping(controller.kind))
    throw ConfigError("", "controller.gains.schedule", "not available in continuous mode");
  if (actuator.rate_max < std::numeric_limits<double>::infinity())
    throw ConfigError("", "actuator.rate_max", "not available in continuous mode");
  const S2dSource& s2d = controller.gains.s2d;
  if (IsBackstepping(controller.kind) && s2d.kind == S2dSourceKind::kDifference &&
      !(s2d.tau > 0.0)) {
    throw ConfigError(
        "controller.gains.s2d.tau: the difference source needs tau > 0 in continuous mode "
        "(it becomes the filtered derivative s/(tau s + 1))");
  }
}

}  // namespace

void Scenario::Validate() const {
  CheckStructure(*this);
  CheckTiming(timing);
  CheckLimits(*this, model->n());
  if (timing.mode == SimulationMode::kContinuous) CheckContinuous(*this);
}

}  // namespace bstune

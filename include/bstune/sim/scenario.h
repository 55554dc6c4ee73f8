// A closed-loop scenario: what `bstune simulate` reads from SCENARIO.json, and what the tuner
// builds its cost evaluations from.
#pragma once

#include <cmath>

#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "bstune/control/controller_spec.h"
#include "bstune/model/coupled_model.h"
#include "bstune/model/speed_family.h"
#include "bstune/sim/measurement.h"
#include "bstune/sim/metrics.h"
#include "bstune/sim/plant.h"
#include "bstune/sim/signals.h"

namespace bstune {

enum class SimulationMode {
  /// Plant by fixed-step RK4 at a sub-step of the controller period; controller and observer at
  /// their own period with zero-order hold (the default, and what a real controller does).
  kSampled,
  /// Controller and observer inside the integrator's stages (checking the theory).
  kContinuous,
};

/// The continuous mode's integrators (TimingConfig::integrator).
enum class ContinuousIntegrator { kRk4, kDopri5, kRadau5 };
inline constexpr ContinuousIntegrator kContinuousIntegrators[] = {
    ContinuousIntegrator::kRk4, ContinuousIntegrator::kDopri5, ContinuousIntegrator::kRadau5};
/// Its name in a scenario's timing.integrator and in summary.json: "rk4", "dopri5", "radau5".
const char* ToString(ContinuousIntegrator integrator);

struct TimingConfig {
  double duration_s = 20.0;
  double controller_period_s = 1e-3;
  int plant_substeps = 10;  ///< RK4 steps per controller period (h = T / substeps)
  SimulationMode mode = SimulationMode::kSampled;
  /// `plant_substeps: "auto"`: the sub-steps are to be chosen by ChooseSubsteps (substeps.h)
  /// before the runs that count — the fewest whose metrics agree with twice as many to
  /// `substeps_tolerance` (relative). Until then plant_substeps holds the first candidate, 1.
  bool auto_substeps = false;
  double substeps_tolerance = 1e-6;
  /// The continuous mode's integrator: fixed-step RK4 at h = T / plant_substeps, or one of two
  /// adaptive ones with the error per step held to atol + rtol |x| in every state, their steps
  /// free of the controller period (the record samples are read off their dense output): the
  /// Dormand–Prince 5(4) pair (`"integrator": "dopri5"`), or the implicit Radau IIA method of
  /// order 5 (`"radau5"`), whose steps are not bound by the loop's fast poles.
  ContinuousIntegrator integrator = ContinuousIntegrator::kRk4;
  bool adaptive() const { return integrator != ContinuousIntegrator::kRk4; }
  double rtol = 1e-6, atol = 1e-6;
  /// Controller samples of a run, t = 0 and t = duration included.
  int NumSamples() const {
    return static_cast<int>(std::llround(duration_s / controller_period_s)) + 1;
  }
};

struct SensorConfig {
  /// Standard deviation of the Gaussian noise on each measured model state x₁ … x_n (empty or
  /// zeros = none).
  std::vector<double> noise_std;
  /// Measurement latency [s], rounded to the plant sub-step.
  double latency_s = 0.0;
  /// Sensor sample period [s] (0 = the controller period); rounded to a multiple of it; the
  /// controller sees the latest sample (zero-order hold).
  double period_s = 0.0;
  uint64_t seed = 1;
};

struct ActuatorConfig {
  double u_min = -std::numeric_limits<double>::infinity();
  double u_max = std::numeric_limits<double>::infinity();
  /// First-order lag time constant [s] between the (saturated) command and the plant input.
  double lag_s = 0.0;
  /// Rate limit of the actuator's output [u/s] (brake pressure builds at a finite rate); infinite
  /// = none. Sampled mode only.
  double rate_max = std::numeric_limits<double>::infinity();
  /// Whether the controller knows the limits (and the rate limit) and clamps its own output
  /// (anti-windup of the DOB).
  bool controller_knows_limits = true;
};

struct DivergenceConfig {
  /// A run stops as diverged when any |state| exceeds this, or anything is not finite.
  double state_limit = 1e6;
};

struct Scenario {
  std::string name;
  std::string description;
  std::shared_ptr<const Plant> plant;
  /// The controller's model (its f_r, f_n, g and a_i); for a coupled truth plant usually the
  /// plant's own model (a consistent model, ERRATA 4).
  std::shared_ptr<const CoupledModel> model;
  /// The speed the controller's model holds at [m/s] (eq. (83)'s v_x; NaN for other models): what
  /// gains scheduled over speed use when no sensor measures the speed.
  double model_speed_mps = std::numeric_limits<double>::quiet_NaN();
  /// The controller's model over the forward speed (a lateral_error model with follow_speed):
  /// the proposed controller and the SMC evaluate it at the measured speed; null = the fixed
  /// model.
  std::shared_ptr<const SpeedModelFamily> model_family;
  /// Which controller runs (the proposed one, with or without its observer, a baseline, or none)
  /// with its parameters.
  ControllerSpec controller;
  double d1_hat0 = 0.0;
  double d2_hat0 = 0.0;
  /// When the controller starts acting: before controller_start_s the plant gets the open-loop
  /// input and the controller does not run (its observer and integrators start fresh at the
  /// first active sample). A controller of kind kNone never acts.
  double controller_start_s = 0.0;
  /// Input while the controller is not acting (zero when empty).
  TimeSignal open_loop_u;
  /// Reference y_d with its derivatives.
  TimeSignal reference;
  /// Exogenous signals the plant reads (plant->num_w() of them). Without a measurement model the
  /// controller gets the same signals (then model->num_w() must match) with their derivatives.
  std::vector<TimeSignal> w;
  std::vector<std::string> w_names;
  /// Optional sensor model producing the controller's x and w from the plant state.
  std::shared_ptr<const MeasurementModel> measurement;
  std::vector<double> x0;  ///< initial plant state
  TimingConfig timing;
  SensorConfig sensors;
  ActuatorConfig actuator;
  DivergenceConfig divergence;
  MetricsOptions metrics;

  bool HasNoise() const;
  bool HasController() const { return controller.kind != ControllerKind::kNone; }
  /// Checks consistency (dimensions, timing, continuous-mode restrictions). Throws ConfigError
  /// naming the field.
  void Validate() const;
};

}  // namespace bstune

// SCENARIO.json and GAINS.json: reading (with errors naming file and field) and writing.
// The formats are documented in the README ("File formats").
#pragma once

#include <string>

#include "bstune/control/gains.h"
#include "bstune/sim/scenario.h"

namespace bstune {

/// Reads a scenario file. Throws ConfigError "FILE: field.path: message" (or FILE:LINE:COL for
/// JSON syntax errors).
Scenario LoadScenario(const std::string& path);
/// The same from text; `origin` names the source in messages.
Scenario ParseScenario(const std::string& text, const std::string& origin);

/// MANEUVER.json: an open-loop drive of the truth vehicle (no controller) whose sensor readings
/// `bstune log` writes in the DESIGN log schema.
struct Maneuver {
  Scenario scenario;  ///< vehicle plant, driver inputs, sensors, timing
  double log_rate_hz = 100.0;
  std::string vehicle_name;
  double speed_kmh = 0.0;
};
Maneuver LoadManeuver(const std::string& path);
Maneuver ParseManeuver(const std::string& text, const std::string& origin);

/// Reads gains: a file whose top level is a gains object, or has one under "gains" (as written
/// by `bstune tune`).
Gains LoadGains(const std::string& path);
Gains ParseGains(const std::string& text, const std::string& origin);

/// Applies a GAINS.json to a scenario, as `simulate --gains` does: a file whose "controller" block
/// names a baseline (as `tune` writes for a baseline job) sets that controller and its params;
/// otherwise its gains replace the scenario's (and a "controller" type picks the observer). Its
/// "estimator" scales (a job that tuned estimator.q_scale) go to the scenario's Kalman estimator
/// (a scenario without one fails naming the field).
void ApplyGainsFile(const std::string& path, Scenario* scenario);

/// A controller as SCENARIO.json's "controller" block: {"type", "params" (baselines), "gains"},
/// for a model with n states.
std::string ControllerToJson(const ControllerSpec& spec, int n);

/// Gains as a JSON object (pretty-printed), the format LoadGains reads.
std::string GainsToJson(const Gains& gains, int indent = 2);

}  // namespace bstune

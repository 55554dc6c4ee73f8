// Internal: the signal terms of SCENARIO.json and MANEUVER.json (TERMS: a number, one term, or
// an array of terms summed) as TimeSignals and disturbances.
#pragma once

#include <string>

#include "bstune/sim/signals.h"
#include "json_config.h"

namespace bstune::io {

/// The time signal under `key` (empty when absent). `input`: input-only terms (chirp, prbs) are
/// allowed (plant inputs of the vehicle, open-loop inputs, maneuvers).
TimeSignal ParseTimeSignal(const Node& parent, const std::string& key, bool input = false);
/// A disturbance of time and of the states x1 … xn under `key`.
Disturbance ParseDisturbance(const Node& parent, const std::string& key, int n);

}  // namespace bstune::io

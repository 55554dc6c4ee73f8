// Internal: SCENARIO.json's and GAINS.json's controller block — its type, the parameters of that
// type through the parameter table (controller_spec.h), and their JSON.
#pragma once

#include "bstune/control/controller_spec.h"
#include "json_config.h"

namespace bstune::io {

/// The "controller" block: {"type", "gains" or "params", "d_hat0", "start_s"}.
struct ControllerBlock {
  ControllerSpec spec;
  double d1_hat0 = 0.0;
  double d2_hat0 = 0.0;
  double start_s = 0.0;
};

/// Reads a controller block for a model with n states, r in the first subsystem. The proposed
/// controller needs "gains", a baseline "params"; gains given to any kind are read and checked
/// (a bench keeps one scenario's gains under every controller).
ControllerBlock ParseControllerBlock(const Node& node, int n, int r);
/// A "type" field (default: the proposed controller); an unknown type fails naming the field.
ControllerKind ParseControllerKind(const Node& node);
/// A gains object (the table's gains of the proposed controller, and "s2d").
Gains ParseGainsNode(const Node& node);
/// A baseline's "params" object into spec->baseline, by the table of spec->kind.
void ParseParams(const Node& node, int n, int r, ControllerSpec* spec);
/// Valid gains for a controller that never uses them (a baseline, "none"): (s + 1)^r, all 1.
Gains PlaceholderGains(int r);

/// GAINS.json's "estimator" object: {"q_scale", "r_scale"}, each optional, positive.
EstimatorScales ParseEstimatorScales(const Node& node);
/// The scales that are set ({} when none).
Json EstimatorScalesJson(const EstimatorScales& scales);

Json GainsJson(const Gains& gains);
/// {"type", "gains"} for the proposed controller, {"type", "params"} for a baseline.
Json ControllerJson(const ControllerSpec& spec, int n);

}  // namespace bstune::io

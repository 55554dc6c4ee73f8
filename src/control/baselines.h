// Internal: the baseline controllers (LQR with integral action, PID, first-order SMC; see
// controller_spec.h) behind the ControlLaw interface. Built by MakeControlLaw.
#pragma once

#include <array>
#include <memory>
#include <string_view>

#include "bstune/control/controller_spec.h"

namespace bstune::internal {

/// A baseline for `spec.kind` (lqr, pid, smc) on the model. Throws ConfigError with the field
/// relative to the parameter block ("kp", "q[1]"; "" for an LQR without a stabilising solution).
std::unique_ptr<ControlLaw> MakeBaseline(const CoupledModel& model, const ControllerSpec& spec,
                                         const ControllerOptions& options);

/// "e0", "e1", …, "e16": the names of e₀ … e_r in the diagnostics of every family.
std::string_view ErrorName(int i);

}  // namespace bstune::internal

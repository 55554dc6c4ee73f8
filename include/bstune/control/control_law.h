// What the simulator runs at every controller sample: the proposed controller (45) or one of the
// baselines a user compares it with, behind one interface. Like BacksteppingController, a
// ControlLaw is a const description; its state is a ControlLawState the caller owns, and Step()
// is allocation-free and exception-free.
//
// Baselines, all on the same coupled-normal-form model as the proposed controller (for the
// vehicle: the lateral error model (83), u = F_bs), with the same measured x, w and limits:
//  * kLqr — LQR with integral action on e₁: the model linearised at x = 0, w = 0, augmented by
//    e₀ = ∫e₁, discretised with zero-order hold at the controller period; u = −K [e₀; e]
//    minimises Σ q_int e₀² + Σ q_i e_i² + r u² (discrete Riccati equation). Feedback only.
//  * kPid — u = −sgn(a_n g) (k_p e₁ + k_i ∫e₁ + k_d e₂) with e₂ the measured ė₁ (r ≥ 2) or a
//    difference of e₁ (r = 1); the sign makes positive gains stabilising.
//  * kSmc — first-order sliding mode with a boundary layer on s = e_n + Σ_{i<n} c_i e_i:
//    u = (−f_n − Σ_{i<n} c_i ė_i − k sat(s/φ)) / g, ė_i from the model without disturbances.
//  * the proposed controller without its observer (ControllerOptions::observer = false, d̂ ≡ 0)
//    and with no DBC at all (controller type "none") need no class of their own.
#pragma once

#include <array>
#include <memory>
#include <string>

#include "bstune/control/backstepping_controller.h"

namespace bstune {

enum class ControllerKind { kBackstepping, kLqr, kPid, kSmc };
const char* ToString(ControllerKind kind);
/// "backstepping_dob_sta", "lqr", "pid", "smc"; throws ConfigError otherwise.
ControllerKind ControllerKindFromString(const std::string& name);

/// The parameters of the baselines (only those of the chosen kind are used).
struct BaselineParams {
  // LQR: weights of e₀ = ∫e₁, of e₁ … e_n, and of u.
  double lqr_q_int = 1.0;
  std::array<double, kMaxStates> lqr_q{};  ///< q_1 … q_n (default: q_1 = 1, others 0)
  double lqr_r = 1e-6;
  // PID on e₁.
  double pid_kp = 1.0, pid_ki = 0.0, pid_kd = 0.0;
  // SMC: c_1 … c_{n−1}, switching gain k and boundary layer φ.
  std::array<double, kMaxStates> smc_c{};
  double smc_k = 1.0;
  double smc_phi = 1.0;

  BaselineParams() { lqr_q[0] = 1.0; }
};

/// A controller to build: the proposed one (gains, with or without observer) or a baseline.
struct ControllerSpec {
  ControllerKind kind = ControllerKind::kBackstepping;
  bool observer = true;  ///< backstepping: false = without the DOB (d̂ ≡ 0)
  Gains gains;           ///< backstepping
  BaselineParams baseline;
  std::string Name() const;  ///< e.g. "backstepping_dob_sta", "backstepping_no_dob", "lqr"
};

/// Plain data; everything a control law changes between steps.
struct ControlLawState {
  BacksteppingController::State bs;
  bool started = false;
  double e0 = 0.0;       ///< ∫e₁ (baselines)
  double e1_prev = 0.0;  ///< previous e₁ (PID with r = 1)
};

class ControlLaw {
 public:
  virtual ~ControlLaw() = default;
  virtual void Reset(ControlLawState* state) const noexcept = 0;
  virtual void Step(const BacksteppingController::Input& input, ControlLawState* state,
                    BacksteppingController::Output* output) const noexcept = 0;
  /// The proposed controller, when this is it (the continuous mode needs its derivatives).
  virtual const BacksteppingController* backstepping() const { return nullptr; }
};

/// Builds the control law for a model, period and limits. Throws ConfigError naming the field
/// (gains, parameters, an LQR whose Riccati equation has no stabilising solution).
std::unique_ptr<ControlLaw> MakeControlLaw(const CoupledModel& model, const ControllerSpec& spec,
                                           const ControllerOptions& options);

}  // namespace bstune

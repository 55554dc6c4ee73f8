// Sliding-mode backstepping controller with disturbance observer and super-twisting input,
// eqs. (7)–(8), (13)–(20) and (45), for a coupled-normal-form model of any n > r ≥ 1: the
// deployable part of bstune. The controller is a const description (model, gains, period);
// everything that changes lives in a State the caller owns. Step() is allocation-free,
// exception-free and on fixed-size storage, so a real-time task calls it at its sample rate
// (README, "Using the controller in your own code"). Its discretisation and gain schedule:
// docs/equations.md#the-proposed-controller-in-sampled-time.
#pragma once

#include <array>
#include <limits>

#include "bstune/common.h"
#include "bstune/control/control_law.h"
#include "bstune/control/gains.h"
#include "bstune/control/levant_differentiator.h"
#include "bstune/model/coupled_model.h"

namespace bstune {

/// The controller's state on a lane type T (double for one run; the tuner's lock-step kernel
/// runs several side by side). Plain data without initialisers: State below zeroes it.
template <class T>
struct BacksteppingStateT {
  bool started;
  T e0;                ///< ∫e₁, eq. (14)
  T xi1, xi2;          ///< auxiliary DOB states ξ₁, ξ₂, eq. (7)
  T phi2;              ///< integral state of the super-twisting input, φ̇₂ = −k_z2 sgn z₂
  T s2d_prev;          ///< `difference`: s₂d of the previous sample
  T s2d_dot_filtered;  ///< `difference`: the low-passed difference
  // Values of the previous sample, for the trapezoidal integrals.
  T e1_prev, xr_prev, xn_prev;
  T drift1_prev;  ///< f_r + Σ a_i x_i at the previous sample
  T fn_prev, g_prev, u_prev;
};

/// The gains a sample uses on a lane type T, with the DOB's discrete constants α_i = exp(−T/ε_i)
/// and β_i = (1 − α_i)/T.
template <class T>
struct BacksteppingRatesT {
  std::array<T, kMaxStates> sigma;
  T k_s1, k_z1, k_z2;
  T alpha1, alpha2, beta1, beta2;
};

class BacksteppingController {
 public:
  /// Everything that changes between steps. Plain data; copyable; zeros when built.
  struct State : BacksteppingStateT<double> {
    State() : BacksteppingStateT<double>{} {}
    LevantDifferentiator::State levant;  ///< `levant`
  };

  /// What the controller measures (see ControlInput): t, x₁ … x_n, w, ẇ (for `model`),
  /// y_d … y_d^(r+1).
  using Input = ControlInput;

  struct Output {
    double u = 0.0;                          ///< the input to apply, eq. (45)
    std::array<double, kMaxStates + 1> e{};  ///< e₀ … e_r, eqs. (13)–(14)
    double s1 = 0.0;                         ///< eq. (16)
    double s2 = 0.0;                         ///< eq. (18)
    double s2d = 0.0;                        ///< eq. (45)
    double s2d_dot = 0.0;                    ///< from the selected source
    double z2 = 0.0;                         ///< s₂ − s₂d
    double phi1 = 0.0;
    double phi2 = 0.0;
    double d1_hat = 0.0;
    double d2_hat = 0.0;
    bool finite = true;  ///< false if any input or result was not finite (u is then 0)
    /// The continuous form's model at the input, as ControlOutput::model (null in Step).
    const CoupledModel* model = nullptr;
    double model_f_r = 0.0, model_f_n = 0.0, model_g = 0.0, model_s2 = 0.0;
  };

  /// Number of controller states in the continuous-time form, at most:
  /// [e₀, ξ₁, ξ₂, φ₂, source₀, source₁].
  static constexpr int kNumContinuousStates = 6;
  /// The continuous-time form's states for this ṡ₂d source: the first four, then the difference
  /// filter's state or the Levant differentiator's two (none for the model source).
  int num_continuous_states() const noexcept {
    return 4 + (gains_.s2d.kind == S2dSourceKind::kDifference ? 1
                : gains_.s2d.kind == S2dSourceKind::kLevant   ? 2
                                                              : 0);
  }

  /// Validates everything (throws ConfigError naming the field: "k_s1", "sigma", "s2d.L" of the
  /// gains, "a" of the model for Assumption 2, "period_s" of the options): gains for r,
  /// Assumption 2 of the model, period and limits. The model must outlive the controller.
  BacksteppingController(const CoupledModel& model, const Gains& gains,
                         const ControllerOptions& options);

  const CoupledModel& model() const { return *model_; }
  const Gains& gains() const { return gains_; }
  const ControllerOptions& options() const { return options_; }

  void Reset(State* state) const;

  /// One sample: observer update, then eq. (45). Allocation-free, exception-free.
  void Step(const Input& input, State* state, Output* output) const noexcept;

  /// Continuous-time form for checking the theory: initial controller state for the first
  /// input, then u and the controller state derivative at (input, z); z and z_dot hold
  /// num_continuous_states() values.
  void ContinuousInitialState(const Input& input, double* z) const noexcept;
  void ContinuousDerivatives(const Input& input, const double* z, Output* output,
                             double* z_dot) const noexcept;

 private:
  using Rates = BacksteppingRatesT<double>;
  /// The schedule's rates at speed v (allocation-free).
  Rates ScheduledRates(double v) const noexcept;

  const CoupledModel* model_;
  Gains gains_;
  ControllerOptions options_;
  int n_;
  int r_;
  Rates fixed_;       // the fixed gains' rates
  double alpha_tau_;  // exp(−T/τ) of the difference low-pass
};

}  // namespace bstune

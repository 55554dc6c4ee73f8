// The interface between a controller and what runs it (the simulator, a real-time task), for any
// controller family: a const ControlLaw, its state in a ControlLawState the caller owns, Step()
// allocation-free and exception-free; a ControlOutput with u and the family's own signals in a
// fixed-size diagnostics block, named by DiagnosticNames() and asked for by name once
// (DiagnosticIndex), never by the law's type (docs/architecture.md).
#pragma once

#include <array>
#include <cstddef>
#include <limits>
#include <new>
#include <span>
#include <string_view>
#include <type_traits>

#include "bstune/common.h"

namespace bstune {

class SpeedModelFamily;
class LqrDesignStore;
class CoupledModel;

/// What a controller measures at one sample.
struct ControlInput {
  double t = 0.0;
  const double* x = nullptr;      ///< measured state x₁ … x_n (n entries)
  const double* w = nullptr;      ///< exogenous signals (num_w entries; may be null if 0)
  const double* w_dot = nullptr;  ///< their time derivatives (null = 0)
  const double* y_d = nullptr;    ///< y_d, ẏ_d, …, y_d^(r+1) (r + 2 entries)
  /// The measured forward speed [m/s] for gains scheduled over speed; NaN = not measured.
  double speed = std::numeric_limits<double>::quiet_NaN();
};

/// Capacity of a ControlOutput's diagnostics block.
inline constexpr int kMaxDiagnostics = 32;

/// What a controller gives at one sample.
struct ControlOutput {
  double u = 0.0;      ///< the input to apply
  bool finite = true;  ///< false if any input or result was not finite (u is then 0)
  /// The family's own signals, in the order of ControlLaw::DiagnosticNames().
  std::array<double, kMaxDiagnostics> diagnostics{};
  /// A continuous-time law's model at its input (x, w, t), where it evaluated one model there
  /// (not two interpolated): f_r, f_n, g and s₂. A plant of the same model needs them at the same
  /// (x, w, t), and reads them here instead (the simulator's continuous mode); null: none.
  const CoupledModel* model = nullptr;
  double model_f_r = 0.0, model_f_n = 0.0, model_g = 0.0, model_s2 = 0.0;
};

/// Options a controller gets from where it runs.
struct ControllerOptions {
  double period_s = 1e-3;  ///< controller period T [s], > 0
  /// Known actuator limits; the controller clamps its own output (and an observer uses the
  /// clamped value). Infinite = none.
  double u_min = -std::numeric_limits<double>::infinity();
  double u_max = std::numeric_limits<double>::infinity();
  /// Known rate limit of the actuator [u/s]: the output moves at most rate_max · T from the last
  /// one (the first output is not limited). Infinite = none.
  double rate_max = std::numeric_limits<double>::infinity();
  /// The speed a schedule of gains holds at when the input carries none [m/s] (the model's
  /// speed); NaN = none (then the fixed gains).
  double speed_mps = std::numeric_limits<double>::quiet_NaN();
  /// The controller's model over the forward speed: with one, the proposed controller and the
  /// SMC evaluate it at the input's measured speed (ControlInput::speed) every sample, instead of
  /// the fixed model (which still holds without a measured speed). Must outlive the law.
  const SpeedModelFamily* model_family = nullptr;
  /// Initial disturbance estimates d̂₁(0), d̂₂(0) of a controller with a disturbance observer.
  double d1_hat0 = 0.0;
  double d2_hat0 = 0.0;
  /// false: a controller with a disturbance observer runs without it (d̂₁ = d̂₂ = 0).
  bool observer = true;
  /// Where an LQR looks up and keeps its design while it is built (the law holds no reference to
  /// it afterwards); nullptr = solved every time.
  LqrDesignStore* lqr_designs = nullptr;
};

/// The mutable data of a control law, owned by the caller: fixed-size, suitably aligned storage in
/// which the law keeps its own plain-data (trivially copyable) state. Copyable; no heap.
class ControlLawState {
 public:
  static constexpr std::size_t kCapacity = 512;

  /// Starts a fresh T in the storage (what a law's Reset does).
  template <class T>
  T* Emplace() noexcept {
    CheckFits<T>();
    return ::new (static_cast<void*>(storage_)) T{};
  }
  /// The T that Emplace started (a law reads only its own type).
  template <class T>
  T* As() noexcept {
    CheckFits<T>();
    return std::launder(reinterpret_cast<T*>(storage_));
  }
  template <class T>
  const T* As() const noexcept {
    CheckFits<T>();
    return std::launder(reinterpret_cast<const T*>(storage_));
  }

 private:
  template <class T>
  static constexpr void CheckFits() {
    static_assert(sizeof(T) <= kCapacity, "a control law's state must fit ControlLawState");
    static_assert(alignof(T) <= alignof(std::max_align_t), "over-aligned control law state");
    static_assert(std::is_trivially_copyable_v<T> && std::is_trivially_destructible_v<T>,
                  "a control law's state must be plain data");
  }
  alignas(std::max_align_t) unsigned char storage_[kCapacity] = {};
};

class ContinuousControlLaw;

class ControlLaw {
 public:
  virtual ~ControlLaw() = default;

  /// The names of the signals in ControlOutput::diagnostics, in order (at most kMaxDiagnostics).
  virtual std::span<const std::string_view> DiagnosticNames() const = 0;
  /// Index of a diagnostic by name, or −1 when this law has no such signal. For setup, not for
  /// the step (it compares strings).
  int DiagnosticIndex(std::string_view name) const;

  /// Starts a fresh state (observer, integrators, differentiators at their initial values).
  virtual void Reset(ControlLawState* state) const noexcept = 0;
  /// One sample. Allocation-free, exception-free.
  virtual void Step(const ControlInput& input, ControlLawState* state,
                    ControlOutput* output) const noexcept = 0;

  /// The continuous-time form of this law, for checking the theory; null when it has none.
  virtual const ContinuousControlLaw* Continuous() const { return nullptr; }
};

/// The continuous-time form of a control law: its own states z integrate with the plant's, and
/// u is evaluated at every integrator stage. The diagnostics have the sampled law's names.
class ContinuousControlLaw {
 public:
  virtual ~ContinuousControlLaw() = default;
  /// Number of controller states z (at most kMaxContinuousControllerStates).
  virtual int num_states() const = 0;
  /// z at the first input.
  virtual void InitialState(const ControlInput& input, double* z) const noexcept = 0;
  /// u (and the diagnostics) and ż at (input, z).
  virtual void Derivatives(const ControlInput& input, const double* z, ControlOutput* output,
                           double* z_dot) const noexcept = 0;
};

/// Capacity for a continuous-time law's states (workspaces are sized by it).
inline constexpr int kMaxContinuousControllerStates = 16;

}  // namespace bstune

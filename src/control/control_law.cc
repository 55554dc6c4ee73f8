// The family-neutral control interface (control_law.h) and the factory of every kind
// (controller_spec.h): the proposed controller behind ControlLaw, and the baselines.
#include "bstune/control/control_law.h"

#include "baselines.h"
#include "bstune/control/backstepping_controller.h"
#include "bstune/control/controller_spec.h"

namespace bstune {

int ControlLaw::DiagnosticIndex(std::string_view name) const {
  const std::span<const std::string_view> names = DiagnosticNames();
  for (size_t i = 0; i < names.size(); ++i) {
    if (names[i] == name) return static_cast<int>(i);
  }
  return -1;
}

namespace {

// Diagnostics of the proposed controller: s₁, s₂, s₂d, ṡ₂d, z₂, φ₁, φ₂, d̂₁, d̂₂, e₀ … e_r.
enum : int { kS1 = 0, kS2, kS2d, kS2dDot, kZ2, kPhi1, kPhi2, kD1Hat, kD2Hat, kE0 };
constexpr std::string_view kSignalNames[] = {"s1",   "s2",   "s2d",    "s2d_dot", "z2",
                                             "phi1", "phi2", "d1_hat", "d2_hat"};

// BacksteppingController (its own typed Input, State and Output, what a real-time user calls
// directly) as a ControlLaw, with its continuous-time form.
class BacksteppingLaw final : public ControlLaw, public ContinuousControlLaw {
 public:
  BacksteppingLaw(const CoupledModel& model, const Gains& gains, const ControllerOptions& options)
      : controller_(model, gains, options), r_(model.r()) {
    for (std::string_view n : kSignalNames) names_[static_cast<size_t>(num_names_++)] = n;
    for (int i = 0; i <= r_; ++i) {
      names_[static_cast<size_t>(num_names_++)] = internal::ErrorName(i);
    }
  }

  std::span<const std::string_view> DiagnosticNames() const override {
    return {names_.data(), static_cast<size_t>(num_names_)};
  }
  void Reset(ControlLawState* s) const noexcept override {
    controller_.Reset(s->Emplace<BacksteppingController::State>());
  }
  void Step(const ControlInput& in, ControlLawState* s,
            ControlOutput* out) const noexcept override {
    BacksteppingController::Output typed;
    controller_.Step(in, s->As<BacksteppingController::State>(), &typed);
    Publish(typed, out);
  }
  const ContinuousControlLaw* Continuous() const override { return this; }

  int num_states() const override { return controller_.num_continuous_states(); }
  void InitialState(const ControlInput& in, double* z) const noexcept override {
    controller_.ContinuousInitialState(in, z);
  }
  void Derivatives(const ControlInput& in, const double* z, ControlOutput* out,
                   double* z_dot) const noexcept override {
    BacksteppingController::Output typed;
    controller_.ContinuousDerivatives(in, z, &typed, z_dot);
    Publish(typed, out);
  }

 private:
  void Publish(const BacksteppingController::Output& typed, ControlOutput* out) const noexcept {
    out->u = typed.u;
    out->finite = typed.finite;
    out->model = typed.model;
    out->model_f_r = typed.model_f_r;
    out->model_f_n = typed.model_f_n;
    out->model_g = typed.model_g;
    out->model_s2 = typed.model_s2;
    double* d = out->diagnostics.data();
    d[kS1] = typed.s1;
    d[kS2] = typed.s2;
    d[kS2d] = typed.s2d;
    d[kS2dDot] = typed.s2d_dot;
    d[kZ2] = typed.z2;
    d[kPhi1] = typed.phi1;
    d[kPhi2] = typed.phi2;
    d[kD1Hat] = typed.d1_hat;
    d[kD2Hat] = typed.d2_hat;
    for (int i = 0; i <= r_; ++i) d[kE0 + i] = typed.e[static_cast<size_t>(i)];
  }

  BacksteppingController controller_;
  int r_;
  std::array<std::string_view, kMaxDiagnostics> names_{};
  int num_names_ = 0;
};

}  // namespace

std::unique_ptr<ControlLaw> MakeControlLaw(const CoupledModel& model, const ControllerSpec& spec,
                                           const ControllerOptions& options) {
  switch (spec.kind) {
    case ControllerKind::kNone:
      throw ConfigError("", "type", "\"none\" is no controller");
    case ControllerKind::kBackstepping:
    case ControllerKind::kBacksteppingNoDob: {
      if (auto e = spec.gains.Check(model.r())) throw e->Within("gains");
      ControllerOptions o = options;
      o.observer = spec.kind == ControllerKind::kBackstepping;
      return std::make_unique<BacksteppingLaw>(model, spec.gains, o);
    }
    case ControllerKind::kLqr:
    case ControllerKind::kPid:
    case ControllerKind::kSmc:
      try {
        return internal::MakeBaseline(model, spec, options);
      } catch (const ConfigError& e) {
        throw e.Within("params");
      }
  }
  throw ConfigError("", "type", "unknown controller kind");
}

}  // namespace bstune

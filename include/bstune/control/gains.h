// Gains of the sliding-mode backstepping controller with DOB and super-twisting input, eq. (45),
// and the source of ṡ₂d (ERRATA, "Open point: ṡ₂d").
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "bstune/common.h"

namespace bstune {

/// How the controller obtains ṡ₂d, the time derivative of the desired virtual input (45).
enum class S2dSourceKind {
  /// Differentiate s₂d along the nominal model (AD gradient of f_r), with d₁ replaced by d̂₁ and
  /// the derivative of d̂₁ predicted as 0. No derivative of a measurement.
  kModel,
  /// Backward difference over one controller period, optionally low-pass filtered (τ).
  kDifference,
  /// Levant's first-order robust exact differentiator with Lipschitz constant L.
  kLevant,
};

const char* ToString(S2dSourceKind kind);
/// Parses "model", "difference", "levant"; std::nullopt otherwise.
std::optional<S2dSourceKind> S2dSourceFromString(std::string_view name);
/// "\"model\", \"difference\" or \"levant\"", for messages.
inline constexpr const char* kS2dSourceNames = "\"model\", \"difference\" or \"levant\"";

struct S2dSource {
  S2dSourceKind kind = S2dSourceKind::kModel;
  /// difference: time constant of the first-order low-pass on the difference [s]; 0 = none.
  /// In continuous mode the difference becomes the filtered derivative s/(τs + 1) and needs τ > 0.
  double tau = 0.0;
  /// levant: Lipschitz constant L of ṡ₂d, i.e. a bound on |s̈₂d| [units of s₂ / s²].
  double L = 1000.0;
  /// levant: gain of the sign term, ż₁ = −λ₀ L sgn(z₀ − s₂d) (λ₀ = 1.1).
  double lambda0 = 1.1;
  /// levant: gain of the square-root term, ż₀ = z₁ − λ₁ √L |z₀ − s₂d|^½ sgn(z₀ − s₂d) (λ₁ = 1.5).
  double lambda1 = 1.5;
  /// levant: forward-Euler sub-steps of the differentiator per controller period (input held).
  int substeps = 1;
};

/// The most speeds a gain schedule holds.
inline constexpr std::size_t kMaxSchedulePoints = 64;

/// One point of a gain schedule over the forward speed: the gains that vary with it.
struct ScheduledGains {
  double speed_mps = 0.0;
  std::vector<double> sigma;
  double k_s1 = 0.0, k_z1 = 0.0, k_z2 = 0.0, eps1 = 0.0, eps2 = 0.0;
};

struct Gains {
  /// σ₀ … σ_{r−1} of s₁ = e_r + Σ σ_i e_i, eq. (16): s^r + σ_{r−1}s^{r−1} + … + σ₀ Hurwitz.
  std::vector<double> sigma;
  double k_s1 = 0.0;  ///< rate of s₁, eq. (20), > 0
  double k_z1 = 0.0;  ///< super-twisting φ₁ = k_z1 |z₂|^½ sgn z₂, > 0
  double k_z2 = 0.0;  ///< super-twisting φ̇₂ = −k_z2 sgn z₂, > 0
  double eps1 = 0.0;  ///< DOB time constant of d̂₁ [s], eq. (8), > 0
  double eps2 = 0.0;  ///< DOB time constant of d̂₂ [s], eq. (8), > 0
  S2dSource s2d;
  /// A schedule over the measured forward speed (empty: the fixed gains above), as production
  /// lateral controllers schedule theirs: points by increasing speed, σ, k_s1, k_z1, k_z2, ε₁, ε₂
  /// linearly interpolated between them and clamped at the ends; the ṡ₂d source stays fixed.
  /// Where the controller knows no speed the fixed gains hold.
  std::vector<ScheduledGains> schedule;

  /// These gains at speed v [m/s]: the schedule's interpolation, or *this without one (the
  /// returned gains have no schedule).
  Gains AtSpeed(double v) const;

  /// Checks the gains for a first subsystem of order r against the parameter table
  /// (controller_spec.h): the error's field is the gain's ("k_s1", "sigma", "s2d.L").
  std::optional<ConfigError> Check(int r) const;
  /// The same as a message that starts with the field ("k_s1: must be finite and > 0 (got -1)").
  bool IsValid(int r, std::string* error) const;
};

/// The scalar gains a schedule holds (σ besides), each with its field in a point and in the
/// fixed gains: the one list the parser, the writer, the tuner's names and the interpolation use.
struct ScheduledScalar {
  const char* name;
  double ScheduledGains::*point;
  double Gains::*fixed;
};
inline constexpr ScheduledScalar kScheduledScalars[] = {
    {"k_s1", &ScheduledGains::k_s1, &Gains::k_s1},
    {"k_z1", &ScheduledGains::k_z1, &Gains::k_z1},
    {"k_z2", &ScheduledGains::k_z2, &Gains::k_z2},
    {"eps1", &ScheduledGains::eps1, &Gains::eps1},
    {"eps2", &ScheduledGains::eps2, &Gains::eps2}};

/// Where speed v falls in a schedule (not empty, v finite): the points a and b either side and
/// the weight f of b; clamped at the ends (a = b, f = 0). Allocation-free: the controller's step
/// interpolates with it, and Gains::AtSpeed.
struct ScheduleBracket {
  const ScheduledGains* a;
  const ScheduledGains* b;
  double f;
  /// a's value when f = 0 (bit for bit), else a + f (b − a).
  double Lerp(double ScheduledGains::*field) const {
    return f > 0.0 ? a->*field + f * (b->*field - a->*field) : a->*field;
  }
  double LerpSigma(std::size_t i) const {
    return f > 0.0 ? a->sigma[i] + f * (b->sigma[i] - a->sigma[i]) : a->sigma[i];
  }
};
ScheduleBracket BracketSchedule(const std::vector<ScheduledGains>& schedule, double v) noexcept;

/// The gains of Section 5.1 (k_s1 = 1000, k_z1 = 20, k_z2 = 10, σ = (100, 20), ε = (0.1, 0.05)).
Gains PaperExampleGains();

}  // namespace bstune

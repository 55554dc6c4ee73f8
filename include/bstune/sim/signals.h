// Signals of time (references y_d, exogenous inputs w) with analytic derivatives, and
// disturbances of time and state (d₁, d₂ of eq. (1)).
//
// A TimeSignal is a sum of terms, each with closed-form derivatives of any order, so the
// controller gets y_d, ẏ_d, …, y_d^(r+1) exactly (Section 3 needs derivatives up to order r+1).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace bstune {

struct TimeTerm {
  enum class Kind {
    kConstant,    ///< value
    kExpSin,      ///< amplitude · e^{λt} · sin(ωt + φ)
    kPolynomial,  ///< Σ c_k t^k
    kStep,        ///< value · H(t − t0) (derivatives taken as 0)
    kSmoothStep,  ///< from 0 to value over [t0, t1], 7th-order polynomial (C³), then value
    kSinePulse,   ///< amplitude · sin(2π (t − t0)/(t1 − t0)) on [t0, t1], 0 elsewhere
    // Input-only terms (maneuver inputs): exact values, derivatives reported as 0.
    kChirp,  ///< amplitude · sin(2π (f0 τ + (f1 − f0) τ²/(2 (t1 − t0)))), τ = t − t0 on [t0, t1]
    kPrbs,  ///< amplitude · (±1), switching at seeded random times (table), on [t0, t1]
  };
  Kind kind = Kind::kConstant;
  double value = 0.0;                // constant, step, smooth step
  double amplitude = 0.0;            // exp_sin
  double lambda = 0.0;               // exp_sin: exponent [1/s]
  double omega = 0.0;                // exp_sin: angular frequency [rad/s]
  double phase = 0.0;                // exp_sin: [rad]
  double t0 = 0.0;                   // step, smooth step start [s]
  double t1 = 0.0;                   // smooth step end [s]
  std::vector<double> coefficients;  // polynomial, ascending powers of t
  double f0 = 0.0, f1 = 0.0;         // chirp start and end frequency [Hz]
  /// prbs: switching times (ascending) and the level after each, as (time, level) pairs.
  std::vector<double> table;

  /// True for the input-only kinds (no derivatives).
  bool InputOnly() const { return kind == Kind::kChirp || kind == Kind::kPrbs; }
  /// A PRBS term: levels ±amplitude held for seeded random durations in [min_dwell, max_dwell].
  static TimeTerm Prbs(double amplitude, double t0, double t1, double min_dwell, double max_dwell,
                       uint64_t seed);

  /// Value and derivatives 0..order at t into out[0..order].
  void Evaluate(double t, int order, double* out) const;
  /// kExpSin: Evaluate's derivatives with cos(ωt + φ) and sin(ωt + φ) given.
  void ExpSinDerivatives(double t, int order, double cos_angle, double sin_angle,
                         double* out) const;
  /// Value only (fast path for the integrator).
  double Value(double t) const;
};

class TimeSignal {
 public:
  TimeSignal() = default;
  explicit TimeSignal(std::vector<TimeTerm> terms) : terms_(std::move(terms)) {}

  /// The paper's reference y_d = (1 − e^{−a t}) · amplitude · sin(ω t), Section 5.1.
  static TimeSignal PaperReference(double a = 2.0, double omega = 0.2, double amplitude = 1.0);
  static TimeSignal Constant(double value);

  void Add(const TimeTerm& term) { terms_.push_back(term); }
  /// Value and derivatives 0..order into out[0..order]. Allocation-free.
  void Evaluate(double t, int order, double* out) const;
  double Value(double t) const;
  bool empty() const { return terms_.empty(); }
  const std::vector<TimeTerm>& terms() const { return terms_; }

 private:
  std::vector<TimeTerm> terms_;
};

/// A term of a disturbance that depends on one state x_j (0-based index `state`).
struct StateTerm {
  enum class Kind {
    kSin,     ///< amplitude · sin(ω x_j + φ)
    kCos,     ///< amplitude · cos(ω x_j + φ)
    kLinear,  ///< amplitude · x_j
  };
  Kind kind = Kind::kSin;
  int state = 0;
  double amplitude = 0.0;
  double omega = 0.0;
  double phase = 0.0;

  double Value(const double* x) const;
};

/// d(t, x) = Σ time terms + Σ state terms, e.g. d₂ = 2 + cos(5 x₁) of Section 5.1.
class Disturbance {
 public:
  Disturbance() = default;
  Disturbance(TimeSignal time_part, std::vector<StateTerm> state_terms)
      : time_part_(std::move(time_part)), state_terms_(std::move(state_terms)) {}

  double Value(double t, const double* x) const { return time_part_.Value(t) + StateValue(x); }
  /// The state-dependent terms alone.
  double StateValue(const double* x) const {
    double d = 0.0;
    for (const StateTerm& term : state_terms_) d += term.Value(x);
    return d;
  }
  bool empty() const { return time_part_.empty() && state_terms_.empty(); }
  const TimeSignal& time_part() const { return time_part_; }
  const std::vector<StateTerm>& state_terms() const { return state_terms_; }
  /// Largest state index used, or −1.
  int MaxStateIndex() const;

 private:
  TimeSignal time_part_;
  std::vector<StateTerm> state_terms_;
};

}  // namespace bstune

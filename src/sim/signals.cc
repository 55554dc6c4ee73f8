#include "bstune/sim/signals.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace bstune {

namespace {

// Smooth step 0 → 1 on s ∈ [0, 1]: p(s) = 35s⁴ − 84s⁵ + 70s⁶ − 20s⁷ (zero 1st–3rd derivatives
// at both ends). Coefficients in ascending powers.
constexpr double kSmooth[8] = {0, 0, 0, 0, 35, -84, 70, -20};

// k-th derivative of Σ c_i s^i at s.
double PolyDerivative(const double* c, int size, int k, double s) {
  double value = 0.0;
  double power = 1.0;
  for (int i = k; i < size; ++i) {
    double falling = 1.0;  // i (i−1) … (i−k+1)
    for (int j = 0; j < k; ++j) falling *= static_cast<double>(i - j);
    value += c[i] * falling * power;
    power *= s;
  }
  return value;
}

}  // namespace

void TimeTerm::Evaluate(double t, int order, double* out) const {
  for (int k = 0; k <= order; ++k) out[k] = 0.0;
  switch (kind) {
    case Kind::kConstant:
      out[0] = value;
      return;
    case Kind::kStep:
      out[0] = t >= t0 ? value : 0.0;
      return;
    case Kind::kExpSin: {
      const double angle = omega * t + phase;
      ExpSinDerivatives(t, order, std::cos(angle), std::sin(angle), out);
      return;
    }
    case Kind::kPolynomial: {
      const int size = static_cast<int>(coefficients.size());
      for (int k = 0; k <= order; ++k) out[k] = PolyDerivative(coefficients.data(), size, k, t);
      return;
    }
    case Kind::kSinePulse: {
      if (t < t0 || t > t1) return;
      const double w = 2.0 * std::numbers::pi / (t1 - t0);
      double wk = amplitude;
      for (int k = 0; k <= order; ++k) {
        out[k] = wk * std::sin(w * (t - t0) + k * std::numbers::pi / 2);
        wk *= w;
      }
      return;
    }
    case Kind::kChirp:
    case Kind::kPrbs:
      out[0] = Value(t);
      return;
    case Kind::kSmoothStep: {
      if (t <= t0) return;
      if (t >= t1) {
        out[0] = value;
        return;
      }
      const double duration = t1 - t0;
      const double s = (t - t0) / duration;
      double scale = value;
      for (int k = 0; k <= order; ++k) {
        out[k] = scale * PolyDerivative(kSmooth, 8, k, s);
        scale /= duration;
      }
      return;
    }
  }
}

void TimeTerm::ExpSinDerivatives(double t, int order, double cos_angle, double sin_angle,
                                 double* out) const {
  // d^k/dt^k e^{λt} sin(ωt + φ) = e^{λt} Im( e^{i(ωt + φ)} (λ + iω)^k ): rotate by λ + iω.
  const double envelope = amplitude * (lambda == 0.0 ? 1.0 : std::exp(lambda * t));
  double re = cos_angle * envelope;
  double im = sin_angle * envelope;
  for (int k = 0; k <= order; ++k) {
    out[k] = im;
    const double next_re = re * lambda - im * omega;
    im = re * omega + im * lambda;
    re = next_re;
  }
}

double TimeTerm::Value(double t) const {
  switch (kind) {
    case Kind::kConstant:
      return value;
    case Kind::kStep:
      return t >= t0 ? value : 0.0;
    case Kind::kExpSin:
      return amplitude * (lambda == 0.0 ? 1.0 : std::exp(lambda * t)) * std::sin(omega * t + phase);
    case Kind::kChirp: {
      if (t < t0 || t > t1) return 0.0;
      const double tau = t - t0;
      return amplitude * std::sin(2.0 * std::numbers::pi *
                                  (f0 * tau + (f1 - f0) * tau * tau / (2.0 * (t1 - t0))));
    }
    case Kind::kPrbs: {
      if (t < t0 || t > t1 || table.empty()) return 0.0;
      // Last switching time ≤ t (pairs: time, level).
      size_t lo = 0, hi = table.size() / 2;
      while (hi - lo > 1) {
        const size_t mid = (lo + hi) / 2;
        if (table[2 * mid] <= t)
          lo = mid;
        else
          hi = mid;
      }
      return table[2 * lo + 1];
    }
    default: {
      double v = 0.0;
      Evaluate(t, 0, &v);
      return v;
    }
  }
}

TimeTerm TimeTerm::Prbs(double amplitude, double t0, double t1, double min_dwell, double max_dwell,
                        uint64_t seed) {
  TimeTerm term;
  term.kind = Kind::kPrbs;
  term.amplitude = amplitude;
  term.t0 = t0;
  term.t1 = t1;
  uint64_t state = seed * 0x9e3779b97f4a7c15ULL + 0x632be59bd9b4e019ULL;
  auto uniform = [&state]() {  // splitmix64 → (0, 1)
    uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    z ^= z >> 31;
    return (static_cast<double>(z >> 11) + 0.5) * 0x1.0p-53;
  };
  double t = t0;
  while (t < t1) {
    term.table.push_back(t);
    term.table.push_back(uniform() < 0.5 ? -amplitude : amplitude);
    t += min_dwell + (max_dwell - min_dwell) * uniform();
  }
  return term;
}

TimeSignal TimeSignal::PaperReference(double a, double omega, double amplitude) {
  // (1 − e^{−at}) A sin ωt = A sin ωt − A e^{−at} sin ωt
  TimeTerm steady;
  steady.kind = TimeTerm::Kind::kExpSin;
  steady.amplitude = amplitude;
  steady.omega = omega;
  TimeTerm transient = steady;
  transient.amplitude = -amplitude;
  transient.lambda = -a;
  return TimeSignal({steady, transient});
}

TimeSignal TimeSignal::Constant(double value) {
  TimeTerm term;
  term.kind = TimeTerm::Kind::kConstant;
  term.value = value;
  return TimeSignal({term});
}

void TimeSignal::Evaluate(double t, int order, double* out) const {
  constexpr int kMaxOrder = 32;
  double buffer[kMaxOrder + 1];
  order = std::min(order, kMaxOrder);
  for (int k = 0; k <= order; ++k) out[k] = 0.0;
  // Terms e^{λt} sin(ωt + φ) at the same angle (the paper's reference: sin ωt − e^{−at} sin ωt)
  // share its cosine and sine: the same values, computed once.
  bool have_angle = false;
  double angle = 0.0, cos_angle = 0.0, sin_angle = 0.0;
  for (const TimeTerm& term : terms_) {
    if (term.kind == TimeTerm::Kind::kExpSin) {
      const double a = term.omega * t + term.phase;
      if (!have_angle || a != angle) {
        angle = a;
        cos_angle = std::cos(a);
        sin_angle = std::sin(a);
        have_angle = true;
      }
      term.ExpSinDerivatives(t, order, cos_angle, sin_angle, buffer);
    } else {
      term.Evaluate(t, order, buffer);
    }
    for (int k = 0; k <= order; ++k) out[k] += buffer[k];
  }
}

double TimeSignal::Value(double t) const {
  double v = 0.0;
  for (const TimeTerm& term : terms_) v += term.Value(t);
  return v;
}

double StateTerm::Value(const double* x) const {
  switch (kind) {
    case Kind::kSin:
      return amplitude * std::sin(omega * x[state] + phase);
    case Kind::kCos:
      return amplitude * std::cos(omega * x[state] + phase);
    case Kind::kLinear:
      return amplitude * x[state];
  }
  return 0.0;
}

int Disturbance::MaxStateIndex() const {
  int m = -1;
  for (const StateTerm& term : state_terms_) m = std::max(m, term.state);
  return m;
}

}  // namespace bstune

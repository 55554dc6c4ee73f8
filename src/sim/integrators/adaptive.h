// Internal: what the adaptive integrators share (closed_loop.h): the hand-over of an accepted
// step's samples to the record as one dense item, reading a sample off it, Hairer's first step
// and the bounds on the steps.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>

namespace bstune::sim_internal {

// An accepted step's samples as an adaptive integrator hands them to its record (in line, or
// beside it), one item a step that has any: kDenseHeader values (t, h, the first sample, their
// count, whether the last is the run's end at θ = 1, the degree d), then the dense output's
// coefficients c₀ … c_d, m values each: x(t + θh) = c₀ + θ (c₁ + θ (… + θ c_d)).
constexpr size_t kDenseHeader = 6;
inline size_t DenseItemSize(size_t m, int degree) {
  return kDenseHeader + static_cast<size_t>(degree + 1) * m;
}

// Builds and hands over those items for a run of `num_samples` samples T apart to t_final, in
// `item` (DenseItemSize(m, degree) doubles).
struct StepHandOver {
  int num_samples;
  double T, t_final;
  size_t m;
  double* item;

  // The step from (t, x) of length h that ends at t_new, with the samples from *next: those
  // with kT ≤ t_new (to 1e-15 of it). c₀ = x; fill(i, c) writes state i's c₁ … c_d (c[j m + i]).
  // Advances *next; false where the run stops (`samples`' answer).
  template <class Fill, class SamplesFn>
  bool Hand(int* next, double t, double h, double t_new, const double* x, int degree,
            const Fill& fill, const SamplesFn& samples) const {
    int count = 0;
    while (*next + count < num_samples && (*next + count) * T <= t_new * (1.0 + 1e-15)) ++count;
    if (count == 0) return true;
    item[0] = t;
    item[1] = h;
    item[2] = *next;
    item[3] = count;
    item[4] = *next + count == num_samples && t_new == t_final ? 1.0 : 0.0;
    item[5] = degree;
    double* c = item + kDenseHeader;
    for (size_t i = 0; i < m; ++i) {
      c[i] = x[i];
      fill(i, c);
    }
    *next += count;
    return samples(item, DenseItemSize(m, degree));
  }
};

// Sample k's state off a dense item (StepHandOver), the controller period T, into out.
inline void DenseSample(const double* item, size_t m, int k, double T, double* out) {
  const double t = item[0], h = item[1];
  const int first = static_cast<int>(item[2]), count = static_cast<int>(item[3]);
  const int degree = static_cast<int>(item[5]);
  const bool at_end = item[4] != 0.0 && k == first + count - 1;
  const double theta = at_end ? 1.0 : std::clamp((k * T - t) / h, 0.0, 1.0);
  const double* c = item + kDenseHeader;
  for (size_t i = 0; i < m; ++i) {
    double v = c[static_cast<size_t>(degree) * m + i];
    for (int d = degree - 1; d >= 1; --d) v = c[static_cast<size_t>(d) * m + i] + theta * v;
    out[i] = c[i] + theta * v;
  }
}

// Hairer's first step (Solving ODEs I, II.4) for a method whose error estimate has order
// `order`, from x₀ and f₀ = f(0, x₀) with one more right-hand side (into f1).
template <class Rhs, class Norm>
double FirstStep(size_t m, const double* x, const double* f0, double t_final, int order,
                 const Rhs& rhs, const Norm& rms_scaled, double* stage, double* f1,
                 double* scratch) {
  const double d0 = rms_scaled(x, x, x);
  const double d1 = rms_scaled(f0, x, x);
  double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
  h0 = std::min(h0, t_final);
  for (size_t i = 0; i < m; ++i) stage[i] = x[i] + h0 * f0[i];
  rhs(h0, stage, f1);
  for (size_t i = 0; i < m; ++i) scratch[i] = (f1[i] - f0[i]) / h0;
  const double d2 = rms_scaled(scratch, x, x);
  const double h1 = std::max(d1, d2) <= 1e-15
                        ? std::max(1e-6, h0 * 1e-3)
                        : std::pow(0.01 / std::max(d1, d2), 1.0 / (order + 1));
  return std::min(100 * h0, h1);
}

// Why an adaptive integrator stops before its step attempt number `attempts` of step length h at
// t, or null. Its bounds: at most 100 attempts per controller period on average from the start up
// to sample `next` of a run of `num_samples` (the first 100 periods' 10 000 as a floor), so a
// tolerance that cannot be met stops the run where it starts to fail, not after the whole run's
// budget; and no step below 1e-12 s (1e-12 of t beyond 1 s). `over_budget` is the integrator's
// own reason for the first (it says what to take instead).
inline const char* AdaptiveStepRefusal(double attempts, int num_samples, int next, double h,
                                       double t, const char* over_budget) {
  if (attempts > 100.0 * std::min(num_samples, std::max(next, 100))) return over_budget;
  if (!(h >= 1e-12 * std::max(1.0, std::abs(t)))) {
    return "the adaptive step fell below 1e-12 s (1e-12 of t beyond 1 s): timing.rtol and atol "
           "cannot be met here";
  }
  return nullptr;
}

inline double IntegerPower(double x, int n) {
  double p = 1.0;
  for (int i = 0; i < n; ++i) p *= x;
  return p;
}

}  // namespace bstune::sim_internal

// The continuous mode's Dormand–Prince 5(4) pair (closed_loop.h).
#include <algorithm>
#include <cmath>

#include "adaptive.h"
#include "closed_loop.h"

namespace bstune::sim_internal {

namespace {

// The pair's tableau (Hairer, Nørsett & Wanner; SciPy's RK45).
constexpr double kC[7] = {0.0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1.0, 1.0};
constexpr double kA[7][6] = {
    {},
    {1.0 / 5},
    {3.0 / 40, 9.0 / 40},
    {44.0 / 45, -56.0 / 15, 32.0 / 9},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
    {35.0 / 384, 0.0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
// The 5th-order solution minus the embedded 4th-order one.
constexpr double kE[7] = {71.0 / 57600,      0.0,        -71.0 / 16695, 71.0 / 1920,
                          -17253.0 / 339200, 22.0 / 525, -1.0 / 40};
// Dense output: x(t0 + θh) = x0 + h Σ_i k_i Σ_j P[i][j] θ^(j+1).
constexpr double kP[7][4] = {
    {1.0, -8048581381.0 / 2820520608, 8663915743.0 / 2820520608, -12715105075.0 / 11282082432},
    {0.0, 0.0, 0.0, 0.0},
    {0.0, 131558114200.0 / 32700410799, -68118460800.0 / 10900136933, 87487479700.0 / 32700410799},
    {0.0, -1754552775.0 / 470086768, 14199869525.0 / 1410260304, -10690763975.0 / 1880347072},
    {0.0, 127303824393.0 / 49829197408, -318862633887.0 / 49829197408,
     701980252875.0 / 199316789632},
    {0.0, -282668133.0 / 205662961, 2019193451.0 / 616988883, -1453857185.0 / 822651844},
    {0.0, 40617522.0 / 29380423, -110615467.0 / 29380423, 69997945.0 / 29380423}};

}  // namespace

// The Dormand–Prince 5(4) pair with its free 4th-order dense output (Hairer, Nørsett & Wanner,
// Solving ODEs I, II.5 and II.6; the coefficients SciPy's RK45 uses), FSAL, the error of a step
// held to RMS(err_i / (atol + rtol max(|x_i|, |x_i,new|))) ≤ 1, the first step chosen as
// Hairer's, the next as 0.9 err^(−1/5) × h within [0.2, 10] × h. The record samples k T are read
// off the dense output; a step may span many of them. Bounded: at most 100 steps (accepted and
// rejected) per controller period on average, and a step no shorter than 1e-12 of the time.
void IntegrateDopri5(const ClosedLoop& loop, double rtol, double atol, double* x,
                     ContinuousScratch* scratch, RunResult* result) {
  const int M = loop.m;
  const double limit = loop.state_limit;
  const int num_samples = loop.num_samples;
  const auto& rhs = loop.rhs;
  const auto& record = loop.record;
  const auto& samples = loop.samples;
  const double T = loop.period_s;
  const double t_final = (num_samples - 1) * T;
  const size_t m = static_cast<size_t>(M);
  double* const buffer = scratch->dopri5.data();
  double* K[7];
  for (size_t i = 0; i < 7; ++i) K[i] = buffer + i * m;
  double* x_new = buffer + 7 * m;
  double* stage = buffer + 8 * m;
  double* work = buffer + 9 * m;
  const StepHandOver hand{num_samples, T, t_final, m, buffer + 10 * m};
  auto rms_scaled = [&](const double* v, const double* a, const double* b) {
    double sum = 0.0;
    for (size_t i = 0; i < m; ++i) {
      const double scale = atol + rtol * std::max(std::abs(a[i]), std::abs(b[i]));
      sum += (v[i] / scale) * (v[i] / scale);
    }
    return std::sqrt(sum / static_cast<double>(m));
  };
  auto diverged = [&](const char* why) {
    result->status = RunStatus::kDiverged;
    result->reason = why;
  };

  // Sample 0 gives f(0, x₀) (K[0]); then Hairer's first step.
  if (!record(0, x, K[0])) return;
  if (num_samples == 1) return;
  double h = FirstStep(m, x, K[0], t_final, 4, rhs, rms_scaled, stage, K[1], work);
  ++result->rhs_evaluations;
  double steps = 0.0;
  double t = 0.0;
  int next = 1;  // the next sample to record
  bool rejected = false;
  while (next < num_samples) {
    if (const char* why = AdaptiveStepRefusal(
            ++steps, num_samples, next, h, t,
            "the adaptive integrator needed more than 100 steps per controller period: loosen "
            "timing.rtol and atol, or take \"rk4\"")) {
      return diverged(why);
    }
    h = std::min(h, t_final - t);
    for (int st = 1; st < 7; ++st) {
      for (size_t i = 0; i < m; ++i) {
        double sum = 0.0;
        for (int j = 0; j < st; ++j) sum += kA[st][j] * K[j][i];
        (st == 6 ? x_new : stage)[i] = x[i] + h * sum;
      }
      rhs(t + kC[st] * h, st == 6 ? x_new : stage, K[st]);
      ++result->rhs_evaluations;
    }
    for (size_t i = 0; i < m; ++i) {
      double e = 0.0;
      for (int j = 0; j < 7; ++j) e += kE[j] * K[j][i];
      work[i] = h * e;
    }
    const double err = rms_scaled(work, x, x_new);
    if (!std::isfinite(err) || err > 1.0) {
      const double factor = std::isfinite(err) ? std::max(0.2, 0.9 * std::pow(err, -1.0 / 5)) : 0.2;
      h *= rejected ? std::min(factor, 0.5) : factor;
      rejected = true;
      continue;
    }
    // Accepted: the samples inside (t, t + h], off the dense output as a quartic in θ, then
    // advance.
    const double t_new = t + h;
    const auto quartic = [&](size_t i, double* c) {
      for (int d = 0; d < 4; ++d) {
        double sum = 0.0;
        for (int j = 0; j < 7; ++j) sum += K[j][i] * kP[j][d];
        c[static_cast<size_t>(d + 1) * m + i] = h * sum;
      }
    };
    if (!hand.Hand(&next, t, h, t_new, x, 4, quartic, samples)) return;
    for (size_t i = 0; i < m; ++i) x[i] = x_new[i];
    std::swap(K[0], K[6]);  // FSAL: f(t + h, x_new)
    t = t_new;
    if (!AllFiniteWithin(x, M, limit)) {
      return diverged("state not finite or beyond divergence.state_limit");
    }
    const double factor = err == 0.0 ? 10.0 : std::min(10.0, 0.9 * std::pow(err, -1.0 / 5));
    h *= rejected ? std::min(1.0, factor) : factor;
    rejected = false;
  }
}

}  // namespace bstune::sim_internal

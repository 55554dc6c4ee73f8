// The residual test (residual_test.h): correlations by direct sums, O(N · 25) per output and
// input.
#include "bstune/identify/residual_test.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <stdexcept>

namespace bstune {
namespace {

constexpr double kZ99 = 2.5758293035489004;  // the standard normal's 99.5 % quantile
// The standard normal's quantile at 1 − 0.005 / 51: one of 51 lags beyond this many standard
// deviations is a 1 % event (Bonferroni).
constexpr double kZ99Of51 = 3.7240160766083434;
static_assert(kResidualLags == 25, "kLjungBoxLimit and kZ99Of51 are for 25 lags");

// The samples minus their mean.
std::vector<double> Centred(const std::vector<double>& v) {
  double mean = 0.0;
  for (double x : v) mean += x;
  mean /= static_cast<double>(v.size());
  std::vector<double> c(v.size());
  for (size_t i = 0; i < v.size(); ++i) c[i] = v[i] - mean;
  return c;
}

// (1/N) Σ_t a(t + lag) b(t), over the samples where both exist (lag may be negative).
double Covariance(const std::vector<double>& a, const std::vector<double>& b, int lag) {
  const size_t n = a.size();
  const size_t shift = static_cast<size_t>(std::abs(lag));
  double s = 0.0;
  for (size_t t = 0; t + shift < n; ++t) s += lag >= 0 ? a[t + shift] * b[t] : a[t] * b[t + shift];
  return s / static_cast<double>(n);
}

// Lags as "1 to 3, 7".
std::string Ranges(const std::vector<int>& lags) {
  std::string out;
  for (size_t i = 0; i < lags.size();) {
    size_t j = i;
    while (j + 1 < lags.size() && lags[j + 1] == lags[j] + 1) ++j;
    out += (out.empty() ? "" : ", ") + std::to_string(lags[i]);
    if (j > i) out += " to " + std::to_string(lags[j]);
    i = j + 1;
  }
  return out;
}

// The fewest of n lags outside a 1 % bound that a 1 % binomial tail excludes: the smallest c
// with P(X ≥ c) ≤ 0.01 for X ~ Bin(n, 0.01).
int BinomialLimit(int n) {
  double p_k = std::pow(0.99, n);  // P(X = 0)
  double below = 0.0;              // P(X < c)
  for (int c = 0; c <= n; ++c) {
    if (1.0 - below <= 0.01) return c;
    below += p_k;
    p_k *= static_cast<double>(n - c) / static_cast<double>(c + 1) * (0.01 / 0.99);
  }
  return n + 1;
}

}  // namespace

const char* ResidualInputName(int input) {
  static const char* const kNames[] = {"delta", "psi_dot_des", "F_bs"};
  return input >= 0 && input < 3 ? kNames[input] : "?";
}

ResidualTest TestResiduals(const std::vector<double>& residual,
                           const std::array<const std::vector<double>*, 3>& inputs) {
  ResidualTest r;
  const size_t n = residual.size();
  r.samples = static_cast<int>(n);
  for (double x : residual) {
    if (!std::isfinite(x)) throw std::invalid_argument("residual test: a residual is not finite");
  }
  if (n < 4 * static_cast<size_t>(kResidualLags)) {
    r.verdict = "not tested (" + std::to_string(n) + " samples, fewer than " +
                std::to_string(4 * kResidualLags) + ")";
    return r;
  }
  r.tested = true;
  const std::vector<double> e = Centred(residual);
  const double r0 = Covariance(e, e, 0);
  const double N = static_cast<double>(n);
  r.auto_bound = kZ99 / std::sqrt(N);
  r.autocorrelation.assign(kResidualLags + 1, 0.0);
  r.autocorrelation[0] = r0 > 0.0 ? 1.0 : 0.0;
  for (int k = 1; k <= kResidualLags && r0 > 0.0; ++k) {
    const double rk = Covariance(e, e, k) / r0;
    r.autocorrelation[static_cast<size_t>(k)] = rk;
    r.ljung_box_q += rk * rk / (N - k);
    if (std::abs(rk) > r.auto_bound) r.auto_outside.push_back(k);
  }
  r.ljung_box_q *= N * (N + 2.0);
  const bool auto_white = r.ljung_box_q <= kLjungBoxLimit;
  std::string verdict = auto_white ? "" : "correlated at lags " + Ranges(r.auto_outside);
  if (!auto_white && r.auto_outside.empty()) verdict = "correlated (Ljung-Box)";
  bool cross_white = true;
  const int limit = BinomialLimit(2 * kResidualLags + 1);
  for (int i = 0; i < 3; ++i) {
    const std::vector<double>* in = inputs[static_cast<size_t>(i)];
    if (in == nullptr || in->size() != n || r0 <= 0.0) continue;
    const std::vector<double> u = Centred(*in);
    const double u0 = Covariance(u, u, 0);
    if (!(u0 > 0.0) || !std::isfinite(u0)) continue;  // constant: nothing to correlate with
    // The bound's variance: Σ_k ρ_e(k) ρ_u(k) over |k| ≤ 25 (both autocorrelations are even).
    double p = 1.0;
    for (int k = 1; k <= kResidualLags; ++k) {
      p += 2.0 * r.autocorrelation[static_cast<size_t>(k)] * (Covariance(u, u, k) / u0);
    }
    const double bound = kZ99 * std::sqrt(std::max(p, 1.0) / N);
    r.cross_bound[static_cast<size_t>(i)] = bound;
    std::vector<double>& c = r.cross[static_cast<size_t>(i)];
    std::vector<int>& outside = r.cross_outside[static_cast<size_t>(i)];
    const double scale = 1.0 / std::sqrt(r0 * u0);
    for (int tau = -kResidualLags; tau <= kResidualLags; ++tau) {
      c.push_back(Covariance(e, u, tau) * scale);
      if (std::abs(c.back()) > bound) outside.push_back(tau);
    }
    // Correlated: more lags beyond the 99 % bound than chance gives 51 lags at 1 % (a broad
    // correlation), or one lag beyond the bound that chance reaches at 1 % over all 51 (a sharp
    // one, such as a delay).
    double largest = 0.0;
    for (double x : c) largest = std::max(largest, std::abs(x));
    r.cross_correlated[static_cast<size_t>(i)] =
        static_cast<int>(outside.size()) >= limit || largest > bound / kZ99 * kZ99Of51;
    if (r.cross_correlated[static_cast<size_t>(i)]) {
      cross_white = false;
      verdict += (verdict.empty() ? "correlated" : ";") + std::string(" with ") +
                 ResidualInputName(i) + " at lags " + Ranges(outside);
    }
  }
  r.white = auto_white && cross_white;
  r.verdict = r.white ? "white" : verdict;
  return r;
}

}  // namespace bstune

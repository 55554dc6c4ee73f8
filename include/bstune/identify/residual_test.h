// The residual test of an identified model, as MATLAB's `resid`: the residuals' normalised
// autocorrelation and their cross-correlation with each input, with 99 % bounds, and a verdict.
#pragma once

#include <array>
#include <string>
#include <vector>

namespace bstune {

/// Lags of the test (MATLAB resid's default), in samples of the log.
inline constexpr int kResidualLags = 25;
/// The Ljung–Box statistic's 1 % critical value at kResidualLags: χ²(25)'s 99 % quantile.
inline constexpr double kLjungBoxLimit = 44.314;

/// One output's residual test. The residual is the measured output minus the model's
/// pure simulation from its least-squares initial state (an output-error model's prediction
/// error), with its mean removed.
struct ResidualTest {
  /// Samples tested; fewer than 4 kResidualLags: no test (`tested` false, `verdict` says so).
  int samples = 0;
  bool tested = false;
  /// r_ee(k) / r_ee(0) for k = 0 … kResidualLags.
  std::vector<double> autocorrelation;
  /// 99 % bound on the autocorrelation of white residuals: 2.576 / √N.
  double auto_bound = 0.0;
  /// Ljung–Box Q = N (N + 2) Σ_{k=1}^{25} r_k² / (N − k) and its 1 % critical value of χ²(25),
  /// 44.31. Above it, the residuals are not white.
  double ljung_box_q = 0.0;
  std::vector<int> auto_outside;  ///< lags 1 … 25 outside ±auto_bound
  /// Per input (kNumLogInputs: δ, ψ̇_des, F_bs): r_eu(τ) / √(r_ee(0) r_uu(0)) for
  /// τ = −25 … 25 (u leading e for τ > 0), empty where the input is constant.
  std::array<std::vector<double>, 3> cross;
  /// 99 % bound on each cross-correlation of residuals independent of the input, with their
  /// autocorrelations taken into account (MATLAB resid's): 2.576 √(Σ_k ρ_e(k) ρ_u(k) / N) over
  /// |k| ≤ 25.
  std::array<double, 3> cross_bound{};
  std::array<std::vector<int>, 3> cross_outside;  ///< lags τ outside ±cross_bound
  /// More lags outside than a 1 % binomial tail allows for 51 lags at 1 % each (4 or more), or
  /// one lag beyond 3.72 / 2.576 times the bound (a 1 % event over 51 lags: Bonferroni).
  std::array<bool, 3> cross_correlated{};
  bool white = false;  ///< Ljung–Box within its bound and no input correlated
  /// "white", or "correlated at lags 1 to 3, 7; with delta at lags -2 to 4".
  std::string verdict;
};

/// The test of `residual` (one output over a log) against the log's inputs (δ, ψ̇_des, F_bs, in
/// that order, each as long as the residual). Non-finite samples are refused: the caller passes
/// a finite simulation.
ResidualTest TestResiduals(const std::vector<double>& residual,
                           const std::array<const std::vector<double>*, 3>& inputs);

/// The names of the inputs in a verdict: "delta", "psi_dot_des", "F_bs".
const char* ResidualInputName(int input);

}  // namespace bstune

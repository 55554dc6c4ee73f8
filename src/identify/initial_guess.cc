#include <Eigen/Dense>
#include <cmath>

#include "shooting.h"

namespace bstune::identify_internal {

namespace {

// Equation-error initial guess: ė₂, ė₄ by central differences regressed on states and inputs
// (and, with offsets, a constant per log) — linear least squares, no user guess.
void EquationErrorGuess(const std::vector<VehicleLog>& logs, bool delta_excited, bool psid_excited,
                        bool force_excited, bool estimate_offsets,
                        std::array<double, kNumCoefficients>* theta_free,
                        std::vector<std::array<double, 2>>* offsets) {
  std::vector<int> cols2 = {kA22, kA23, kA24}, cols4 = {kA42, kA43, kA44};
  if (delta_excited) cols2.push_back(kBd2), cols4.push_back(kBd4);
  if (psid_excited) cols2.push_back(kBw2), cols4.push_back(kBw4);
  if (force_excited) cols4.push_back(kBF4);
  const int n_off = estimate_offsets ? static_cast<int>(logs.size()) : 0;
  size_t total = 0;
  for (const VehicleLog& l : logs) total += l.size() - 2;
  Eigen::MatrixXd X2(total, cols2.size() + n_off), X4(total, cols4.size() + n_off);
  Eigen::VectorXd y2(total), y4(total);
  X2.setZero();
  X4.setZero();
  size_t row = 0;
  for (size_t li = 0; li < logs.size(); ++li) {
    const VehicleLog& l = logs[li];
    for (size_t k = 1; k + 1 < l.size(); ++k, ++row) {
      const double h = l.t[k + 1] - l.t[k - 1];
      y2(row) = (l.e[1][k + 1] - l.e[1][k - 1]) / h;
      y4(row) = (l.e[3][k + 1] - l.e[3][k - 1]) / h;
      auto value = [&](int coefficient) {
        switch (coefficient) {
          case kA22:
          case kA42:
            return l.e[1][k];
          case kA23:
          case kA43:
            return l.e[2][k];
          case kA24:
          case kA44:
            return l.e[3][k];
          case kBd2:
          case kBd4:
            return l.delta[k];
          case kBw2:
          case kBw4:
            return l.psi_dot_des[k];
          default:
            return l.F_bs[k];
        }
      };
      for (size_t c = 0; c < cols2.size(); ++c) X2(row, c) = value(cols2[c]);
      for (size_t c = 0; c < cols4.size(); ++c) X4(row, c) = value(cols4[c]);
      if (n_off) {
        X2(row, cols2.size() + li) = 1.0;
        X4(row, cols4.size() + li) = 1.0;
      }
    }
  }
  const Eigen::VectorXd b2 = X2.colPivHouseholderQr().solve(y2);
  const Eigen::VectorXd b4 = X4.colPivHouseholderQr().solve(y4);
  for (size_t c = 0; c < cols2.size(); ++c) (*theta_free)[cols2[c]] = b2(c);
  for (size_t c = 0; c < cols4.size(); ++c) (*theta_free)[cols4[c]] = b4(c);
  for (int li = 0; li < n_off; ++li) {
    (*offsets)[li] = {b2(cols2.size() + li), b4(cols4.size() + li)};
  }
}

}  // namespace

InitialGuess MakeInitialGuess(const std::vector<VehicleLog>& logs, const IdentifyOptions& opt,
                              const Excitation& ex, double vx, bool estimate_lag,
                              double* brake_lag) {
  const bool grey = opt.mode == IdentifyMode::kGreyBox;
  InitialGuess guess;
  std::array<double, kNumCoefficients>& theta_free = guess.theta_free;
  std::vector<std::array<double, 2>>& offsets = guess.offsets;
  offsets.assign(logs.size(), {0.0, 0.0});

  EquationErrorGuess(logs, ex.delta, ex.psid, ex.force, opt.estimate_offsets, &theta_free,
                     &offsets);
  // Prior values for what the data cannot identify (free mode).
  if (!grey) {
    std::array<double, 11> prior{};
    if (opt.vehicle) prior = LateralErrorCoefficients(*opt.vehicle, vx).Values();
    if (!ex.delta) theta_free[kBd2] = prior[kBd2], theta_free[kBd4] = prior[kBd4];
    if (!ex.psid) theta_free[kBw2] = prior[kBw2], theta_free[kBw4] = prior[kBw4];
    if (!ex.force) theta_free[kBF4] = prior[kBF4];
  }
  // With the vehicle known, free mode starts from the (better conditioned) grey-box estimate.
  if (!grey && opt.vehicle) {
    IdentifyOptions g = opt;
    g.mode = IdentifyMode::kGreyBox;
    g.input_noise_replicates = 0;
    IdentifiedModel start_model;
    IdentifySummary start_summary;
    Identify(g, logs, {}, &start_model, &start_summary);
    const std::array<double, 11> v = start_model.coefficients.Values();
    for (int i = 0; i < kNumCoefficients; ++i) {
      if (std::isfinite(v[i])) theta_free[i] = v[i];
    }
    for (size_t li = 0; li < logs.size() && li < start_model.fits.size(); ++li) {
      offsets[li] = start_model.fits[li].offsets;
    }
    if (estimate_lag && start_model.brake_lag_estimated) {
      *brake_lag = start_model.inputs.brake_lag_s;
    }
  }
  if (grey) {
    const VehicleParams& v = *opt.vehicle;
    double Cf = v.m * theta_free[kBd2];
    double Cr = v.m * theta_free[kA23] - Cf;
    double Iz = ex.force ? v.tw / (2.0 * theta_free[kBF4]) : Cf * v.lf / theta_free[kBd4];
    if (!(Cf > 0 && Cf < 1e7)) Cf = 80.0 * v.m;
    if (!(Cr > 0 && Cr < 1e7)) Cr = 80.0 * v.m;
    if (!(Iz > 0 && Iz < 1e6)) Iz = v.m * v.lf * v.lr;
    guess.theta_grey = {Cf, Cr, Iz};
  }

  return guess;
}

}  // namespace bstune::identify_internal

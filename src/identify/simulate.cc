// Identification's public helpers: options, summary, the pure simulation and its fit.
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "bstune/identify/identify.h"
#include "bstune/sim/parallel.h"
#include "excitation.h"
#include "prepared.h"

namespace bstune {

using identify_internal::Prepare;
using identify_internal::Prepared;
using identify_internal::SimulatePrepared;
using identify_internal::StdOf;

bool IdentifyOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (mode == IdentifyMode::kGreyBox && !vehicle) {
    return fail("--vehicle: grey-box mode needs the vehicle's m, lf, lr, tw");
  }
  if (!(segment_s > 0.0 && segment_s <= 3600.0)) return fail("--segment-s: must be in (0, 3600]");
  if (!(cluster_s > 0.0 && cluster_s <= 1e6)) return fail("--cluster-s: must be in (0, 1e6]");
  if (!(continuity_weight > 0.0)) return fail("continuity_weight: must be > 0");
  if (huber && !(huber_scale > 0.0)) return fail("huber_scale: must be > 0");
  if (max_iterations < 1 || max_iterations > 10000) {
    return fail("max_iterations: must be in [1, 10000]");
  }
  if (input_noise_replicates < 0 || input_noise_replicates > kMaxInputNoiseReplicates) {
    return fail("--input-noise-replicates: must be in [0, " +
                std::to_string(kMaxInputNoiseReplicates) + "]");
  }
  if (!(ahead_horizon_s > 0.0 && ahead_horizon_s <= 3600.0)) {
    return fail("ahead_horizon_s: must be in (0, 3600]");
  }
  if (!(max_lateral_acceleration > 0.0)) {
    return fail("--max-lateral-acceleration: must be > 0 m/s^2");
  }
  if (!(steering_ratio == 0.0 || (steering_ratio >= 1.0 && steering_ratio <= 100.0))) {
    return fail("--steering-ratio: must be in [1, 100] (0: the vehicle's)");
  }
  if (num_threads < 0 || num_threads > kMaxThreads) {
    return fail("--threads: must be in [0 (all cores), " + std::to_string(kMaxThreads) + "]");
  }
  return true;
}

const char* ToString(IdentifySummary::Termination termination) {
  switch (termination) {
    case IdentifySummary::Termination::kNotRun:
      return "not run";
    case IdentifySummary::Termination::kConverged:
      return "converged";
    case IdentifySummary::Termination::kNotConverged:
      return "not converged";
    case IdentifySummary::Termination::kFailed:
      return "failed";
    case IdentifySummary::Termination::kNothingIdentifiable:
      return "nothing identifiable";
  }
  return "?";
}

std::string IdentifySummary::BriefReport() const {
  return std::string(ToString(termination)) + ", " + std::to_string(residuals) + " residuals, " +
         std::to_string(parameters) + " parameters, " + std::to_string(warnings.size()) +
         " warning(s), " + std::to_string(total_time_in_seconds) + " s; " + ceres_report;
}

double FitPercent(const std::vector<double>& measured, const std::vector<double>& simulated) {
  const size_t n = std::min(measured.size(), simulated.size());
  if (n == 0) return kNaN;
  double mean = 0;
  for (size_t k = 0; k < n; ++k) mean += measured[k];
  mean /= n;
  double err = 0, var = 0;
  for (size_t k = 0; k < n; ++k) {
    err += (measured[k] - simulated[k]) * (measured[k] - simulated[k]);
    var += (measured[k] - mean) * (measured[k] - mean);
  }
  if (var <= 0) return kNaN;
  return 100.0 * (1.0 - std::sqrt(err / var));
}

std::array<double, 4> AheadFitPercent(const LateralCoefficients& c, const VehicleLog& log,
                                      std::array<double, 2> offsets, const ModelInputs& in,
                                      double horizon_s, size_t stride) {
  std::array<double, 4> fit;
  fit.fill(kNaN);
  if (log.size() < 3 || !(horizon_s > 0.0) || stride == 0) return fit;
  // The log prepared once, as the whole-log simulation sees its inputs (ψ̇_des as the model
  // takes it, the brake force through its lag from the log's start).
  const Prepared prepared = Prepare(log, in);
  std::array<std::vector<double>, 4> measured, predicted;
  size_t b = 0;
  for (size_t a = 0; a + 1 < log.size(); a += stride) {
    b = std::max(b, a + 1);
    while (b + 1 < log.size() && log.t[b] - log.t[a] < horizon_s) ++b;
    if (log.t[b] - log.t[a] < horizon_s * (1.0 - 1e-9)) break;  // the log ends first
    const std::array<double, 4> x0 = {log.e[0][a], log.e[1][a], log.e[2][a], log.e[3][a]};
    const std::array<double, 4> x =
        SimulatePreparedRange(prepared, c, offsets, x0, in.follow_speed, a, b, nullptr);
    for (size_t i = 0; i < 4; ++i) {
      measured[i].push_back(log.e[i][b]);
      predicted[i].push_back(x[i]);
    }
  }
  for (size_t i = 0; i < 4; ++i) fit[i] = FitPercent(measured[i], predicted[i]);
  return fit;
}

std::array<std::vector<double>, 4> SimulateLateralModel(const LateralCoefficients& lc,
                                                        const VehicleLog& log,
                                                        std::array<double, 2> offsets,
                                                        const std::array<double, 4>& x0,
                                                        const ModelInputs& in) {
  return SimulatePrepared(Prepare(log, in), lc, offsets, x0, in.follow_speed);
}

InitialFit FitInitialState(const LateralCoefficients& c, const VehicleLog& log,
                           std::array<double, 2> offsets, const ModelInputs& in, bool fit_offsets) {
  // The simulation is affine in x0 and the offsets: y = y(0) + Σ_j p_j (y(unit_j) − y(0)).
  // Least squares with each output scaled by its spread (the NRMSE denominators), so every
  // output counts alike.
  const int n = fit_offsets ? 6 : 4;
  const std::array<double, 4> zero = {0.0, 0.0, 0.0, 0.0};
  const std::array<double, 2> base_offsets =
      fit_offsets ? std::array<double, 2>{0.0, 0.0} : offsets;
  const Prepared prepared = Prepare(log, in);  // once for the 1 + n simulations
  const auto base = SimulatePrepared(prepared, c, base_offsets, zero, in.follow_speed);
  std::vector<std::array<std::vector<double>, 4>> unit(static_cast<size_t>(n));
  for (int j = 0; j < n; ++j) {
    std::array<double, 4> e = zero;
    std::array<double, 2> o = base_offsets;
    if (j < 4) {
      e[j] = 1.0;
    } else {
      o[j - 4] += 1.0;
    }
    unit[j] = SimulatePrepared(prepared, c, o, e, in.follow_speed);
  }
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(n), phi(n);
  for (int i = 0; i < 4; ++i) {
    const double spread = StdOf({&log.e[i]});
    if (!(spread > 0.0)) continue;
    const double w = 1.0 / (spread * spread);
    for (size_t k = 0; k < log.size(); ++k) {
      for (int j = 0; j < n; ++j) phi(j) = unit[j][i][k] - base[i][k];
      A.selfadjointView<Eigen::Lower>().rankUpdate(phi, w);
      b += w * phi * (log.e[i][k] - base[i][k]);
    }
  }
  A = A.selfadjointView<Eigen::Lower>();
  const Eigen::VectorXd p = A.completeOrthogonalDecomposition().solve(b);
  InitialFit out;
  out.x0 = {log.e[0][0], log.e[1][0], log.e[2][0], log.e[3][0]};
  out.offsets = offsets;
  if (p.allFinite()) {
    for (int j = 0; j < 4; ++j) out.x0[j] = p(j);
    if (fit_offsets) out.offsets = {p(4), p(5)};
  }
  return out;
}

}  // namespace bstune

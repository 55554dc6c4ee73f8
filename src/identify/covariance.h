// Internal: θ's covariance at the solution (stage 4 of identification), and the input-noise
// replicates that add the errors-in-variables share to it (stage 5).
#pragma once

#include <ceres/ceres.h>

#include <string>
#include <vector>

#include "shooting.h"

namespace bstune::identify_internal {

/// θ's covariance (the coefficients and, when estimated, the brake lag): P × P, row-major, NaN
/// where a coefficient is not identifiable.
struct Covariances {
  int P = 0;
  std::vector<double> stated;  ///< cluster-robust (and the replicates' share), never below white
  std::vector<double> white;  ///< s² (JᵀJ)⁻¹ with the segment states and offsets marginalised
};

/// Stage 4. White: s²·(JᵀJ)⁻¹ restricted to θ (Schur complement of the segment states and
/// offsets, rank-revealing; or ceres::Covariance with IdentifyOptions::ceres_covariance).
/// Robust: the cluster sandwich in jackknife (CR3) form over clusters of consecutive segments.
/// Sets the model's white std and uncertainty description, and the summary's warnings.
Covariances ComputeCovariances(Shooting* shooting, ceres::Problem* problem,
                               const std::vector<ceres::ResidualBlockId>& ids,
                               const std::vector<const Segment*>& order, double final_cost,
                               int residuals, int parameters, IdentifiedModel* model,
                               IdentifySummary* summary);

/// Stage 5 (errors in variables): when δ's (or an excited ψ̇_des's) sample-to-sample noise is
/// above 1 % of its spread, the final problem is solved again from the solution on inputs with a
/// second synthetic realisation of that noise (IdentifyOptions::input_noise_replicates times,
/// two Gauss–Newton steps each); the replicates' covariance and their mean shift squared join
/// `covariances->stated`. The solution and the logs' preparation are restored afterwards.
void AddInputNoiseReplicates(Shooting* shooting, ceres::Problem* problem,
                             const ceres::Solver::Options& options, const Excitation& excitation,
                             IdentifiedModel* model, Covariances* covariances);

/// Stage 6: the estimate's coefficients and their std at the logs' mean speed (grey-box: from C_f,
/// C_r, I_z by automatic differentiation, never below the white std), what is poorly identified,
/// the brake lag's std, the adequacy of the model (residual_to_noise against each output's own
/// sample-to-sample noise), Assumption 2's verdict from a24 ± std, and the fit % of every log.
void Assess(Shooting* shooting, const Covariances& covariances,
            const std::vector<VehicleLog>& validation, IdentifiedModel* model,
            IdentifySummary* summary);

}  // namespace bstune::identify_internal

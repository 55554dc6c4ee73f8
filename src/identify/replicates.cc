#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "bstune/sim/rng.h"
#include "covariance.h"

namespace bstune::identify_internal {

void AddInputNoiseReplicates(Shooting* s, ceres::Problem* problem, const ceres::Solver::Options& so,
                             const Excitation& ex, IdentifiedModel* model, Covariances* cov) {
  const IdentifyOptions& opt = *s->options;
  const std::vector<VehicleLog>& logs = *s->logs;
  const int P = s->P(), Pc = s->Pc;
  const double* theta = s->theta();
  // Input noise (errors in variables). The covariance above holds for noise on the outputs; noise
  // on a logged input enters the model itself, and its realisation moves the estimate more than
  // the residuals show (on one truth-vehicle drive the sensors' noise moves C_f by 1.3 % std
  // over realisations, against 0.8 % from the residuals alone). So, when δ's sample-to-sample noise
  // is above 1 % of its spread, the final problem is solved again with a second, synthetic
  // realisation of that noise added to δ (as in SIMEX): the replicates' covariance, plus their mean
  // shift squared (the bias of one more unit of noise), is added to the stated covariance. The same
  // for an excited ψ̇_des (camera noise on a curving road; added once per camera frame, as
  // logged). 16 replicates by default: the replicates' covariance is itself an estimate, with
  // K − 1 degrees of freedom, and with 4 the stated std was too small on average (Monte Carlo
  // over 24 realisations of every sensor's noise on one drive: mean squared z-score 1.6; 1.1
  // with 16).
  if (opt.input_noise_replicates >= 2 && (ex.delta || ex.psid)) {
    std::vector<double> delta_noise(logs.size(), 0.0), psid_noise(logs.size(), 0.0);
    double worst = 0.0;
    for (size_t li = 0; li < logs.size(); ++li) {
      if (ex.delta) {
        const double spread = StdOf({&logs[li].delta});
        delta_noise[li] = DistinctNoiseStd({&logs[li].delta});
        if (spread > 0.0) worst = std::max(worst, delta_noise[li] / spread);
      }
      if (ex.psid) {
        const double spread = StdOf({&logs[li].psi_dot_des});
        psid_noise[li] = DistinctNoiseStd({&logs[li].psi_dot_des});
        if (spread > 0.0) worst = std::max(worst, psid_noise[li] / spread);
      }
    }
    if (worst > 0.01) {
      // Each replicate re-solves the final problem (same segments, weights and structure) on the
      // noisy inputs, from the main solution: the segments read the logs through `prepared`.
      const Solution estimate = s->Save();
      const int K = opt.input_noise_replicates;
      // A replicate starts at the main solution, a small perturbation away from its own: a few
      // (nearly) Gauss–Newton steps reach it (measured: two steps agree with the converged
      // replicate to 1e-3 of the replicates' spread; the trust region at its default radius
      // took 5–16 steps).
      ceres::Solver::Options replicate_options = so;
      replicate_options.max_num_iterations = 2;
      replicate_options.initial_trust_region_radius = 1e12;
      std::vector<Eigen::VectorXd> reps;
      std::vector<VehicleLog> noisy = logs;  // each replicate rewrites only δ and ψ̇_des
      for (int r = 0; r < K; ++r) {
        Rng rng(0x51e7ULL + static_cast<uint64_t>(r));
        for (size_t li = 0; li < noisy.size(); ++li) {
          if (delta_noise[li] > 0.0) {
            const std::vector<double>& logged = logs[li].delta;
            for (size_t k = 0; k < logged.size(); ++k) {
              noisy[li].delta[k] = logged[k] + delta_noise[li] * rng.Normal();
            }
          }
          if (psid_noise[li] > 0.0) {
            const std::vector<double>& logged = logs[li].psi_dot_des;
            double n = 0.0;
            for (size_t k = 0; k < logged.size(); ++k) {
              if (k == 0 || logged[k] != logged[k - 1]) n = psid_noise[li] * rng.Normal();
              noisy[li].psi_dot_des[k] = logged[k] + n;
            }
          }
        }
        for (size_t li = 0; li < noisy.size(); ++li) {
          s->prepared[li] = Prepare(noisy[li], model->inputs);
        }
        s->Restore(estimate);
        ceres::Solver::Summary replicate;
        ceres::Solve(replicate_options, problem, &replicate);
        if (!replicate.IsSolutionUsable()) continue;
        Eigen::VectorXd v(P);
        for (int i = 0; i < Pc; ++i) v(i) = theta[i];
        if (P > Pc) v(Pc) = s->lag;
        if (v.allFinite()) reps.push_back(v);
      }
      s->Prepare(logs, model->inputs);
      s->Restore(estimate);
      if (s->estimate_lag) s->lag_forces->Update();
      if (reps.size() >= 2) {
        Eigen::VectorXd mean = Eigen::VectorXd::Zero(P), hat(P);
        for (int i = 0; i < Pc; ++i) hat(i) = theta[i];
        if (P > Pc) hat(Pc) = estimate.lag;
        for (const auto& v : reps) mean += v / static_cast<double>(reps.size());
        Eigen::MatrixXd add = (mean - hat) * (mean - hat).transpose();
        for (const auto& v : reps) {
          add += (v - mean) * (v - mean).transpose() / static_cast<double>(reps.size() - 1);
        }
        for (int a = 0; a < P; ++a) {
          for (int b = 0; b < P; ++b) {
            double& c = cov->stated[a * P + b];
            if (std::isfinite(c)) c += add(a, b);
          }
        }
        model->input_noise_replicates = static_cast<int>(reps.size());
        model->delta_noise_std = *std::max_element(delta_noise.begin(), delta_noise.end());
        model->psid_noise_std = *std::max_element(psid_noise.begin(), psid_noise.end());
      }
    }
  }
}

}  // namespace bstune::identify_internal

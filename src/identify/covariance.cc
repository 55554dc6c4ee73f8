#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <cmath>

#include <cstdio>
#include <limits>
#include "bstune/format.h"

#include "covariance.h"

namespace bstune::identify_internal {

namespace {

// Covariance of θ (in its tangent coordinates) with the segment initial states and offsets
// (`locals`) marginalised: the Schur complement S = H_θθ − H_θL H_LL⁻¹ H_Lθ of H = JᵀJ, whose
// inverse is the θ block of H⁻¹. H_LL is block-banded (each segment's start couples to its
// neighbour's, the offsets to their log) and is factored sparsely. Rank-revealing: S is
// eigen-decomposed after scaling to a unit diagonal; directions with an eigenvalue below 1e-10
// of the largest are the null space, and the coordinates that take part in them are marked.
struct ThetaCovariance {
  bool ok = false;
  std::string message;
  bool rank_deficient = false;
  bool robust_available = false;
  int clusters = 0;
  Eigen::MatrixXd white, stated;  // stated: the cluster-robust one, never below white
  std::vector<bool> null;
};

ThetaCovariance ComputeThetaCovariance(ceres::Problem* problem, const std::vector<double*>& thetas,
                                       int Pt, const std::vector<double*>& locals,
                                       const std::vector<ceres::ResidualBlockId>& blocks,
                                       const std::vector<int>& block_cluster, int num_clusters,
                                       double s2, int threads) {
  ThetaCovariance out;
  out.null.assign(static_cast<size_t>(Pt), false);
  ceres::Problem::EvaluateOptions eo;
  eo.parameter_blocks = thetas;
  eo.parameter_blocks.insert(eo.parameter_blocks.end(), locals.begin(), locals.end());
  eo.residual_blocks = blocks;
  eo.num_threads = threads;
  double cost = 0.0;
  std::vector<double> res;
  ceres::CRSMatrix J;
  if (!problem->Evaluate(eo, &cost, &res, nullptr, &J)) {
    out.message = "the Jacobian could not be evaluated";
    return out;
  }
  const int nL = J.num_cols - Pt;
  Eigen::MatrixXd Htt = Eigen::MatrixXd::Zero(Pt, Pt), HLt = Eigen::MatrixXd::Zero(nL, Pt);
  std::vector<Eigen::Triplet<double>> triplets;
  const int G = std::max(1, num_clusters);
  std::vector<bool> used(static_cast<size_t>(G), false);
  int row = 0;
  std::vector<int> cols;
  for (size_t b = 0; b < blocks.size(); ++b) {
    const int nr = problem->GetCostFunctionForResidualBlock(blocks[b])->num_residuals();
    cols.clear();
    for (int r = row; r < row + nr; ++r) {
      for (int k = J.rows[r]; k < J.rows[r + 1]; ++k) cols.push_back(J.cols[k]);
    }
    std::sort(cols.begin(), cols.end());
    cols.erase(std::unique(cols.begin(), cols.end()), cols.end());
    const int nc = static_cast<int>(cols.size());
    Eigen::MatrixXd Jb = Eigen::MatrixXd::Zero(nr, nc);
    for (int r = 0; r < nr; ++r) {
      for (int k = J.rows[row + r]; k < J.rows[row + r + 1]; ++k) {
        const int slot =
            static_cast<int>(std::lower_bound(cols.begin(), cols.end(), J.cols[k]) - cols.begin());
        Jb(r, slot) = J.values[k];
      }
    }
    const Eigen::MatrixXd Hb = Jb.transpose() * Jb;
    used[static_cast<size_t>(std::clamp(block_cluster[b], 0, G - 1))] = true;
    for (int a = 0; a < nc; ++a) {
      const int ca = cols[a];
      for (int d = 0; d < nc; ++d) {
        const int cd = cols[d];
        if (ca < Pt && cd < Pt) {
          Htt(ca, cd) += Hb(a, d);
        } else if (ca >= Pt && cd < Pt) {
          HLt(ca - Pt, cd) += Hb(a, d);
        } else if (ca >= Pt && cd >= Pt) {
          triplets.emplace_back(ca - Pt, cd - Pt, Hb(a, d));
        }
      }
    }
    row += nr;
  }
  Eigen::MatrixXd K(nL, Pt);
  if (nL > 0) {
    Eigen::SparseMatrix<double> HLL(nL, nL);
    HLL.setFromTriplets(triplets.begin(), triplets.end());
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(HLL);
    if (ldlt.info() != Eigen::Success) {
      out.message = "the segment states are not determined by the data";
      return out;
    }
    K = ldlt.solve(HLt);
    if (ldlt.info() != Eigen::Success || !K.allFinite()) {
      out.message = "the segment states are not determined by the data";
      return out;
    }
  }
  Eigen::MatrixXd S = Htt - HLt.transpose() * K;
  S = 0.5 * (S + S.transpose());
  Eigen::VectorXd scale(Pt);
  for (int i = 0; i < Pt; ++i) scale(i) = S(i, i) > 0.0 ? 1.0 / std::sqrt(S(i, i)) : 0.0;
  const Eigen::MatrixXd Sn = scale.asDiagonal() * S * scale.asDiagonal();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(Sn);
  const Eigen::VectorXd& lambda = eig.eigenvalues();
  const double tol = 1e-10 * std::max(lambda.maxCoeff(), 1e-300);
  Eigen::VectorXd inv = Eigen::VectorXd::Zero(Pt);
  for (int i = 0; i < Pt; ++i) {
    if (scale(i) == 0.0) out.null[i] = true;
  }
  for (int k = 0; k < Pt; ++k) {
    if (lambda(k) > tol) {
      inv(k) = 1.0 / lambda(k);
      continue;
    }
    out.rank_deficient = true;
    for (int i = 0; i < Pt; ++i) {
      if (std::abs(eig.eigenvectors()(i, k)) > 0.05) out.null[i] = true;
    }
  }
  for (int i = 0; i < Pt; ++i) out.rank_deficient = out.rank_deficient || out.null[i];
  const Eigen::MatrixXd Sinv = scale.asDiagonal() * eig.eigenvectors() * inv.asDiagonal() *
                               eig.eigenvectors().transpose() * scale.asDiagonal();
  out.white = s2 * Sinv;
  // Per block, θ's Jacobian with the locals eliminated, X̃_b = J_bθ − J_bL K: then
  // S = Σ_c S_c with S_c = Σ_{b∈c} X̃_bᵀX̃_b, and the cluster scores are h_c = Σ_{b∈c} X̃_bᵀ r_b.
  std::vector<Eigen::MatrixXd> S_c(static_cast<size_t>(G), Eigen::MatrixXd::Zero(Pt, Pt));
  std::vector<Eigen::VectorXd> h_c(static_cast<size_t>(G), Eigen::VectorXd::Zero(Pt));
  row = 0;
  for (size_t b = 0; b < blocks.size(); ++b) {
    const int nr = problem->GetCostFunctionForResidualBlock(blocks[b])->num_residuals();
    Eigen::MatrixXd X = Eigen::MatrixXd::Zero(nr, Pt);
    for (int r = 0; r < nr; ++r) {
      for (int k = J.rows[row + r]; k < J.rows[row + r + 1]; ++k) {
        const int col = J.cols[k];
        if (col < Pt) {
          X(r, col) += J.values[k];
        } else {
          X.row(r) -= J.values[k] * K.row(col - Pt);
        }
      }
    }
    const int c = std::clamp(block_cluster[b], 0, G - 1);
    S_c[c] += X.transpose() * X;
    h_c[c] += X.transpose() * Eigen::Map<const Eigen::VectorXd>(res.data() + row, nr);
    row += nr;
  }
  // Cluster-robust covariance, jackknife form (CR3): Σ_c (S − S_c)⁻¹ h_c h_cᵀ (S − S_c)⁻¹ ·
  // (G − 1)/G, the linearised leave-one-cluster-out spread of θ. It corrects the downward bias
  // of the plain sandwich with few clusters; a cluster that alone informs a direction (S − S_c
  // singular there) counts with S⁻¹.
  auto pseudo_inverse = [&](const Eigen::MatrixXd& M, bool* singular) {
    const Eigen::MatrixXd Mn = scale.asDiagonal() * M * scale.asDiagonal();
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> e(0.5 * (Mn + Mn.transpose()));
    Eigen::VectorXd d = Eigen::VectorXd::Zero(Pt);
    *singular = false;
    for (int k = 0; k < Pt; ++k) {
      if (e.eigenvalues()(k) > 1e-8 * std::max(lambda.maxCoeff(), 1e-300)) {
        d(k) = 1.0 / e.eigenvalues()(k);
      } else if (inv(k) != 0.0) {
        // Both spectra are sorted ascending: S − S_c has more small eigenvalues than S, i.e.
        // leaving cluster c out loses a direction only that cluster informs.
        *singular = true;
      }
    }
    return Eigen::MatrixXd(scale.asDiagonal() * e.eigenvectors() * d.asDiagonal() *
                           e.eigenvectors().transpose() * scale.asDiagonal());
  };
  Eigen::MatrixXd B = Eigen::MatrixXd::Zero(Pt, Pt);
  int clusters = 0;
  for (int c = 0; c < G; ++c) {
    if (!used[static_cast<size_t>(c)]) continue;
    ++clusters;
    bool singular = false;
    const Eigen::MatrixXd Minv = pseudo_inverse(S - S_c[c], &singular);
    const Eigen::VectorXd d =
        singular ? Eigen::VectorXd(Sinv * h_c[c]) : Eigen::VectorXd(Minv * h_c[c]);
    B += d * d.transpose();
  }
  out.clusters = clusters;
  out.robust_available = clusters >= 4;
  out.stated = out.white;
  if (out.robust_available) {
    const Eigen::MatrixXd robust = B * (static_cast<double>(clusters - 1) / clusters);
    // Never below the white covariance: scale each coordinate up where it would be (a
    // congruence with a diagonal, so the result stays positive semi-definite).
    Eigen::VectorXd up = Eigen::VectorXd::Ones(Pt);
    for (int i = 0; i < Pt; ++i) {
      if (robust(i, i) > 0.0 && out.white(i, i) > robust(i, i)) {
        up(i) = std::sqrt(out.white(i, i) / robust(i, i));
      } else if (!(robust(i, i) > 0.0)) {
        up(i) = 0.0;
      }
    }
    out.stated = up.asDiagonal() * robust * up.asDiagonal();
    for (int i = 0; i < Pt; ++i) {
      if (up(i) == 0.0) {
        out.stated.row(i) = out.white.row(i);
        out.stated.col(i) = out.white.col(i);
      }
    }
  }
  out.ok = true;
  return out;
}

}  // namespace

Covariances ComputeCovariances(Shooting* s, ceres::Problem* problem,
                               const std::vector<ceres::ResidualBlockId>& ids,
                               const std::vector<const Segment*>& order, double final_cost,
                               int residuals, int parameters, IdentifiedModel* model,
                               IdentifySummary* summary) {
  const IdentifyOptions& opt = *s->options;
  // Covariance of θ. White: s²·(JᵀJ)⁻¹ restricted to θ, with s² the residual variance.
  // Robust: the cluster sandwich (JᵀJ)⁻¹ (Σ_c g_c g_cᵀ) (JᵀJ)⁻¹ over clusters of consecutive
  // segments (>= cluster_s), which holds for correlated residuals and model mismatch too. The
  // stated uncertainty is the robust one, never below the white one.
  const double dof = std::max(1, residuals - parameters);
  const double s2 = 2.0 * final_cost / dof;
  std::vector<int> tangent;  // θ index of each tangent coordinate
  for (int i = 0; i < s->Pc; ++i) {
    if (s->grey || !s->fixed[i]) tangent.push_back(i);
  }
  std::vector<double*> thetas = {s->theta()};
  if (s->estimate_lag) {
    tangent.push_back(s->Pc);  // the brake lag: θ[Pc] of the covariance
    thetas.push_back(&s->lag);
  }
  std::vector<double*> locals;
  for (size_t li = 0; li < s->logs->size(); ++li) {
    if (opt.estimate_offsets) locals.push_back(s->offsets[li].data());
    for (auto& x0 : s->x0s[li]) locals.push_back(x0.data());
  }
  std::vector<int> block_cluster;
  for (const Segment* seg : order) block_cluster.push_back(seg->cluster);
  const ThetaCovariance tc =
      ComputeThetaCovariance(problem, thetas, static_cast<int>(tangent.size()), locals, ids,
                             block_cluster, s->num_clusters, s2, opt.num_threads);
  const int P = s->P(), Pc = s->Pc;
  Covariances out;
  out.P = P;
  std::vector<double>& cov = out.stated;
  std::vector<double>& cov_white = out.white;
  cov.assign(static_cast<size_t>(P * P), kNaN);
  cov_white = cov;
  model->uncertainty_clusters = tc.clusters;
  if (!tc.ok) {
    summary->warnings.push_back("the covariance could not be computed: " + tc.message);
  } else {
    summary->covariance_rank_deficient = tc.rank_deficient;
    if (tc.rank_deficient) {
      summary->warnings.push_back(
          "the Jacobian is rank-deficient: some parameters are not identifiable from these logs "
          "(their std is null; the others' covariance is the pseudo-inverse with the null space "
          "removed)");
    }
    if (!tc.robust_available) {
      summary->warnings.push_back(
          "the logs are too short for the cluster-robust uncertainty (" +
          std::to_string(tc.clusters) + " cluster(s) of " + FormatNumber(opt.cluster_s, "%.3g") +
          " s): the stated std assumes white residuals and a correct model");
    }
    const int Pt = static_cast<int>(tangent.size());
    for (int a = 0; a < Pt; ++a) {
      for (int b = 0; b < Pt; ++b) {
        if (tc.null[a] || tc.null[b]) continue;
        cov[tangent[a] * P + tangent[b]] = tc.stated(a, b);
        cov_white[tangent[a] * P + tangent[b]] = tc.white(a, b);
      }
    }
    if (opt.ceres_covariance) {
      // The reference path: the white covariance by ceres::Covariance (sparse QR, SVD fallback).
      std::vector<double> ref(static_cast<size_t>(P * P), kNaN);
      ceres::Covariance::Options co;
      co.num_threads = opt.num_threads;
      co.algorithm_type = ceres::SPARSE_QR;
      double* theta = s->theta();
      std::vector<std::pair<const double*, const double*>> blocks = {{theta, theta}};
      if (s->estimate_lag) {
        blocks.insert(blocks.end(), {{theta, &s->lag}, {&s->lag, &s->lag}});
      }
      // θ's block, and the lag's row and column when it is estimated, into ref (P × P).
      auto fetch = [&](const ceres::Covariance& c) {
        std::vector<double> tt(static_cast<size_t>(Pc * Pc)), tl(static_cast<size_t>(Pc));
        if (!c.GetCovarianceBlock(theta, theta, tt.data())) return false;
        for (int i = 0; i < s->Pc; ++i) {
          for (int j = 0; j < Pc; ++j) ref[i * P + j] = tt[i * Pc + j];
        }
        if (!s->estimate_lag) return true;
        if (!c.GetCovarianceBlock(theta, &s->lag, tl.data()) ||
            !c.GetCovarianceBlock(&s->lag, &s->lag, &ref[Pc * P + Pc])) {
          return false;
        }
        for (int i = 0; i < s->Pc; ++i) ref[i * P + Pc] = ref[Pc * P + i] = tl[i];
        return true;
      };
      ceres::Covariance covariance(co);
      bool ok = covariance.Compute(blocks, problem) && fetch(covariance);
      if (!ok) {
        co.algorithm_type = ceres::DENSE_SVD;
        co.null_space_rank = -1;
        co.min_reciprocal_condition_number = 1e-14;
        ceres::Covariance dense(co);
        ok = dense.Compute(blocks, problem) && fetch(dense);
      }
      for (size_t i = 0; i < ref.size(); ++i) {
        cov_white[i] = ok && std::isfinite(cov_white[i]) ? ref[i] * s2 : kNaN;
      }
    }
  }
  for (int i = 0; i < s->Pc; ++i) {
    const double w = cov_white[i * P + i];
    (s->grey ? model->physical_std_white[i] : model->std_white[i]) =
        std::isfinite(w) ? std::sqrt(std::max(0.0, w)) : kNaN;
  }

  return out;
}

}  // namespace bstune::identify_internal

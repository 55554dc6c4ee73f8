#include "bstune/identify/identify.h"

#include <ceres/ceres.h>

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <numeric>

#include "bstune/common.h"
#include "bstune/sim/rng.h"

namespace bstune {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr int kNumCoefficients = 11;
constexpr double kDefaultBrakeLag = 0.1;  // initial guess of an estimated brake lag [s]
constexpr double kMaxBrakeLag = 2.0;      // upper bound of an estimated brake lag [s]
// Coefficient order: a22 a23 a24 a42 a43 a44 b_d2 b_d4 b_w2 b_w4 b_F4.
enum : int { kA22 = 0, kA23, kA24, kA42, kA43, kA44, kBd2, kBd4, kBw2, kBw4, kBF4 };

LateralCoefficients FromArray(const double* c, double vx) {
  LateralCoefficients l;
  l.a22 = c[kA22], l.a23 = c[kA23], l.a24 = c[kA24], l.a42 = c[kA42], l.a43 = c[kA43];
  l.a44 = c[kA44], l.b_d2 = c[kBd2], l.b_d4 = c[kBd4], l.b_w2 = c[kBw2], l.b_w4 = c[kBw4];
  l.b_F4 = c[kBF4];
  l.vx = vx;
  return l;
}

// eq. (83) coefficients from (C_f, C_r, I_z) at speed vx, on any scalar type.
template <class T>
void PhysicalCoefficients(const T* p, const VehicleParams& v, double vx, T* c) {
  const T& Cf = p[0];
  const T& Cr = p[1];
  const T& Iz = p[2];
  const double m = v.m, lf = v.lf, lr = v.lr;
  c[kA22] = -(Cf + Cr) / (m * vx);
  c[kA23] = (Cf + Cr) / m;
  c[kA24] = (Cr * lr - Cf * lf) / (m * vx);
  c[kA42] = (Cr * lr - Cf * lf) / (Iz * vx);
  c[kA43] = (Cf * lf - Cr * lr) / Iz;
  c[kA44] = -(Cf * lf * lf + Cr * lr * lr) / (Iz * vx);
  c[kBd2] = Cf / m;
  c[kBd4] = Cf * lf / Iz;
  c[kBw2] = (Cr * lr - Cf * lf) / (m * vx) - T(vx);
  c[kBw4] = -(Cf * lf * lf + Cr * lr * lr) / (Iz * vx);
  c[kBF4] = T(v.tw) / (2.0 * Iz);
}

// eq. (83) right-hand side with per-log offsets on rows 2 and 4.
template <class T, class U>
void Rhs(const T* c, const T* x, double delta, double psid, const U& F, const T* off, T* dx) {
  dx[0] = x[1];
  dx[1] =
      c[kA22] * x[1] + c[kA23] * x[2] + c[kA24] * x[3] + c[kBd2] * delta + c[kBw2] * psid + off[0];
  dx[2] = x[3];
  dx[3] = c[kA42] * x[1] + c[kA43] * x[2] + c[kA44] * x[3] + c[kBd4] * delta + c[kBw4] * psid +
          c[kBF4] * F + off[1];
}

// eq. (83)'s dependence on the speed: the coefficients at vx from those at vx_ref (a22, a24, a42,
// a44, b_w4 ∝ 1/vx; b_w2 + vx ∝ 1/vx; a23, a43, b_d2, b_d4, b_F4 do not depend on vx).
template <class T>
void AtSpeed(const T* ref, double vx_ref, double vx, T* c) {
  const double s = vx_ref / vx;
  for (int i = 0; i < kNumCoefficients; ++i) c[i] = ref[i];
  for (int i : {kA22, kA24, kA42, kA44, kBw4}) c[i] = ref[i] * s;
  c[kBw2] = (ref[kBw2] + vx_ref) * s - vx;
}

// A log prepared for integration: inputs at the samples and at the interval midpoints.
struct Prepared {
  const VehicleLog* log;
  // psid: ψ̇_des as the model sees it (see ModelInputs)
  std::vector<double> dt, delta_mid, psid, psid_mid, vx_mid;
  // F_bs as applied: the held command through the brake lag, at each interval's start,
  // midpoint and end; dF_*: their derivatives with respect to the lag (when it is estimated).
  std::vector<double> F_start, F_mid, F_end;
  std::vector<double> dF_start, dF_mid, dF_end;
};

// The applied brake force for a first-order lag tau [s] (exact for the held command): over half
// of step k the force's distance to the command decays by g = exp(−h/(2 tau)). tau = 0: the
// held command itself. With `derivative`, also d/d tau of each value.
void ApplyBrakeLag(Prepared* p, double tau, bool derivative) {
  const std::vector<double>& cmd = p->log->F_bs;
  const size_t steps = p->dt.size();
  for (auto* v : {&p->F_start, &p->F_mid, &p->F_end}) v->resize(steps);
  for (auto* v : {&p->dF_start, &p->dF_mid, &p->dF_end}) v->assign(derivative ? steps : 0, 0.0);
  double applied = steps > 0 ? cmd[0] : 0.0, d_applied = 0.0;
  for (size_t k = 0; k < steps; ++k) {
    const double c = cmd[k];
    if (!(tau > 0.0)) {
      p->F_start[k] = p->F_mid[k] = p->F_end[k] = applied = c;
      continue;
    }
    const double h = p->dt[k];
    const double g = std::exp(-0.5 * h / tau), dg = g * 0.5 * h / (tau * tau);
    const double e = applied - c;
    p->F_start[k] = applied;
    p->F_mid[k] = c + e * g;
    const double next = c + e * g * g;
    if (derivative) {
      p->dF_start[k] = d_applied;
      p->dF_mid[k] = d_applied * g + e * dg;
      d_applied = d_applied * g * g + 2.0 * e * g * dg;
      p->dF_end[k] = d_applied;
    }
    p->F_end[k] = applied = next;
  }
}

// Cubic (4-point) midpoint interpolation, 4th-order accurate for smooth signals.
double Midpoint(const std::vector<double>& u, size_t k) {
  const size_t n = u.size();
  if (k >= 1 && k + 2 < n) return (-u[k - 1] + 9.0 * u[k] + 9.0 * u[k + 1] - u[k + 2]) / 16.0;
  return 0.5 * (u[k] + u[k + 1]);
}

// Centred moving average over `window_s` (the low-frequency part of a noisy input).
std::vector<double> MovingAverage(const std::vector<double>& t, const std::vector<double>& u,
                                  double window_s) {
  const size_t n = u.size();
  std::vector<double> out(n);
  size_t lo = 0, hi = 0;
  double sum = 0.0;
  for (size_t k = 0; k < n; ++k) {
    while (hi < n && t[hi] <= t[k] + 0.5 * window_s) sum += u[hi++];
    while (t[lo] < t[k] - 0.5 * window_s) sum -= u[lo++];
    out[k] = sum / static_cast<double>(hi - lo);
  }
  return out;
}

// in.psid_average_s > 0: ψ̇_des enters as its moving average over that window, infinite: as the
// log's mean. (A straight road's logged ψ̇_des is camera noise; fed to the model as it is, it
// would drive e₂ and e₄ through b_w2, b_w4 with an input the vehicle never had — an
// errors-in-variables bias.)
Prepared Prepare(const VehicleLog& log, const ModelInputs& in) {
  Prepared p;
  p.log = &log;
  const size_t n = log.size();
  p.psid = in.psid_average_s > 0.0 ? MovingAverage(log.t, log.psi_dot_des, in.psid_average_s)
                                   : log.psi_dot_des;
  for (size_t k = 0; k + 1 < n; ++k) {
    p.dt.push_back(log.t[k + 1] - log.t[k]);
    p.delta_mid.push_back(Midpoint(log.delta, k));
    p.psid_mid.push_back(Midpoint(p.psid, k));
    p.vx_mid.push_back(0.5 * (log.vx[k] + log.vx[k + 1]));
  }
  ApplyBrakeLag(&p, in.brake_lag_s, false);
  return p;
}

// One RK4 step of eq. (83) from sample k to k + 1; F: the applied brake force at the step's
// start, midpoint and end.
template <class T, class U>
void Step(const Prepared& p, size_t k, const T* c, const T* off, const U (&F)[3], T* x) {
  const double h = p.dt[k];
  T k1[4], k2[4], k3[4], k4[4], tmp[4];
  Rhs(c, x, p.log->delta[k], p.psid[k], F[0], off, k1);
  for (int i = 0; i < 4; ++i) tmp[i] = x[i] + 0.5 * h * k1[i];
  Rhs(c, tmp, p.delta_mid[k], p.psid_mid[k], F[1], off, k2);
  for (int i = 0; i < 4; ++i) tmp[i] = x[i] + 0.5 * h * k2[i];
  Rhs(c, tmp, p.delta_mid[k], p.psid_mid[k], F[1], off, k3);
  for (int i = 0; i < 4; ++i) tmp[i] = x[i] + h * k3[i];
  Rhs(c, tmp, p.log->delta[k + 1], p.psid[k + 1], F[2], off, k4);
  for (int i = 0; i < 4; ++i) x[i] += (h / 6.0) * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
}

struct SegmentSpec {
  const Prepared* log;
  size_t k0, k1;  // samples k0 … k1 (k1 is the next segment's k0, or the log's last sample)
  bool has_next;
  IdentifyMode mode;
  const VehicleParams* vehicle;
  const std::array<double, 4>* inv_sigma;  // shared; updated between the two passes
  double continuity_weight;
  double huber;         // 0 = none, else the threshold in σ units
  double vx_ref = 0.0;  // free mode: θ holds at vx_ref and follows eq. (83) to the logged speed
};

double Scalar(double v) { return v; }
template <int N>
double Scalar(const ceres::Jet<double, N>& v) {
  return v.a;
}

// Huber-weighted residual: r in the quadratic region, sign(r) √(2δ|r| − δ²) beyond δ.
template <class T>
T Robust(const T& r, double delta) {
  if (delta <= 0.0) return r;
  using std::abs;
  using std::sqrt;
  if (abs(r) <= delta) return r;
  const T s = sqrt(2.0 * delta * abs(r) - delta * delta);
  return r > 0.0 ? s : -s;
}

// Simulates a segment and writes its residuals: the weighted measurement residuals, then (when
// the segment has a successor) the weighted end state. The successor's start is subtracted by
// WithNextStart, so automatic differentiation only carries θ, x0 and the offsets. `lag`: the
// estimated brake lag when its derivative is wanted (WithBrakeLag), else nullptr (the applied
// force at the current lag, as BrakeLagForces computed it).
template <class T>
void SegmentResiduals(const SegmentSpec& s, const T* theta, const T* x0, const T* off, const T* lag,
                      T* r) {
  const Prepared& p = *s.log;
  const VehicleLog& L = *p.log;
  T c[kNumCoefficients], ref[kNumCoefficients];
  if (s.mode == IdentifyMode::kFree) {
    for (int i = 0; i < kNumCoefficients; ++i) c[i] = ref[i] = theta[i];
  }
  T x[4] = {x0[0], x0[1], x0[2], x0[3]};
  int j = 0;
  const size_t last = s.has_next ? s.k1 : s.k1 + 1;  // samples with a measurement residual
  for (size_t k = s.k0; k < last; ++k) {
    for (int i = 0; i < 4; ++i) {
      r[j++] = Robust(T((x[i] - L.e[i][k]) * (*s.inv_sigma)[i]), s.huber);
    }
    if (k < s.k1) {
      if (s.mode == IdentifyMode::kGreyBox) {
        PhysicalCoefficients(theta, *s.vehicle, p.vx_mid[k], c);
      } else if (s.vx_ref > 0.0) {
        AtSpeed(ref, s.vx_ref, p.vx_mid[k], c);
      }
      if (lag) {
        // The applied force as a first-order expansion in the lag about its current value (the
        // values and derivatives come from BrakeLagForces at this evaluation point).
        const T dtau = *lag - Scalar(*lag);
        const T F[3] = {p.F_start[k] + p.dF_start[k] * dtau, p.F_mid[k] + p.dF_mid[k] * dtau,
                        p.F_end[k] + p.dF_end[k] * dtau};
        Step(p, k, c, off, F, x);
      } else {
        const double F[3] = {p.F_start[k], p.F_mid[k], p.F_end[k]};
        Step(p, k, c, off, F, x);
      }
    }
  }
  if (s.has_next) {
    for (int i = 0; i < 4; ++i) r[j++] = x[i] * ((*s.inv_sigma)[i] * s.continuity_weight);
  }
}

struct SegmentCost {
  SegmentSpec s;
  template <class T>
  bool operator()(const T* theta, const T* x0, const T* off, T* r) const {
    SegmentResiduals<T>(s, theta, x0, off, nullptr, r);
    return true;
  }
};

// Continuity (eq. of multiple shooting): the segment's weighted end state minus the next
// segment's weighted start. Wraps the automatically differentiated segment cost (θ, x0, offsets)
// and adds the fourth parameter block, the next start, whose Jacobian is a constant diagonal.
class WithNextStart final : public ceres::CostFunction {
 public:
  WithNextStart(ceres::CostFunction* inner, const SegmentSpec& s) : inner_(inner), s_(s) {
    set_num_residuals(inner->num_residuals());
    *mutable_parameter_block_sizes() = inner->parameter_block_sizes();
    mutable_parameter_block_sizes()->push_back(4);
  }
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    double* inner_jacobians[3] = {nullptr, nullptr, nullptr};
    if (jacobians) {
      for (int b = 0; b < 3; ++b) inner_jacobians[b] = jacobians[b];
    }
    if (!inner_->Evaluate(parameters, residuals, jacobians ? inner_jacobians : nullptr)) {
      return false;
    }
    const int n = num_residuals(), tail = n - 4;
    for (int i = 0; i < 4; ++i) {
      residuals[tail + i] -= Weight(i) * parameters[3][i];
    }
    if (jacobians && jacobians[3]) {
      std::fill(jacobians[3], jacobians[3] + 4 * n, 0.0);
      for (int i = 0; i < 4; ++i) jacobians[3][(tail + i) * 4 + i] = -Weight(i);
    }
    return true;
  }

 private:
  double Weight(int i) const { return (*s_.inv_sigma)[i] * s_.continuity_weight; }
  std::unique_ptr<ceres::CostFunction> inner_;
  SegmentSpec s_;
};

// Every log's applied brake force, and its derivative with respect to the lag, recomputed at
// each new evaluation point: the force depends on the whole command history, so it is computed
// once per evaluation for all logs (Ceres calls this before evaluating any residual block), not
// in every segment.
class BrakeLagForces final : public ceres::EvaluationCallback {
 public:
  BrakeLagForces(std::vector<Prepared>* logs, const double* tau) : logs_(logs), tau_(tau) {}
  void PrepareForEvaluation(bool /*evaluate_jacobians*/, bool new_evaluation_point) override {
    if (new_evaluation_point) Update();
  }
  /// For evaluations outside Ceres (the residual RMS) and after a solve, whose last evaluation
  /// may have been a rejected step.
  void Update() const {
    for (Prepared& p : *logs_) ApplyBrakeLag(&p, *tau_, true);
  }

 private:
  std::vector<Prepared>* logs_;
  const double* tau_;
};

// The estimated brake lag as one more parameter block (the last): wraps the segment's cost
// (θ, x0, offsets and perhaps the next start, automatically differentiated with the applied
// force held at the current lag) and adds the derivative with respect to the lag by a second,
// one-dimensional pass of automatic differentiation. (Inside the main pass the lag would grow
// the Jets by one and cost twice the time: 18 is a poor size for Eigen's unrolling.)
class WithBrakeLag final : public ceres::CostFunction {
 public:
  WithBrakeLag(ceres::CostFunction* inner, const SegmentSpec& s) : inner_(inner), s_(s) {
    set_num_residuals(inner->num_residuals());
    *mutable_parameter_block_sizes() = inner->parameter_block_sizes();
    mutable_parameter_block_sizes()->push_back(1);
  }
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const int nb = static_cast<int>(parameter_block_sizes().size()) - 1;  // τ is block nb
    if (!inner_->Evaluate(parameters, residuals, jacobians)) return false;
    if (!jacobians || !jacobians[nb]) return true;
    using J1 = ceres::Jet<double, 1>;
    const int P = parameter_block_sizes()[0];
    std::vector<J1> theta(static_cast<size_t>(P)), r(static_cast<size_t>(num_residuals()));
    for (int i = 0; i < P; ++i) theta[i] = J1(parameters[0][i]);
    const J1 x0[4] = {J1(parameters[1][0]), J1(parameters[1][1]), J1(parameters[1][2]),
                      J1(parameters[1][3])};
    const J1 off[2] = {J1(parameters[2][0]), J1(parameters[2][1])};
    const J1 lag(parameters[nb][0], 0);
    SegmentResiduals<J1>(s_, theta.data(), x0, off, &lag, r.data());
    for (int i = 0; i < num_residuals(); ++i) jacobians[nb][i] = r[i].v[0];
    return true;
  }

 private:
  std::unique_ptr<ceres::CostFunction> inner_;
  SegmentSpec s_;
};

// Adds one segment's residual block; P is the size of θ (11 free, 3 grey-box); `lag`: the
// estimated brake lag's parameter block (BrakeLagForces keeps the logs' forces at its value),
// or nullptr.
template <int P>
ceres::ResidualBlockId AddSegment(ceres::Problem* problem, const SegmentSpec& s, int num_residuals,
                                  double* theta, double* x0, double* offsets, double* x_next,
                                  double* lag) {
  ceres::CostFunction* cost = new ceres::AutoDiffCostFunction<SegmentCost, ceres::DYNAMIC, P, 4, 2>(
      new SegmentCost{s}, num_residuals);
  std::vector<double*> blocks = {theta, x0, offsets};
  if (s.has_next) {
    cost = new WithNextStart(cost, s);
    blocks.push_back(x_next);
  }
  if (lag) {
    cost = new WithBrakeLag(cost, s);
    blocks.push_back(lag);
  }
  return problem->AddResidualBlock(cost, nullptr, blocks);
}

int NumResiduals(const SegmentSpec& s) { return 4 * static_cast<int>(s.k1 - s.k0) + 4; }

std::string FormatG(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3g", v);
  return b;
}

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

// Robust noise estimate from second differences: σ ≈ MAD(Δ²y)/(0.6745 √6).
double NoiseStd(const std::vector<const std::vector<double>*>& series) {
  std::vector<double> d2;
  double scale = 0.0;
  for (const auto* y : series) {
    for (size_t k = 1; k + 1 < y->size(); ++k) {
      d2.push_back(std::abs((*y)[k + 1] - 2.0 * (*y)[k] + (*y)[k - 1]));
      scale = std::max(scale, std::abs((*y)[k]));
    }
  }
  if (d2.empty()) return 1.0;
  std::nth_element(d2.begin(), d2.begin() + d2.size() / 2, d2.end());
  const double mad = d2[d2.size() / 2];
  return std::max(mad / (0.6745 * std::sqrt(6.0)), 1e-9 * (scale + 1e-9));
}

double StdOf(const std::vector<const std::vector<double>*>& series) {
  double sum = 0, sq = 0;
  size_t n = 0;
  for (const auto* y : series) {
    for (double v : *y) {
      sum += v;
      sq += v * v;
      ++n;
    }
  }
  if (n < 2) return 0.0;
  const double mean = sum / n;
  return std::sqrt(std::max(0.0, sq / n - mean * mean));
}

// NoiseStd of the distinct samples only (a 20 Hz camera logged at 100 Hz holds its samples).
double DistinctNoiseStd(const std::vector<const std::vector<double>*>& u) {
  std::vector<std::vector<double>> distinct(u.size());
  std::vector<const std::vector<double>*> views;
  for (size_t i = 0; i < u.size(); ++i) {
    for (size_t k = 0; k < u[i]->size(); ++k) {
      if (k == 0 || (*u[i])[k] != (*u[i])[k - 1]) distinct[i].push_back((*u[i])[k]);
    }
    views.push_back(&distinct[i]);
  }
  return NoiseStd(views);
}

}  // namespace

bool IdentifyOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (mode == IdentifyMode::kGreyBox && !vehicle) {
    return fail("--vehicle: grey-box mode needs the vehicle's m, lf, lr, tw");
  }
  if (!(segment_s > 0.0)) return fail("segment_s: must be > 0");
  if (!(cluster_s > 0.0)) return fail("cluster_s: must be > 0");
  if (!(continuity_weight > 0.0)) return fail("continuity_weight: must be > 0");
  if (huber && !(huber_scale > 0.0)) return fail("huber_scale: must be > 0");
  if (max_iterations < 1) return fail("max_iterations: must be >= 1");
  return true;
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

// Pure simulation over a prepared log (SimulateLateralModel without preparing the log again).
std::array<std::vector<double>, 4> SimulatePrepared(const Prepared& p,
                                                    const LateralCoefficients& lc,
                                                    std::array<double, 2> offsets,
                                                    const std::array<double, 4>& x0,
                                                    bool follow_speed) {
  const size_t n = p.log->size();
  const std::array<double, 11> ref = lc.Values();
  std::array<double, 11> c = ref;
  follow_speed = follow_speed && lc.vx > 0.0;
  std::array<std::vector<double>, 4> out;
  for (auto& o : out) o.reserve(n);
  double x[4] = {x0[0], x0[1], x0[2], x0[3]};
  for (size_t k = 0; k < n; ++k) {
    for (int i = 0; i < 4; ++i) out[i].push_back(x[i]);
    if (k + 1 < n) {
      if (follow_speed) AtSpeed(ref.data(), lc.vx, p.vx_mid[k], c.data());
      const double F[3] = {p.F_start[k], p.F_mid[k], p.F_end[k]};
      Step(p, k, c.data(), offsets.data(), F, x);
    }
  }
  return out;
}

}  // namespace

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

IdentifiedModel Identify(const std::vector<VehicleLog>& logs,
                         const std::vector<VehicleLog>& validation, const IdentifyOptions& opt) {
  const auto start = std::chrono::steady_clock::now();
  std::string error;
  if (!opt.IsValid(&error)) throw ConfigError(error);
  if (logs.empty()) throw ConfigError("identify: no estimation logs");
  for (const VehicleLog& l : logs) {
    if (l.size() < 10) throw ConfigError(l.path + ": fewer than 10 samples");
  }
  IdentifiedModel result;
  result.mode = opt.mode;
  result.inputs.brake_lag_s = opt.brake_lag_s;
  const bool grey = opt.mode == IdentifyMode::kGreyBox;
  result.inputs.follow_speed = grey || opt.follow_speed;

  // Speeds, noise, excitation.
  double vx_sum = 0;
  for (const VehicleLog& l : logs) vx_sum += l.MeanSpeed();
  result.vx = vx_sum / logs.size();
  result.noise_std.fill(kNaN);  // set from the residuals after the weighting pass
  result.std_white.fill(kNaN);
  result.physical_std_white.fill(kNaN);
  std::vector<const std::vector<double>*> deltas, psids, forces, speeds;
  for (const VehicleLog& l : logs) {
    deltas.push_back(&l.delta);
    psids.push_back(&l.psi_dot_des);
    forces.push_back(&l.F_bs);
    speeds.push_back(&l.vx);
  }
  // An input is excited when it varies clearly above its own sample-to-sample noise (a signal
  // that is only sensor noise, like ψ̇_des on a straight road, does not count).
  // Measured inputs: held samples (a 20 Hz camera logged at 100 Hz) are dropped before the noise
  // estimate.
  auto excited = [](const std::vector<const std::vector<double>*>& u, double floor) {
    const double spread = StdOf(u);
    return spread > floor && spread > 5.0 * DistinctNoiseStd(u);
  };
  const bool delta_excited = excited(deltas, 1e-5);
  // ψ̇_des comes from the camera's curvature: count it as excited only if its 1 s moving average
  // keeps most of its spread (real curvature), not if it is frame-to-frame noise.
  auto low_frequency = [&](const std::vector<const std::vector<double>*>& u) {
    std::vector<std::vector<double>> smooth(u.size());
    std::vector<const std::vector<double>*> views;
    for (size_t i = 0; i < u.size(); ++i) {
      const VehicleLog& l = logs[i];
      const double dt = (l.t.back() - l.t.front()) / std::max<size_t>(1, l.size() - 1);
      const size_t w = std::max<size_t>(1, static_cast<size_t>(1.0 / dt));
      double acc = 0.0;
      for (size_t k = 0; k < u[i]->size(); ++k) {
        acc += (*u[i])[k];
        if (k >= w) acc -= (*u[i])[k - w];
        if (k + 1 >= w) smooth[i].push_back(acc / w);
      }
      views.push_back(&smooth[i]);
    }
    return StdOf(views) > 0.5 * StdOf(u);
  };
  const bool psid_excited = excited(psids, 1e-5) && low_frequency(psids);
  const bool force_excited = StdOf(forces) > 1.0;  // a command: no sensor noise
  if (!grey && StdOf(speeds) > 0.05 * result.vx) {
    result.warnings.push_back(
        "the estimation logs' speeds vary by more than 5 % (free mode "
        "fits one set of coefficients; use grey-box across speeds)");
  }
  if (!delta_excited && !force_excited) {
    result.warnings.push_back(
        "not identifiable: the steering angle and the braking force are constant in every "
        "estimation log (no excitation); nothing was estimated");
    result.coefficients = FromArray(
        std::array<double, 11>{kNaN, kNaN, kNaN, kNaN, kNaN, kNaN, kNaN, kNaN, kNaN, kNaN, kNaN}
            .data(),
        result.vx);
    result.std.fill(kNaN);
    result.identifiable.fill(false);
    result.physical.fill(kNaN);
    result.physical_std.fill(kNaN);
    return result;
  }
  if (!delta_excited) result.warnings.push_back("the steering angle delta is not excited");
  if (!psid_excited) {
    result.warnings.push_back(
        "psi_dot_des is not excited (straight road): b_w2 and b_w4 are not identifiable" +
        std::string(grey ? " from the data (they follow from Cf, Cr, Iz)" : ""));
  }
  if (!force_excited) result.warnings.push_back("F_bs is not excited: b_F4 is not identifiable");
  // The brake lag is estimated only where the braking force moves; otherwise it is kept fixed.
  bool estimate_lag = opt.estimate_brake_lag && force_excited;
  if (estimate_lag) {
    result.inputs.brake_lag_s = opt.brake_lag_s > 0.0 ? opt.brake_lag_s : kDefaultBrakeLag;
  }

  std::array<double, kNumCoefficients> theta_free{};
  std::vector<std::array<double, 2>> offsets(logs.size(), {0.0, 0.0});
  EquationErrorGuess(logs, delta_excited, psid_excited, force_excited, opt.estimate_offsets,
                     &theta_free, &offsets);
  // Prior values for what the data cannot identify (free mode).
  if (!grey) {
    std::array<double, 11> prior{};
    if (opt.vehicle) prior = LateralErrorCoefficients(*opt.vehicle, result.vx).Values();
    if (!delta_excited) theta_free[kBd2] = prior[kBd2], theta_free[kBd4] = prior[kBd4];
    if (!psid_excited) theta_free[kBw2] = prior[kBw2], theta_free[kBw4] = prior[kBw4];
    if (!force_excited) theta_free[kBF4] = prior[kBF4];
  }
  // With the vehicle known, free mode starts from the (better conditioned) grey-box estimate.
  if (!grey && opt.vehicle) {
    IdentifyOptions g = opt;
    g.mode = IdentifyMode::kGreyBox;
    g.input_noise_replicates = 0;
    const IdentifiedModel start_model = Identify(logs, {}, g);
    const std::array<double, 11> v = start_model.coefficients.Values();
    for (int i = 0; i < kNumCoefficients; ++i) {
      if (std::isfinite(v[i])) theta_free[i] = v[i];
    }
    for (size_t li = 0; li < logs.size() && li < start_model.fits.size(); ++li) {
      offsets[li] = start_model.fits[li].offsets;
    }
    if (estimate_lag && start_model.brake_lag_estimated) {
      result.inputs.brake_lag_s = start_model.inputs.brake_lag_s;
    }
  }
  std::array<double, 3> theta_grey{};
  if (grey) {
    const VehicleParams& v = *opt.vehicle;
    double Cf = v.m * theta_free[kBd2];
    double Cr = v.m * theta_free[kA23] - Cf;
    double Iz = force_excited ? v.tw / (2.0 * theta_free[kBF4]) : Cf * v.lf / theta_free[kBd4];
    if (!(Cf > 0 && Cf < 1e7)) Cf = 80.0 * v.m;
    if (!(Cr > 0 && Cr < 1e7)) Cr = 80.0 * v.m;
    if (!(Iz > 0 && Iz < 1e6)) Iz = v.m * v.lf * v.lr;
    theta_grey = {Cf, Cr, Iz};
  }

  // Multiple shooting.
  double* theta = grey ? theta_grey.data() : theta_free.data();
  const int Pc = grey ? 3 : kNumCoefficients;    // coefficients in θ
  int P = Pc + (estimate_lag ? 1 : 0);           // all of θ
  double lag_param = result.inputs.brake_lag_s;  // θ[Pc] in the covariance when estimated
  std::vector<Prepared> prepared;
  prepared.reserve(logs.size());
  // A ψ̇_des that is not excited is camera noise around a constant curvature (or none): the
  // model gets each log's mean. (A moving average keeps a slowly varying share of the noise,
  // in the vehicle's passband, and biases as much.)
  result.inputs.psid_average_s = psid_excited ? 0.0 : std::numeric_limits<double>::infinity();
  double max_step = 0.0;  // the longest mean sample period of the logs
  for (const VehicleLog& l : logs) {
    prepared.push_back(Prepare(l, result.inputs));
    max_step = std::max(max_step, (l.t.back() - l.t.front()) / (l.size() - 1));
  }
  BrakeLagForces lag_forces(&prepared, &lag_param);
  // The problems: with the lag estimated, Ceres updates the forces before each evaluation.
  auto problem_options = [&] {
    ceres::Problem::Options po;
    po.evaluation_callback = estimate_lag ? &lag_forces : nullptr;
    return po;
  };
  std::vector<std::vector<std::array<double, 4>>> x0s(logs.size());
  // Everything a solve changes, to try something (the model without lag, a replicate) and go
  // back.
  struct Solution {
    std::array<double, kNumCoefficients> free;
    std::array<double, 3> grey;
    std::vector<std::vector<std::array<double, 4>>> x0s;
    std::vector<std::array<double, 2>> offsets;
    double lag;
  };
  auto save = [&] { return Solution{theta_free, theta_grey, x0s, offsets, lag_param}; };
  auto restore = [&](const Solution& s) {
    theta_free = s.free;
    theta_grey = s.grey;
    x0s = s.x0s;
    offsets = s.offsets;
    lag_param = s.lag;
  };
  // Weights: pass 1 scales each output by its spread over the logs; pass 2 by the RMS of its own
  // residuals after pass 1 (maximum likelihood with an unknown variance per output), which also
  // covers correlated sensor errors and model mismatch that a noise estimate would miss.
  std::array<double, 4> inv_sigma;
  for (int i = 0; i < 4; ++i) {
    std::vector<const std::vector<double>*> s;
    for (const VehicleLog& l : logs) s.push_back(&l.e[i]);
    inv_sigma[i] = 1.0 / std::max(StdOf(s), 1e-12);
  }
  struct Segment {
    SegmentSpec spec;
    size_t log, index;
    int cluster;  // uncertainty cluster: consecutive segments spanning >= cluster_s
  };
  std::vector<Segment> segments;
  int num_clusters = 0;
  size_t total_samples = 0;
  for (size_t li = 0; li < logs.size(); ++li) {
    const VehicleLog& l = logs[li];
    total_samples += l.size();
    const double dt = (l.t.back() - l.t.front()) / (l.size() - 1);
    const size_t M = std::max<size_t>(2, static_cast<size_t>(std::llround(opt.segment_s / dt)));
    std::vector<size_t> starts;
    for (size_t k = 0; k + 1 < l.size(); k += M) starts.push_back(k);
    if (l.size() - 1 - starts.back() < 2 && starts.size() > 1) starts.pop_back();
    x0s[li].resize(starts.size());
    for (size_t j = 0; j < starts.size(); ++j) {
      for (int i = 0; i < 4; ++i) x0s[li][j][i] = l.e[i][starts[j]];
    }
    const int first_cluster = num_clusters;
    for (size_t j = 0; j < starts.size(); ++j) {
      Segment seg;
      SegmentSpec& s = seg.spec;
      s.log = &prepared[li];
      s.k0 = starts[j];
      s.has_next = j + 1 < starts.size();
      s.k1 = s.has_next ? starts[j + 1] : l.size() - 1;
      s.mode = opt.mode;
      s.vehicle = opt.vehicle ? &*opt.vehicle : nullptr;
      s.inv_sigma = &inv_sigma;
      s.continuity_weight = opt.continuity_weight;
      s.huber = opt.huber ? opt.huber_scale : 0.0;
      s.vx_ref = !grey && opt.follow_speed ? result.vx : 0.0;
      seg.log = li;
      seg.index = j;
      seg.cluster =
          first_cluster + static_cast<int>((l.t[starts[j]] - l.t.front()) / opt.cluster_s);
      num_clusters = std::max(num_clusters, seg.cluster + 1);
      segments.push_back(seg);
    }
  }
  std::array<bool, kNumCoefficients> fixed{};
  if (!grey) {
    fixed[kBd2] = fixed[kBd4] = !delta_excited;
    fixed[kBw2] = fixed[kBw4] = !psid_excited;
    fixed[kBF4] = !force_excited;
  }
  // Builds the problem over the segments `use` selects; `linked` = false cuts every segment
  // loose from its successor (the weighting pass on a subset).
  auto build = [&](ceres::Problem* problem, const std::vector<bool>& use, bool linked,
                   std::vector<ceres::ResidualBlockId>* ids, std::vector<const Segment*>* order) {
    int n = 0;
    for (size_t b = 0; b < segments.size(); ++b) {
      if (!use[b]) continue;
      Segment seg = segments[b];
      if (!linked) seg.spec.has_next = false;
      double* lag = estimate_lag ? &lag_param : nullptr;
      const int nr = NumResiduals(seg.spec);
      n += nr;
      double* x_next = seg.spec.has_next ? x0s[seg.log][seg.index + 1].data() : nullptr;
      double* x0 = x0s[seg.log][seg.index].data();
      double* off = offsets[seg.log].data();
      ceres::ResidualBlockId id;
      if (grey) {
        id = AddSegment<3>(problem, seg.spec, nr, theta, x0, off, x_next, lag);
      } else {
        id = AddSegment<kNumCoefficients>(problem, seg.spec, nr, theta, x0, off, x_next, lag);
      }
      if (ids) ids->push_back(id);
      if (order) order->push_back(&segments[b]);
    }
    for (size_t li = 0; li < logs.size(); ++li) {
      if (!opt.estimate_offsets && problem->HasParameterBlock(offsets[li].data())) {
        problem->SetParameterBlockConstant(offsets[li].data());
      }
    }
    // Fixed coefficients (free mode) and physical bounds (grey-box).
    if (!grey) {
      std::vector<int> constant;
      for (int i = 0; i < kNumCoefficients; ++i) {
        if (fixed[i]) constant.push_back(i);
      }
      if (!constant.empty()) {
        problem->SetManifold(theta, new ceres::SubsetManifold(kNumCoefficients, constant));
      }
    } else {
      for (int i = 0; i < 3; ++i) {
        problem->SetParameterLowerBound(theta, i, 1e-3 * theta_grey[i]);
        problem->SetParameterUpperBound(theta, i, 1e3 * theta_grey[i]);
      }
    }
    if (estimate_lag) {
      problem->SetParameterLowerBound(&lag_param, 0, 0.0);
      problem->SetParameterUpperBound(&lag_param, 0, kMaxBrakeLag);
    }
    return n;
  };
  if (!opt.estimate_offsets) {
    for (auto& o : offsets) o = {0.0, 0.0};
  }

  ceres::Solver::Options so;
  so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  so.max_num_iterations = opt.max_iterations;
  so.num_threads = opt.num_threads;
  so.function_tolerance = 1e-14;
  so.gradient_tolerance = 1e-14;
  so.parameter_tolerance = 1e-14;
  // Bounds (grey-box, the brake lag) make Ceres search along the projected step, with a
  // Jacobian at every trial point (three times the evaluations); the trust region alone keeps
  // the projected step safe.
  so.max_num_line_search_step_size_iterations = 0;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  int first_iterations = 0;
  {
    // Pass 1 only has to get the weights right: a looser tolerance, and on long logs a subset of
    // the segments spread over every log (at most kWeightingSamples samples), each on its own.
    constexpr size_t kWeightingSamples = 12000;
    const size_t stride =
        std::max<size_t>(1, (total_samples + kWeightingSamples - 1) / kWeightingSamples);
    std::vector<bool> use(segments.size());
    for (size_t b = 0; b < segments.size(); ++b) use[b] = b % stride == 0;
    std::vector<const Segment*> order;
    ceres::Solver::Options first = so;
    first.function_tolerance = 1e-8;
    first.parameter_tolerance = 1e-8;
    {
      ceres::Problem problem(problem_options());
      build(&problem, use, stride == 1, nullptr, &order);
      ceres::Solve(first, &problem, &summary);
      first_iterations = static_cast<int>(summary.iterations.size());
    }
    // A lag below the sample period: RK4 cannot resolve it (the model with a vanishing lag is
    // not the model without one), so the model without lag is fitted too, from the same point
    // and with the same weights, and kept when it fits at least as well.
    if (estimate_lag && lag_param < max_step) {
      const Solution with_lag = save();
      const double lag_cost = summary.final_cost;
      estimate_lag = false;
      P = Pc;
      result.inputs.brake_lag_s = 0.0;
      for (Prepared& p : prepared) ApplyBrakeLag(&p, 0.0, false);
      ceres::Problem problem(problem_options());
      order.clear();
      build(&problem, use, stride == 1, nullptr, &order);
      ceres::Solver::Summary without;
      ceres::Solve(first, &problem, &without);
      if (without.final_cost <= lag_cost) {
        summary = without;
        first_iterations += static_cast<int>(without.iterations.size());
        result.brake_lag_note =
            "estimated below the sample period; the model without lag fits at least as well "
            "and was kept";
      } else {
        restore(with_lag);
        result.inputs.brake_lag_s = lag_param;
        estimate_lag = true;
        P = Pc + 1;
      }
    }
    if (estimate_lag) lag_forces.Update();  // the forces at the solution, for the RMS below

    // Per-output residual RMS of the used segments.
    std::array<double, 4> sq{}, count{};
    for (const Segment* seg : order) {
      SegmentSpec one = seg->spec;
      std::array<double, 4> unit = {1.0, 1.0, 1.0, 1.0};
      one.inv_sigma = &unit;
      one.huber = 0.0;
      one.has_next = false;  // measurement residuals only
      one.k1 = seg->spec.has_next ? seg->spec.k1 - 1 : seg->spec.k1;
      std::vector<double> r(static_cast<size_t>(4 * (one.k1 - one.k0 + 1)));
      SegmentResiduals<double>(one, theta, x0s[seg->log][seg->index].data(),
                               offsets[seg->log].data(), nullptr, r.data());
      for (size_t k = 0; k < r.size(); ++k) {
        sq[k % 4] += r[k] * r[k];
        count[k % 4] += 1;
      }
    }
    for (int i = 0; i < 4; ++i) {
      const double rms = std::sqrt(sq[i] / std::max(1.0, count[i]));
      result.noise_std[i] = std::max(rms, 1e-6 / inv_sigma[i]);
      inv_sigma[i] = 1.0 / result.noise_std[i];
    }
  }
  // Pass 2: every segment, linked, with the weights of pass 1.
  ceres::Problem problem(problem_options());
  std::vector<ceres::ResidualBlockId> block_ids;
  std::vector<const Segment*> block_order;
  const int num_residuals =
      build(&problem, std::vector<bool>(segments.size(), true), true, &block_ids, &block_order);
  ceres::Solve(so, &problem, &summary);
  if (estimate_lag) {
    lag_forces.Update();
    result.inputs.brake_lag_s = lag_param;
    result.brake_lag_estimated = true;
  }
  result.ceres_report = summary.BriefReport() + " (after " + std::to_string(first_iterations) +
                        " iterations of the weighting pass)";
  result.final_cost = summary.final_cost;
  result.residuals = num_residuals;
  result.parameters = static_cast<int>(summary.num_effective_parameters);
  if (!summary.IsSolutionUsable()) {
    result.warnings.push_back("the solver did not converge: " + summary.message);
  }

  // Covariance of θ. White: s²·(JᵀJ)⁻¹ restricted to θ, with s² the residual variance.
  // Robust: the cluster sandwich (JᵀJ)⁻¹ (Σ_c g_c g_cᵀ) (JᵀJ)⁻¹ over clusters of consecutive
  // segments (>= cluster_s), which holds for correlated residuals and model mismatch too. The
  // stated uncertainty is the robust one, never below the white one.
  const double dof = std::max(1, num_residuals - result.parameters);
  const double s2 = 2.0 * summary.final_cost / dof;
  std::vector<int> tangent;  // θ index of each tangent coordinate
  for (int i = 0; i < Pc; ++i) {
    if (grey || !fixed[i]) tangent.push_back(i);
  }
  std::vector<double*> thetas = {theta};
  if (estimate_lag) {
    tangent.push_back(Pc);  // the brake lag: θ[Pc] of the covariance
    thetas.push_back(&lag_param);
  }
  std::vector<double*> locals;
  for (size_t li = 0; li < logs.size(); ++li) {
    if (opt.estimate_offsets) locals.push_back(offsets[li].data());
    for (auto& x0 : x0s[li]) locals.push_back(x0.data());
  }
  std::vector<int> block_cluster;
  for (const Segment* seg : block_order) block_cluster.push_back(seg->cluster);
  const ThetaCovariance tc =
      ComputeThetaCovariance(&problem, thetas, static_cast<int>(tangent.size()), locals, block_ids,
                             block_cluster, num_clusters, s2, opt.num_threads);
  std::vector<double> cov(static_cast<size_t>(P * P), kNaN), cov_white = cov;
  result.uncertainty_clusters = tc.clusters;
  if (!tc.ok) {
    result.warnings.push_back("the covariance could not be computed: " + tc.message);
  } else {
    result.covariance_rank_deficient = tc.rank_deficient;
    if (tc.rank_deficient) {
      result.warnings.push_back(
          "the Jacobian is rank-deficient: some parameters are not identifiable from these logs "
          "(their std is null; the others' covariance is the pseudo-inverse with the null space "
          "removed)");
    }
    if (!tc.robust_available) {
      result.warnings.push_back("the logs are too short for the cluster-robust uncertainty (" +
                                std::to_string(tc.clusters) + " cluster(s) of " +
                                FormatG(opt.cluster_s) +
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
      std::vector<std::pair<const double*, const double*>> blocks = {{theta, theta}};
      if (estimate_lag)
        blocks.insert(blocks.end(), {{theta, &lag_param}, {&lag_param, &lag_param}});
      // θ's block, and the lag's row and column when it is estimated, into ref (P × P).
      auto fetch = [&](const ceres::Covariance& c) {
        std::vector<double> tt(static_cast<size_t>(Pc * Pc)), tl(static_cast<size_t>(Pc));
        if (!c.GetCovarianceBlock(theta, theta, tt.data())) return false;
        for (int i = 0; i < Pc; ++i) {
          for (int j = 0; j < Pc; ++j) ref[i * P + j] = tt[i * Pc + j];
        }
        if (!estimate_lag) return true;
        if (!c.GetCovarianceBlock(theta, &lag_param, tl.data()) ||
            !c.GetCovarianceBlock(&lag_param, &lag_param, &ref[Pc * P + Pc])) {
          return false;
        }
        for (int i = 0; i < Pc; ++i) ref[i * P + Pc] = ref[Pc * P + i] = tl[i];
        return true;
      };
      ceres::Covariance covariance(co);
      bool ok = covariance.Compute(blocks, &problem) && fetch(covariance);
      if (!ok) {
        co.algorithm_type = ceres::DENSE_SVD;
        co.null_space_rank = -1;
        co.min_reciprocal_condition_number = 1e-14;
        ceres::Covariance dense(co);
        ok = dense.Compute(blocks, &problem) && fetch(dense);
      }
      for (size_t i = 0; i < ref.size(); ++i) {
        cov_white[i] = ok && std::isfinite(cov_white[i]) ? ref[i] * s2 : kNaN;
      }
    }
  }
  for (int i = 0; i < Pc; ++i) {
    const double w = cov_white[i * P + i];
    (grey ? result.physical_std_white[i] : result.std_white[i]) =
        std::isfinite(w) ? std::sqrt(std::max(0.0, w)) : kNaN;
  }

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
  if (opt.input_noise_replicates >= 2 && (delta_excited || psid_excited)) {
    std::vector<double> delta_noise(logs.size(), 0.0), psid_noise(logs.size(), 0.0);
    double worst = 0.0;
    for (size_t li = 0; li < logs.size(); ++li) {
      if (delta_excited) {
        const double spread = StdOf({&logs[li].delta});
        delta_noise[li] = DistinctNoiseStd({&logs[li].delta});
        if (spread > 0.0) worst = std::max(worst, delta_noise[li] / spread);
      }
      if (psid_excited) {
        const double spread = StdOf({&logs[li].psi_dot_des});
        psid_noise[li] = DistinctNoiseStd({&logs[li].psi_dot_des});
        if (spread > 0.0) worst = std::max(worst, psid_noise[li] / spread);
      }
    }
    if (worst > 0.01) {
      // Each replicate re-solves the final problem (same segments, weights and structure) on the
      // noisy inputs, from the main solution: the segments read the logs through `prepared`.
      const Solution estimate = save();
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
          prepared[li] = Prepare(noisy[li], result.inputs);
        }
        restore(estimate);
        ceres::Solver::Summary replicate;
        ceres::Solve(replicate_options, &problem, &replicate);
        if (!replicate.IsSolutionUsable()) continue;
        Eigen::VectorXd v(P);
        for (int i = 0; i < Pc; ++i) v(i) = theta[i];
        if (P > Pc) v(Pc) = lag_param;
        if (v.allFinite()) reps.push_back(v);
      }
      for (size_t li = 0; li < logs.size(); ++li) prepared[li] = Prepare(logs[li], result.inputs);
      restore(estimate);
      if (estimate_lag) lag_forces.Update();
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
            double& c = cov[a * P + b];
            if (std::isfinite(c)) c += add(a, b);
          }
        }
        result.input_noise_replicates = static_cast<int>(reps.size());
        result.delta_noise_std = *std::max_element(delta_noise.begin(), delta_noise.end());
        result.psid_noise_std = *std::max_element(psid_noise.begin(), psid_noise.end());
      }
    }
  }

  // Coefficients at the mean speed, with standard deviations.
  if (grey) {
    using Jet = ceres::Jet<double, 3>;
    Jet p[3], c[kNumCoefficients];
    for (int i = 0; i < 3; ++i) p[i] = Jet(theta_grey[i], i);
    PhysicalCoefficients(p, *opt.vehicle, result.vx, c);
    std::array<double, 11> values;
    for (int i = 0; i < kNumCoefficients; ++i) {
      values[i] = c[i].a;
      double var = 0;
      for (int a = 0; a < 3; ++a) {
        for (int b = 0; b < 3; ++b) var += c[i].v[a] * cov[a * P + b] * c[i].v[b];
      }
      result.std[i] = std::sqrt(std::max(0.0, var));
      result.identifiable[i] = std::isfinite(result.std[i]);
      double var_white = 0;
      for (int a = 0; a < 3; ++a) {
        for (int b = 0; b < 3; ++b) var_white += c[i].v[a] * cov_white[a * P + b] * c[i].v[b];
      }
      result.std_white[i] = std::sqrt(std::max(0.0, var_white));
      // Never below the white std, for the derived coefficients too.
      if (result.std_white[i] > result.std[i]) result.std[i] = result.std_white[i];
    }
    result.coefficients = FromArray(values.data(), result.vx);
    for (int i = 0; i < 3; ++i) {
      result.physical[i] = theta_grey[i];
      result.physical_std[i] = std::sqrt(std::max(0.0, cov[i * P + i]));
      for (int j = 0; j < 3; ++j) {
        result.physical_correlation[i][j] =
            cov[i * P + j] / std::sqrt(cov[i * P + i] * cov[j * P + j]);
      }
    }
    const char* names[] = {"Cf", "Cr", "Iz"};
    for (int i = 0; i < 3; ++i) {
      if (!std::isfinite(result.physical_std[i])) {
        result.warnings.push_back(std::string(names[i]) + " is not identifiable from these logs");
      } else if (!(result.physical_std[i] < 0.2 * std::abs(result.physical[i]))) {
        result.warnings.push_back(std::string(names[i]) +
                                  " is poorly identified (relative standard deviation above 20 %)");
      }
    }
  } else {
    result.coefficients = FromArray(theta_free.data(), result.vx);
    for (int i = 0; i < kNumCoefficients; ++i) {
      result.identifiable[i] = !fixed[i] && std::isfinite(cov[i * P + i]);
      result.std[i] = result.identifiable[i] ? std::sqrt(std::max(0.0, cov[i * P + i])) : kNaN;
      if (!fixed[i] && !result.identifiable[i]) {
        result.warnings.push_back(std::string(LateralCoefficients::kNames[i]) +
                                  " is not identifiable from these logs (rank deficiency)");
      }
      if (result.identifiable[i] && !(result.std[i] < 0.2 * std::abs(theta_free[i]))) {
        result.warnings.push_back(std::string(LateralCoefficients::kNames[i]) +
                                  " is poorly identified (relative standard deviation above 20 %)");
      }
    }
  }
  if (result.brake_lag_estimated) {
    const double var = cov[Pc * P + Pc], lag = result.inputs.brake_lag_s;
    result.brake_lag_std = std::isfinite(var) ? std::sqrt(std::max(0.0, var)) : kNaN;
    if (!std::isfinite(result.brake_lag_std)) {
      result.warnings.push_back("the brake lag is not identifiable from these logs");
    } else if (!(result.brake_lag_std < 0.2 * lag)) {
      result.warnings.push_back("the brake lag is poorly identified (" + FormatG(lag) + " +- " +
                                FormatG(result.brake_lag_std) + " s)");
    }
    if (lag >= 0.999 * kMaxBrakeLag) {
      result.warnings.push_back("the brake lag is at its upper bound (" + FormatG(kMaxBrakeLag) +
                                " s): F_bs may not be the force the car sees");
    }
  }
  // Model adequacy: residuals far above the measurement's own sample-to-sample noise are
  // structured error the model leaves (unmodelled dynamics, or filtered sensors).
  {
    std::string structured;
    for (int i = 0; i < 4; ++i) {
      std::vector<const std::vector<double>*> y;
      for (const VehicleLog& l : logs) y.push_back(&l.e[i]);
      const double floor = DistinctNoiseStd(y), spread = StdOf(y);
      result.residual_to_noise[i] = result.noise_std[i] / floor;
      if (result.residual_to_noise[i] > 3.0 && result.noise_std[i] > 1e-3 * spread) {
        structured += std::string(structured.empty() ? "" : ", ") + "e" + std::to_string(i + 1) +
                      " " + FormatG(result.residual_to_noise[i]) + "x";
      }
    }
    if (!structured.empty()) {
      result.warnings.push_back(
          "model mismatch: the residuals are well above the measurements' sample-to-sample "
          "noise (" +
          structured +
          "), so the model does not explain everything in these logs (unmodelled dynamics or "
          "filtered sensors); the stated std covers the part of the mismatch that varies over "
          "the logs, not a bias common to all of them: check the model with --validate on other "
          "logs");
    }
  }
  const Assumption2Report a2 = CheckAssumption2(result.coefficients);
  result.assumption2_holds = a2.holds;
  result.assumption2_margin = a2.margin;
  const double a24_std = result.std[kA24];
  result.assumption2_confident =
      a2.holds && std::isfinite(a24_std) && result.coefficients.a24 - 3.0 * a24_std > 0.0;
  if (!a2.holds && std::isfinite(a24_std) && result.coefficients.a24 + 2.0 * a24_std > 0.0) {
    result.warnings.push_back(
        "Assumption 2 is not established: a24 = " + FormatG(result.coefficients.a24) + " +- " +
        FormatG(a24_std) + ", its sign is not determined by these logs");
  } else if (!a2.holds) {
    result.warnings.push_back(a2.message);
  } else if (!result.assumption2_confident) {
    result.warnings.push_back(
        "Assumption 2 (a24 > 0) holds at the estimate but not with "
        "confidence: a24 - 3 std <= 0");
  }

  // Fit % by pure simulation, per log (coefficients following the logged speed as in the fit).

  auto fit = [&](const VehicleLog& l, bool is_validation, std::array<double, 2> off) {
    LogFit f;
    f.path = l.path;
    f.validation = is_validation;
    f.offsets = off;
    f.mean_speed = l.MeanSpeed();
    LateralCoefficients c = result.coefficients;
    if (grey) {
      double values[kNumCoefficients];
      PhysicalCoefficients(theta_grey.data(), *opt.vehicle, f.mean_speed, values);
      c = FromArray(values, f.mean_speed);
    }
    f.coefficients = c;
    // Estimation logs keep their estimated offsets; a validation log's own offsets (its bank,
    // crosswind) are unknown and fitted with its initial state.
    const InitialFit start =
        FitInitialState(c, l, off, result.inputs, is_validation && opt.estimate_offsets);
    f.x0 = start.x0;
    f.offsets = start.offsets;
    const auto sim = SimulateLateralModel(c, l, f.offsets, f.x0, result.inputs);
    double mean = 0;
    for (int i = 0; i < 4; ++i) {
      f.fit_percent[i] = FitPercent(l.e[i], sim[i]);
      mean += f.fit_percent[i];
    }
    f.mean_fit_percent = mean / 4;
    return f;
  };
  for (size_t li = 0; li < logs.size(); ++li)
    result.fits.push_back(fit(logs[li], false, offsets[li]));
  for (const VehicleLog& l : validation) result.fits.push_back(fit(l, true, {0.0, 0.0}));

  // AIC of the weighted least-squares fit.
  result.aic =
      num_residuals * std::log(2.0 * summary.final_cost / num_residuals) + 2.0 * result.parameters;
  result.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace bstune

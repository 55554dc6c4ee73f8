// Internal: the residuals of the multiple-shooting problem (stage 3 of identification) — a
// segment's measurement and continuity residuals on any scalar type, and the Ceres cost functions
// around them (automatic differentiation of θ, the segment's start and the offsets; the next
// segment's start and the brake lag added by hand).
#pragma once

#include <ceres/ceres.h>

#include <algorithm>
#include <array>
#include <memory>
#include <vector>

#include "prepared.h"

namespace bstune::identify_internal {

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

inline double Scalar(double v) { return v; }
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

// The residuals of a segment: 4 per sample, and 4 continuity residuals or the last sample's 4.
inline int NumResiduals(const SegmentSpec& s) { return 4 * static_cast<int>(s.k1 - s.k0) + 4; }

// A state beyond this (SI: m, m/s, rad, rad/s; a log holds at most 1e3) is a diverging
// simulation.
inline constexpr double kDivergedState = 1e8;
template <class T>
bool Finite(const T* x) {
  for (int i = 0; i < 4; ++i) {
    using std::abs;
    if (!(abs(Scalar(x[i])) < kDivergedState)) return false;
  }
  return true;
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
  T c[kNumCoefficients], ref[kNumCoefficients] = {};  // ref: free mode only
  if (s.mode == IdentifyMode::kFree) {
    for (int i = 0; i < kNumCoefficients; ++i) c[i] = ref[i] = theta[i];
  }
  T x[4] = {x0[0], x0[1], x0[2], x0[3]};
  int j = 0;
  // The trial point's model diverges: each remaining residual as large as a state at the bound
  // would give (the step is rejected as any worse one), never inf or NaN for Ceres to report.
  auto diverged = [&] {
    for (const int total = NumResiduals(s); j < total; ++j) {
      r[j] = T(kDivergedState * (*s.inv_sigma)[j % 4]);
    }
  };
  const size_t last = s.has_next ? s.k1 : s.k1 + 1;  // samples with a measurement residual
  for (size_t k = s.k0; k < last; ++k) {
    if (!Finite(x)) return diverged();
    for (int i = 0; i < 4; ++i) {
      r[j++] = Robust(T((x[i] - L.e[i][k]) * (*s.inv_sigma)[i]), s.huber);
    }
    if (k < s.k1) {
      if (s.mode == IdentifyMode::kGreyBox) {
        LateralCoefficientsOf(theta[0], theta[1], theta[2], s.vehicle->m, s.vehicle->lf,
                              s.vehicle->lr, s.vehicle->tw, p.vx_mid[k], c);
      } else if (s.vx_ref > 0.0) {
        LateralCoefficientsAtSpeed(ref, s.vx_ref, p.vx_mid[k], c);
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
    if (!Finite(x)) return diverged();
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

}  // namespace bstune::identify_internal

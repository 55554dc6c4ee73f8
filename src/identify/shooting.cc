#include "shooting.h"

#include <algorithm>
#include <cmath>

namespace bstune::identify_internal {

Shooting::Shooting(const std::vector<VehicleLog>& logs_in, const IdentifyOptions& opt,
                   const Excitation& excitation, double vx, bool estimate_lag_in,
                   const ModelInputs& inputs, const InitialGuess& guess)
    : logs(&logs_in),
      options(&opt),
      grey(opt.mode == IdentifyMode::kGreyBox),
      estimate_lag(estimate_lag_in),
      Pc(grey ? 3 : kNumCoefficients),
      theta_free(guess.theta_free),
      theta_grey(guess.theta_grey),
      lag(inputs.brake_lag_s),
      offsets(guess.offsets) {
  const IdentifyOptions& options = opt;
  const std::vector<VehicleLog>& logs = logs_in;
  prepared.reserve(logs.size());
  for (const VehicleLog& l : logs) {
    prepared.push_back(identify_internal::Prepare(l, inputs));
    max_step = std::max(max_step, (l.t.back() - l.t.front()) / (l.size() - 1));
  }
  lag_forces = std::make_unique<BrakeLagForces>(&prepared, &lag);
  x0s.resize(logs.size());
  // Weights: pass 1 scales each output by its spread over the logs; pass 2 by the RMS of its own
  // residuals after pass 1 (maximum likelihood with an unknown variance per output), which also
  // covers correlated sensor errors and model mismatch that a noise estimate would miss.
  for (int i = 0; i < 4; ++i) {
    std::vector<const std::vector<double>*> s;
    for (const VehicleLog& l : logs) s.push_back(&l.e[i]);
    inv_sigma[i] = 1.0 / std::max(StdOf(s), 1e-12);
  }
  for (size_t li = 0; li < logs.size(); ++li) {
    const VehicleLog& l = logs[li];
    total_samples += l.size();
    const double dt = (l.t.back() - l.t.front()) / (l.size() - 1);
    const size_t M = std::max<size_t>(2, static_cast<size_t>(std::llround(options.segment_s / dt)));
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
      s.mode = options.mode;
      s.vehicle = options.vehicle ? &*options.vehicle : nullptr;
      s.inv_sigma = &inv_sigma;
      s.continuity_weight = options.continuity_weight;
      s.huber = options.huber ? options.huber_scale : 0.0;
      s.vx_ref = !grey && options.follow_speed ? vx : 0.0;
      seg.log = li;
      seg.index = j;
      seg.cluster =
          first_cluster + static_cast<int>((l.t[starts[j]] - l.t.front()) / options.cluster_s);
      num_clusters = std::max(num_clusters, seg.cluster + 1);
      segments.push_back(seg);
    }
  }
  if (!grey) {
    fixed[kBd2] = fixed[kBd4] = !excitation.delta;
    fixed[kBw2] = fixed[kBw4] = !excitation.psid;
    fixed[kBF4] = !excitation.force;
  }
  if (!options.estimate_offsets) {
    for (auto& o : offsets) o = {0.0, 0.0};
  }
}

void Shooting::Restore(const Solution& s) {
  theta_free = s.free;
  theta_grey = s.grey;
  x0s = s.x0s;
  offsets = s.offsets;
  lag = s.lag;
}

ceres::Problem::Options Shooting::ProblemOptions() {
  ceres::Problem::Options po;
  po.evaluation_callback = estimate_lag ? lag_forces.get() : nullptr;
  return po;
}

int Shooting::Build(ceres::Problem* problem, const std::vector<bool>& use, bool linked,
                    std::vector<ceres::ResidualBlockId>* ids, std::vector<const Segment*>* order) {
  int n = 0;
  for (size_t b = 0; b < segments.size(); ++b) {
    if (!use[b]) continue;
    Segment seg = segments[b];
    if (!linked) seg.spec.has_next = false;
    double* lag_block = estimate_lag ? &lag : nullptr;
    const int nr = NumResiduals(seg.spec);
    n += nr;
    double* x_next = seg.spec.has_next ? x0s[seg.log][seg.index + 1].data() : nullptr;
    double* x0 = x0s[seg.log][seg.index].data();
    double* off = offsets[seg.log].data();
    ceres::ResidualBlockId id;
    if (grey) {
      id = AddSegment<3>(problem, seg.spec, nr, theta(), x0, off, x_next, lag_block);
    } else {
      id = AddSegment<kNumCoefficients>(problem, seg.spec, nr, theta(), x0, off, x_next, lag_block);
    }
    if (ids) ids->push_back(id);
    if (order) order->push_back(&segments[b]);
  }
  for (size_t li = 0; li < logs->size(); ++li) {
    if (!options->estimate_offsets && problem->HasParameterBlock(offsets[li].data())) {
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
      problem->SetManifold(theta(), new ceres::SubsetManifold(kNumCoefficients, constant));
    }
  } else {
    for (int i = 0; i < 3; ++i) {
      problem->SetParameterLowerBound(theta(), i, 1e-3 * theta_grey[i]);
      problem->SetParameterUpperBound(theta(), i, 1e3 * theta_grey[i]);
    }
  }
  if (estimate_lag) {
    problem->SetParameterLowerBound(&lag, 0, 0.0);
    problem->SetParameterUpperBound(&lag, 0, kMaxBrakeLag);
  }
  return n;
}

void Shooting::Prepare(const std::vector<VehicleLog>& logs_in, const ModelInputs& inputs) {
  for (size_t li = 0; li < logs_in.size(); ++li) {
    prepared[li] = identify_internal::Prepare(logs_in[li], inputs);
  }
}

ceres::Solver::Options SolverOptions(const IdentifyOptions& opt) {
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
  return so;
}

std::array<double, 4> ResidualRms(const Shooting& s, const std::vector<const Segment*>& order) {
  std::array<double, 4> sq{}, count{};
  const std::array<double, 4> unit = {1.0, 1.0, 1.0, 1.0};
  std::vector<double> r;
  for (const Segment* seg : order) {
    SegmentSpec one = seg->spec;
    one.inv_sigma = &unit;
    one.huber = 0.0;
    one.has_next = false;  // measurement residuals only
    one.k1 = seg->spec.has_next ? seg->spec.k1 - 1 : seg->spec.k1;
    r.resize(static_cast<size_t>(4 * (one.k1 - one.k0 + 1)));
    SegmentResiduals<double>(one, s.theta(), s.x0s[seg->log][seg->index].data(),
                             s.offsets[seg->log].data(), nullptr, r.data());
    for (size_t k = 0; k < r.size(); ++k) {
      sq[k % 4] += r[k] * r[k];
      count[k % 4] += 1;
    }
  }
  std::array<double, 4> rms{};
  for (int i = 0; i < 4; ++i) rms[i] = std::sqrt(sq[i] / std::max(1.0, count[i]));
  return rms;
}

int WeightingPass(Shooting* s, const ceres::Solver::Options& so,
                  const std::array<bool, kNumLogInputs>& choose, IdentifiedModel* model) {
  ceres::Solver::Summary summary;
  int first_iterations = 0;
  // Pass 1 only has to get the weights right: a looser tolerance, and on long logs a subset of
  // the segments spread over every log (at most kWeightingSamples samples), each on its own.
  constexpr size_t kWeightingSamples = 12000;
  const size_t stride =
      std::max<size_t>(1, (s->total_samples + kWeightingSamples - 1) / kWeightingSamples);
  std::vector<bool> use(s->segments.size());
  for (size_t b = 0; b < s->segments.size(); ++b) use[b] = b % stride == 0;
  std::vector<const Segment*> order;
  ceres::Solver::Options first = so;
  first.function_tolerance = 1e-8;
  first.parameter_tolerance = 1e-8;
  {
    ceres::Problem problem(s->ProblemOptions());
    s->Build(&problem, use, stride == 1, nullptr, &order);
    ceres::Solve(first, &problem, &summary);
    first_iterations = static_cast<int>(summary.iterations.size());
  }
  // A lag below the sample period: RK4 cannot resolve it (the model with a vanishing lag is
  // not the model without one), so the model without lag is fitted too, from the same point
  // and with the same weights, and kept when it fits at least as well.
  if (s->estimate_lag && s->lag < s->max_step) {
    const Solution with_lag = s->Save();
    const double lag_cost = summary.final_cost;
    s->estimate_lag = false;
    model->inputs.brake_lag_s = 0.0;
    for (Prepared& p : s->prepared) ApplyBrakeLag(&p, 0.0, false);
    ceres::Problem problem(s->ProblemOptions());
    order.clear();
    s->Build(&problem, use, stride == 1, nullptr, &order);
    ceres::Solver::Summary without;
    ceres::Solve(first, &problem, &without);
    if (without.final_cost <= lag_cost) {
      summary = without;
      first_iterations += static_cast<int>(without.iterations.size());
      model->brake_lag_note =
          "estimated below the sample period; the model without lag fits at least as well "
          "and was kept";
    } else {
      s->Restore(with_lag);
      model->inputs.brake_lag_s = s->lag;
      s->estimate_lag = true;
    }
  }
  if (s->estimate_lag) s->lag_forces->Update();  // the forces at the solution, for the RMS below

  // Per-output residual RMS of the used segments: the weights.
  auto set_weights = [&] {
    const std::array<double, 4> rms = ResidualRms(*s, order);
    for (int i = 0; i < 4; ++i) {
      model->noise_std[i] = std::max(rms[i], 1e-6 / s->inv_sigma[i]);
    }
    for (int i = 0; i < 4; ++i) s->inv_sigma[i] = 1.0 / model->noise_std[i];
  };
  set_weights();

  // The intersample behaviour, with these weights; set again from a winner that is not the start.
  if (std::find(choose.begin(), choose.end(), true) != choose.end()) {
    const int parameters = static_cast<int>(summary.num_effective_parameters);
    if (ChooseIntersample(s, first, use, stride == 1, choose, parameters, &order, &first_iterations,
                          model)) {
      set_weights();
    }
  }
  return first_iterations;
}

}  // namespace bstune::identify_internal

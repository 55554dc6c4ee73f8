// The intersample behaviour of the logged inputs: names, and the choice among them by AIC (run
// inside the weighting pass, shooting.cc).
#include <algorithm>
#include <cmath>
#include <limits>

#include "shooting.h"

namespace bstune {

const char* ToString(Intersample i) {
  switch (i) {
    case Intersample::kZoh:
      return "zoh";
    case Intersample::kFoh:
      return "foh";
    case Intersample::kCubic:
      return "cubic";
    case Intersample::kAuto:
      return "auto";
  }
  return "?";
}

bool IntersampleFromString(std::string_view text, Intersample* out) {
  for (Intersample i :
       {Intersample::kZoh, Intersample::kFoh, Intersample::kCubic, Intersample::kAuto}) {
    if (text == ToString(i)) {
      *out = i;
      return true;
    }
  }
  return false;
}

namespace identify_internal {

namespace {
constexpr double kAicTie = 2.0;
constexpr int kChoiceIterations = 10;
}  // namespace

bool ChooseIntersample(Shooting* s, const ceres::Solver::Options& options,
                       const std::vector<bool>& use, bool linked,
                       const std::array<bool, kNumLogInputs>& choose, int parameters,
                       std::vector<const Segment*>* order, int* iterations,
                       IdentifiedModel* model) {
  // Every candidate (the start's too) is fitted with the same weights from the best so far and
  // compared by the final pass's AIC; within kAicTie (Burnham & Anderson's ΔAIC < 2) two are
  // not told apart, so the start stays unless another is clearly better, and then its
  // weighting-pass solution is restored: a choice that stays changes nothing.
  const Solution start = s->Save();
  const std::array<Intersample, kNumLogInputs> first_choice = model->inputs.intersample;
  std::array<Intersample, kNumLogInputs> best = first_choice;
  double best_aic = std::numeric_limits<double>::infinity();
  Solution best_solution = start;
  ModelInputs inputs = model->inputs;
  ceres::Solver::Options choice = options;
  choice.function_tolerance = 1e-6;  // the AIC to 0.1 over 10⁵ residuals: ample for a 2 margin
  choice.parameter_tolerance = 1e-6;
  // Each candidate from the same start for the same budget (a fair comparison; the winner's
  // final pass converges): warm-started, the shipped logs' candidates converge in 2 or 3.
  choice.max_num_iterations = std::min(options.max_num_iterations, kChoiceIterations);
  auto fit = [&](const std::array<Intersample, kNumLogInputs>& candidate) {
    s->Restore(best_solution);
    inputs.intersample = candidate;
    inputs.brake_lag_s = s->lag;
    s->Prepare(*s->logs, inputs);
    ceres::Problem problem(s->ProblemOptions());
    order->clear();
    const int n = s->Build(&problem, use, linked, nullptr, order);
    ceres::Solver::Summary trial;
    ceres::Solve(choice, &problem, &trial);
    *iterations += static_cast<int>(trial.iterations.size());
    const double aic = n * std::log(2.0 * trial.final_cost / n) + 2.0 * parameters;
    model->intersample_candidates.push_back({candidate, aic});
    if (aic < best_aic - kAicTie) {
      best = candidate;
      best_aic = aic;
      best_solution = s->Save();
    }
  };
  fit(first_choice);
  for (int i = 0; i < kNumLogInputs; ++i) {
    if (!choose[i]) continue;
    const std::array<Intersample, kNumLogInputs> base = best;
    for (Intersample how : {Intersample::kZoh, Intersample::kFoh, Intersample::kCubic}) {
      if (how == base[i]) continue;
      std::array<Intersample, kNumLogInputs> candidate = base;
      candidate[i] = how;
      fit(candidate);
    }
  }
  const bool changed = best != first_choice;
  s->Restore(changed ? best_solution : start);
  model->inputs.intersample = best;
  inputs.intersample = best;
  inputs.brake_lag_s = s->lag;
  s->Prepare(*s->logs, inputs);
  if (s->estimate_lag) s->lag_forces->Update();
  return changed;
}

}  // namespace identify_internal
}  // namespace bstune

// Internal: the multiple-shooting problem of identification (stage 3) — its parameter blocks
// (θ: the 11 coefficients or C_f, C_r, I_z; the brake lag; each segment's initial state; each
// log's offsets), its segments and their weights, and how a Ceres problem is built from them.
#pragma once

#include <ceres/ceres.h>

#include <array>
#include <memory>
#include <vector>

#include "excitation.h"
#include "residuals.h"

namespace bstune::identify_internal {

inline constexpr double kMaxBrakeLag = 2.0;  // upper bound of an estimated brake lag [s]

/// The starting point of the solve (stage 2, initial_guess.cc).
struct InitialGuess {
  std::array<double, kNumCoefficients> theta_free{};
  std::array<double, 3> theta_grey{};  ///< C_f, C_r, I_z
  std::vector<std::array<double, 2>> offsets;
};

struct Segment {
  SegmentSpec spec;
  size_t log, index;
  int cluster;  // uncertainty cluster: consecutive segments spanning >= cluster_s
};

/// Everything a solve changes, to try something (the model without lag, a replicate) and go
/// back.
struct Solution {
  std::array<double, kNumCoefficients> free;
  std::array<double, 3> grey;
  std::vector<std::vector<std::array<double, 4>>> x0s;
  std::vector<std::array<double, 2>> offsets;
  double lag;
};

/// The problem's state. Segments point into it (its prepared logs, its weights): it is neither
/// copied nor moved.
struct Shooting {
  /// Prepares the logs with `inputs`, cuts them into segments, sets the initial segment states
  /// to the measured ones and the weights to each output's spread (the weighting pass's).
  Shooting(const std::vector<VehicleLog>& logs, const IdentifyOptions& options,
           const Excitation& excitation, double vx, bool estimate_lag, const ModelInputs& inputs,
           const InitialGuess& guess);
  Shooting(const Shooting&) = delete;
  Shooting& operator=(const Shooting&) = delete;

  const std::vector<VehicleLog>* logs;
  const IdentifyOptions* options;
  bool grey;
  bool estimate_lag;  ///< the lag is a parameter (may be dropped by the weighting pass)
  int Pc;             ///< coefficients in θ (3 or 11)
  /// All of θ in the covariance: the coefficients and, when estimated, the lag.
  int P() const { return Pc + (estimate_lag ? 1 : 0); }

  std::array<double, kNumCoefficients> theta_free{};
  std::array<double, 3> theta_grey{};
  double lag = 0.0;  ///< θ[Pc] of the covariance when estimated
  std::vector<std::vector<std::array<double, 4>>> x0s;
  std::vector<std::array<double, 2>> offsets;
  std::vector<Prepared> prepared;
  double max_step = 0.0;  ///< the longest mean sample period of the logs
  std::unique_ptr<BrakeLagForces> lag_forces;
  std::array<double, 4> inv_sigma{};  ///< the weights of the outputs
  std::vector<Segment> segments;
  int num_clusters = 0;
  size_t total_samples = 0;
  std::array<bool, kNumCoefficients> fixed{};  ///< free mode: coefficients held (not excited)

  double* theta() { return grey ? theta_grey.data() : theta_free.data(); }
  const double* theta() const { return grey ? theta_grey.data() : theta_free.data(); }
  Solution Save() const { return Solution{theta_free, theta_grey, x0s, offsets, lag}; }
  void Restore(const Solution& s);
  /// With the lag estimated, Ceres updates the forces before each evaluation.
  ceres::Problem::Options ProblemOptions();
  /// Adds the segments `use` selects to `problem`; `linked` = false cuts every segment loose from
  /// its successor (the weighting pass on a subset). Returns the number of residuals.
  int Build(ceres::Problem* problem, const std::vector<bool>& use, bool linked,
            std::vector<ceres::ResidualBlockId>* ids, std::vector<const Segment*>* order);
  /// Each log prepared again with `inputs` (another realisation of an input, or the logs).
  void Prepare(const std::vector<VehicleLog>& logs, const ModelInputs& inputs);
};

/// Stage 2, the starting point: an equation-error least-squares fit (ė₂, ė₄ by central
/// differences regressed on states and inputs; no user guess); in free mode the vehicle's values
/// for what the data cannot identify and, with a vehicle, the grey-box estimate as the start (its
/// brake lag replaces *brake_lag when the lag is estimated); in grey-box mode C_f, C_r, I_z from
/// the equation-error coefficients.
InitialGuess MakeInitialGuess(const std::vector<VehicleLog>& logs, const IdentifyOptions& options,
                              const Excitation& excitation, double vx, bool estimate_lag,
                              double* brake_lag);

/// The solver options of every solve.
ceres::Solver::Options SolverOptions(const IdentifyOptions& options);

/// Pass 1: the weights. Solves on (at most 12 000 samples of) the logs with a looser tolerance,
/// compares a lag estimated below the sample period with the model without lag, sets each
/// output's weight to 1 / the RMS of its residuals (model->noise_std), and chooses the
/// intersample behaviour of each input `choose` names (model->inputs.intersample holds the
/// start: it and each other behaviour of one input at a time are fitted with those weights from
/// the best so far, and the lowest AIC of the weighted fit is kept unless within 2 of the
/// earlier best; model->intersample_candidates lists them; the weights are set again from the
/// winner when it is not the start). Returns the iterations.
int WeightingPass(Shooting* shooting, const ceres::Solver::Options& options,
                  const std::array<bool, kNumLogInputs>& choose, IdentifiedModel* model);

/// Per-output RMS of the measurement residuals of the segments `order` lists, unweighted.
std::array<double, 4> ResidualRms(const Shooting& s, const std::vector<const Segment*>& order);

/// The weighting pass's intersample choice (intersample.cc): model->inputs.intersample holds
/// the start; it and each other behaviour of one input `choose` names are fitted (with
/// `options`, on the segments `use` selects, `linked` or each on its own) from the best so far
/// for at most 10 iterations and compared by the weighted fit's AIC (`parameters` in it); a
/// candidate wins only by more than 2. The winner is left in `s` (its logs prepared, the start's
/// solution when it stays), in model->inputs.intersample, and every candidate in
/// model->intersample_candidates; `order` holds the segments built, `iterations` grows by the
/// solves'. Returns whether the winner is not the start (its weights are then to be set again).
bool ChooseIntersample(Shooting* s, const ceres::Solver::Options& options,
                       const std::vector<bool>& use, bool linked,
                       const std::array<bool, kNumLogInputs>& choose, int parameters,
                       std::vector<const Segment*>* order, int* iterations, IdentifiedModel* model);

}  // namespace bstune::identify_internal

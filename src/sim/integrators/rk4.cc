// The continuous mode's fixed-step RK4 (closed_loop.h): `substeps` classical steps per controller
// period, each sample recorded with the right-hand side there, which is the next step's first
// stage.
#include "bstune/sim/rk4.h"

#include "closed_loop.h"

namespace bstune::sim_internal {

void IntegrateRk4(const ClosedLoop& loop, int substeps, double* x, ContinuousScratch* scratch,
                  RunResult* result) {
  const double T = loop.period_s;
  const double h = T / substeps;
  ContinuousScratch& s = *scratch;
  for (int k = 0; k < loop.num_samples; ++k) {
    const double t = k * T;
    if (!loop.record(k, x, s.k1.data())) break;
    if (k + 1 == loop.num_samples) break;
    for (int j = 0; j < substeps; ++j) {
      const double ts = t + j * h;
      // Stage 0 of the first sub-step was evaluated for the record (k1 holds it).
      Rk4Step(
          loop.m, h, x, s.k1.data(), s.k2.data(), s.k3.data(), s.k4.data(), s.tmp.data(),
          [&](int stage, const double* xs, double* dx) {
            loop.rhs(stage == 0 ? ts : (stage == 3 ? ts + h : ts + 0.5 * h), xs, dx);
          },
          /*k1_ready=*/j == 0);
      result->rhs_evaluations += j == 0 ? 3 : 4;
    }
    if (!AllFiniteWithin(x, loop.m, loop.state_limit)) {
      result->status = RunStatus::kDiverged;
      result->reason = "state not finite or beyond divergence.state_limit";
      break;
    }
  }
}

}  // namespace bstune::sim_internal

// Internal: a log prepared for integrating eq. (83) between its samples, and that integration
// (one RK4 step on any scalar type; a pure simulation).
#pragma once

#include <array>
#include <vector>

#include "bstune/identify/identify.h"
#include "bstune/sim/rk4.h"

namespace bstune::identify_internal {

constexpr int kNumCoefficients = LateralCoefficients::kCount;
using Coefficient = LateralCoefficients::Index;
using enum LateralCoefficients::Index;

// A log prepared for integration: each input at every interval's start, midpoint and end, as
// its intersample behaviour says (held: the start's value throughout).
struct Prepared {
  const VehicleLog* log;
  // psid: ψ̇_des as the model sees it (see ModelInputs), at the samples
  std::vector<double> dt, psid, vx_mid;
  std::vector<double> delta_mid, delta_end, psid_mid, psid_end;
  // F_bs as applied: the command (between samples as its intersample behaviour says) through
  // the brake lag, at each interval's start, midpoint and end; dF_*: their derivatives with
  // respect to the lag (when it is estimated).
  Intersample force = Intersample::kZoh;
  std::vector<double> F_start, F_mid, F_end;
  std::vector<double> dF_start, dF_mid, dF_end;
};

/// in.psid_average_s > 0: ψ̇_des enters as its moving average over that window, infinite: as the
/// log's mean. (A straight road's logged ψ̇_des is camera noise; fed to the model as it is, it
/// would drive e₂ and e₄ through b_w2, b_w4 with an input the vehicle never had — an
/// errors-in-variables bias.)
Prepared Prepare(const VehicleLog& log, const ModelInputs& in);

/// The applied brake force for a first-order lag tau [s], exact for the command between samples
/// as p->force says (held: over half of step k the force's distance to the command decays by
/// g = exp(−h/(2 tau)); linear or cubic: the command is the polynomial of degree ≤ 2 through
/// its start, midpoint and end, whose lagged response is exact). tau = 0: the command itself.
/// With `derivative`, also d/d tau of each value.
void ApplyBrakeLag(Prepared* p, double tau, bool derivative);

/// One RK4 step of eq. (83) (LateralErrorRhs, with the per-log offsets on rows 2 and 4) from
/// sample k to k + 1; F: the applied brake force at the step's start, midpoint and end.
template <class T, class U>
void Step(const Prepared& p, size_t k, const T* c, const T* off, const U (&F)[3], T* x) {
  T k1[4], k2[4], k3[4], k4[4], tmp[4];
  Rk4Step(4, p.dt[k], x, k1, k2, k3, k4, tmp, [&](int stage, const T* xs, T* dx) {
    switch (stage) {
      case 0:
        LateralErrorRhs(c, xs, p.log->delta[k], p.psid[k], F[0], dx, off[0], off[1]);
        break;
      case 1:
      case 2:
        LateralErrorRhs(c, xs, p.delta_mid[k], p.psid_mid[k], F[1], dx, off[0], off[1]);
        break;
      default:
        LateralErrorRhs(c, xs, p.delta_end[k], p.psid_end[k], F[2], dx, off[0], off[1]);
    }
  });
}

/// Pure simulation over samples begin … end of a prepared log from the state x0 at `begin`:
/// the state at `end`, and (if given) every state from begin to end appended to `trajectory`.
std::array<double, 4> SimulatePreparedRange(const Prepared& p, const LateralCoefficients& lc,
                                            std::array<double, 2> offsets,
                                            const std::array<double, 4>& x0, bool follow_speed,
                                            size_t begin, size_t end,
                                            std::array<std::vector<double>, 4>* trajectory);

/// Pure simulation over a prepared log (SimulateLateralModel without preparing the log again).
std::array<std::vector<double>, 4> SimulatePrepared(const Prepared& p,
                                                    const LateralCoefficients& lc,
                                                    std::array<double, 2> offsets,
                                                    const std::array<double, 4>& x0,
                                                    bool follow_speed);

}  // namespace bstune::identify_internal

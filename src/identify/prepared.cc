#include "prepared.h"

#include <cmath>

namespace bstune::identify_internal {

namespace {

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

}  // namespace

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

std::array<double, 4> SimulatePreparedRange(const Prepared& p, const LateralCoefficients& lc,
                                            std::array<double, 2> offsets,
                                            const std::array<double, 4>& x0, bool follow_speed,
                                            size_t begin, size_t end,
                                            std::array<std::vector<double>, 4>* trajectory) {
  const std::array<double, 11> ref = lc.Values();
  std::array<double, 11> c = ref;
  follow_speed = follow_speed && lc.vx > 0.0;
  double x[4] = {x0[0], x0[1], x0[2], x0[3]};
  for (size_t k = begin;; ++k) {
    if (trajectory) {
      for (int i = 0; i < 4; ++i) (*trajectory)[i].push_back(x[i]);
    }
    if (k >= end) break;
    if (follow_speed) LateralCoefficientsAtSpeed(ref.data(), lc.vx, p.vx_mid[k], c.data());
    const double F[3] = {p.F_start[k], p.F_mid[k], p.F_end[k]};
    Step(p, k, c.data(), offsets.data(), F, x);
  }
  return {x[0], x[1], x[2], x[3]};
}

std::array<std::vector<double>, 4> SimulatePrepared(const Prepared& p,
                                                    const LateralCoefficients& lc,
                                                    std::array<double, 2> offsets,
                                                    const std::array<double, 4>& x0,
                                                    bool follow_speed) {
  const size_t n = p.log->size();
  std::array<std::vector<double>, 4> out;
  if (n == 0) return out;
  for (auto& o : out) o.reserve(n);
  SimulatePreparedRange(p, lc, offsets, x0, follow_speed, 0, n - 1, &out);
  return out;
}

}  // namespace bstune::identify_internal

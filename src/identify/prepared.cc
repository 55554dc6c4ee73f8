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

// The input's value at the midpoint and the end of interval k, as `how` says it behaved.
void Between(const std::vector<double>& u, size_t k, Intersample how, double* mid, double* end) {
  switch (how) {
    case Intersample::kZoh:
      *mid = *end = u[k];
      return;
    case Intersample::kFoh:
      *mid = 0.5 * (u[k] + u[k + 1]);
      *end = u[k + 1];
      return;
    default:
      *mid = Midpoint(u, k);
      *end = u[k + 1];
  }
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
    if (p->force != Intersample::kZoh) {
      // The command between samples: u(s) = c + b s + q s² through u(0), u(h/2), u(h).
      const double h = p->dt[k];
      double um, ue;
      Between(cmd, k, p->force, &um, &ue);
      const double q = 2.0 * (ue - 2.0 * um + c) / (h * h);
      const double b = (ue - c) / h - q * h;
      if (!(tau > 0.0)) {
        p->F_start[k] = c;
        p->F_mid[k] = um;
        p->F_end[k] = applied = ue;
        continue;
      }
      // τ ẏ = u − y: y(s) = P(s) + (y(0) − P(0)) e^(−s/τ), P = u − τ u' + τ² u''.
      auto P = [&](double s) {
        return c + b * s + q * s * s - tau * (b + 2.0 * q * s) + 2.0 * tau * tau * q;
      };
      auto dP = [&](double s) { return -(b + 2.0 * q * s) + 4.0 * tau * q; };
      const double g = std::exp(-0.5 * h / tau), g2 = g * g;
      const double e0 = applied - P(0.0), de0 = d_applied - dP(0.0);
      p->F_start[k] = applied;
      p->F_mid[k] = P(0.5 * h) + e0 * g;
      const double next = P(h) + e0 * g2;
      if (derivative) {
        p->dF_start[k] = d_applied;
        p->dF_mid[k] = dP(0.5 * h) + de0 * g + e0 * g * 0.5 * h / (tau * tau);
        d_applied = dP(h) + de0 * g2 + e0 * g2 * h / (tau * tau);
        p->dF_end[k] = d_applied;
      }
      p->F_end[k] = applied = next;
      continue;
    }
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
  const Intersample delta_how = in.For(log, LogInput::kDelta);
  const Intersample psid_how = in.For(log, LogInput::kPsid);
  p.force = in.For(log, LogInput::kForce);
  const size_t steps = n > 0 ? n - 1 : 0;
  for (auto* v : {&p.dt, &p.vx_mid, &p.delta_mid, &p.delta_end, &p.psid_mid, &p.psid_end}) {
    v->resize(steps);
  }
  for (size_t k = 0; k < steps; ++k) {
    p.dt[k] = log.t[k + 1] - log.t[k];
    Between(log.delta, k, delta_how, &p.delta_mid[k], &p.delta_end[k]);
    Between(p.psid, k, psid_how, &p.psid_mid[k], &p.psid_end[k]);
    p.vx_mid[k] = 0.5 * (log.vx[k] + log.vx[k + 1]);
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

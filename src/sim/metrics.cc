#include "bstune/sim/metrics.h"

#include <algorithm>
#include <cmath>

#include "bstune/sim/trace.h"

namespace bstune {

void MetricsAccumulator::Add(const MetricsSample& s) {
  if (s.t >= options_.z2_after_s && std::isfinite(s.z2)) {
    ++n_z2_;
    z2_max_ = std::max(z2_max_, std::abs(s.z2));
  }
  if (s.t < options_.window_start_s || s.t > options_.window_end_s) return;
  ++n_;
  e1_max_ = std::max(e1_max_, std::abs(s.e1));
  e1_sq_ += s.e1 * s.e1;
  u_sq_int_ += s.u * s.u * s.hold_s;
  u_sq_ += s.u * s.u;
  u_max_ = std::max(u_max_, std::abs(s.u));
  if (have_last_) u_tv_ += std::abs(s.u - u_last_);
  if (!have_last_) t_first_ = s.t;
  t_last_ = s.t;
  u_last_ = s.u;
  have_last_ = true;
  if (s.u <= options_.u_min || s.u >= options_.u_max) ++n_sat_;
  if (std::isfinite(s.x3)) {
    ++n_x3_;
    x3_max_ = std::max(x3_max_, std::abs(s.x3));
  }
  if (std::abs(s.e1) > options_.offset_limit) beyond_s_ += s.hold_s;
  if (std::isfinite(s.speed)) {
    if (!std::isfinite(speed_first_)) speed_first_ = s.speed;
    speed_last_ = s.speed;
  }
  if (std::isfinite(s.d1) && std::isfinite(s.d1_hat)) {
    const double e = s.d1 - s.d1_hat;
    ++n_d1_;
    d1_max_ = std::max(d1_max_, std::abs(e));
    d1_sq_ += e * e;
  }
  if (std::isfinite(s.d2) && std::isfinite(s.d2_hat)) {
    const double e = s.d2 - s.d2_hat;
    ++n_d2_;
    d2_max_ = std::max(d2_max_, std::abs(e));
    d2_sq_ += e * e;
  }
}

Metrics MetricsAccumulator::Finish() const {
  Metrics m;
  m.samples = n_;
  if (n_ > 0) {
    m.e1_max_abs = e1_max_;
    m.e1_rms = std::sqrt(e1_sq_ / n_);
    m.u_integral_sq = u_sq_int_;
    m.u_rms = std::sqrt(u_sq_ / n_);
    m.u_max_abs = u_max_;
    m.u_total_variation = u_tv_;
    m.u_total_variation_per_s = t_last_ > t_first_ ? u_tv_ / (t_last_ - t_first_) : 0.0;
    m.u_saturated_fraction = static_cast<double>(n_sat_) / n_;
    m.time_beyond_offset_s = beyond_s_;
  }
  if (n_x3_ > 0) m.x3_max_abs = x3_max_;
  m.speed_lost = speed_first_ - speed_last_;
  if (n_z2_ > 0) m.z2_max_abs_after = z2_max_;
  if (n_d1_ > 0) {
    m.d1_error_max_abs = d1_max_;
    m.d1_error_rms = std::sqrt(d1_sq_ / n_d1_);
  }
  if (n_d2_ > 0) {
    m.d2_error_max_abs = d2_max_;
    m.d2_error_rms = std::sqrt(d2_sq_ / n_d2_);
  }
  return m;
}

LimitCycle MeasureLimitCycle(std::span<const double> t, std::span<const double> u, double after_s) {
  LimitCycle c;
  const size_t n = std::min(t.size(), u.size());
  size_t first = 0;
  while (first < n && !(t[first] >= after_s)) ++first;
  if (first >= n) return c;
  double lo = u[first], hi = u[first], sum = 0.0;
  for (size_t k = first; k < n; ++k) {
    lo = std::min(lo, u[k]);
    hi = std::max(hi, u[k]);
    sum += u[k];
  }
  c.mean = sum / static_cast<double>(n - first);
  c.amplitude = 0.5 * (hi - lo);
  c.frequency_hz = 0.0;
  const double span = t[n - 1] - t[first];
  if (!(c.amplitude > 0.0) || !(span > 0.0)) return c;
  // Crossings of the mean, counted once the signal has left a band of ±amplitude/10 around it.
  const double band = 0.1 * c.amplitude;
  int side = 0, crossings = 0;
  for (size_t k = first; k < n; ++k) {
    const int now = u[k] > c.mean + band ? 1 : (u[k] < c.mean - band ? -1 : 0);
    if (now != 0 && side != 0 && now != side) ++crossings;
    if (now != 0) side = now;
  }
  c.frequency_hz = crossings / (2.0 * span);
  return c;
}

void SetNoiseAmplification(std::span<const double> u_noisy, std::span<const double> u_clean,
                           Metrics* m) {
  if (u_noisy.empty() || !(m->noise_rms > 0.0)) return;
  double du_sq = 0.0;
  const size_t n = std::min(u_noisy.size(), u_clean.size());
  for (size_t k = 0; k < n; ++k) {
    const double du = u_noisy[k] - u_clean[k];
    du_sq += du * du;
  }
  m->du_rms = std::sqrt(du_sq / static_cast<double>(u_noisy.size()));
  m->noise_amplification = m->du_rms / m->noise_rms;
}

Metrics ComputeMetrics(const Trace& trace, const MetricsOptions& options, double period_s) {
  MetricsAccumulator acc(options);
  const int t = trace.Column("t"), e1 = trace.Column("e1"), u = trace.Column("u"),
            z2 = trace.Column("z2"), d1 = trace.Column("d1"), d1h = trace.Column("d1_hat"),
            d2 = trace.Column("d2"), d2h = trace.Column("d2_hat");
  const int x3 = trace.HasColumn("x3") ? trace.Column("x3") : -1;
  const int vx = trace.HasColumn("vx") ? trace.Column("vx") : -1;
  for (int k = 0; k < trace.rows(); ++k) {
    MetricsSample s;
    s.t = trace(k, t);
    s.e1 = trace(k, e1);
    s.u = trace(k, u);
    s.hold_s = k + 1 < trace.rows() ? period_s : 0.0;
    s.z2 = trace(k, z2);
    s.d1 = trace(k, d1);
    s.d1_hat = trace(k, d1h);
    s.d2 = trace(k, d2);
    s.d2_hat = trace(k, d2h);
    if (x3 >= 0) s.x3 = trace(k, x3);
    if (vx >= 0) s.speed = trace(k, vx);
    acc.Add(s);
  }
  return acc.Finish();
}

}  // namespace bstune

#include "bstune/control/gains.h"

#include <cmath>
#include <cstdio>
#include <string>

#include "bstune/control/controller_spec.h"

namespace bstune {

const char* ToString(S2dSourceKind kind) {
  switch (kind) {
    case S2dSourceKind::kModel:
      return "model";
    case S2dSourceKind::kDifference:
      return "difference";
    case S2dSourceKind::kLevant:
      return "levant";
  }
  return "?";
}

std::optional<S2dSourceKind> S2dSourceFromString(std::string_view name) {
  for (S2dSourceKind k :
       {S2dSourceKind::kModel, S2dSourceKind::kDifference, S2dSourceKind::kLevant}) {
    if (name == ToString(k)) return k;
  }
  return std::nullopt;
}

Gains Gains::AtSpeed(double v) const {
  Gains g = *this;
  g.schedule.clear();
  if (schedule.empty() || !std::isfinite(v)) return g;
  size_t i = 0;
  double f = 0.0;
  if (v >= schedule.back().speed_mps) {
    i = schedule.size() - 1;
  } else if (v > schedule.front().speed_mps) {
    while (schedule[i + 1].speed_mps < v) ++i;
    f = (v - schedule[i].speed_mps) / (schedule[i + 1].speed_mps - schedule[i].speed_mps);
  }
  const ScheduledGains& a = schedule[i];
  const ScheduledGains& b = f > 0.0 ? schedule[i + 1] : a;
  auto lerp = [f](double x, double y) { return f > 0.0 ? x + f * (y - x) : x; };
  g.sigma = a.sigma;
  for (size_t k = 0; k < g.sigma.size() && k < b.sigma.size(); ++k) {
    g.sigma[k] = lerp(a.sigma[k], b.sigma[k]);
  }
  g.k_s1 = lerp(a.k_s1, b.k_s1);
  g.k_z1 = lerp(a.k_z1, b.k_z1);
  g.k_z2 = lerp(a.k_z2, b.k_z2);
  g.eps1 = lerp(a.eps1, b.eps1);
  g.eps2 = lerp(a.eps2, b.eps2);
  return g;
}

std::optional<ConfigError> Gains::Check(int r) const {
  ControllerSpec spec;  // the proposed controller: its table holds the gains
  spec.gains = *this;
  spec.gains.schedule.clear();
  if (auto e = CheckParameters(spec, r + 1, r)) return e;
  // The schedule: increasing speeds, every point valid and every interpolated point too (the
  // Hurwitz set of σ is not convex for r ≥ 3; 16 points inside every interval).
  if (schedule.size() > kMaxSchedulePoints) {
    return ConfigError("", "schedule", "at most " + std::to_string(kMaxSchedulePoints) + " speeds");
  }
  for (size_t i = 0; i < schedule.size(); ++i) {
    const double v = schedule[i].speed_mps;
    if (!std::isfinite(v) || v <= 0.0 || (i > 0 && !(v > schedule[i - 1].speed_mps))) {
      return ConfigError("", "schedule.speed_kmh", "must be finite, > 0 and strictly increasing");
    }
    if (schedule[i].sigma.size() != sigma.size()) {
      return ConfigError("", "schedule.sigma",
                         "needs " + std::to_string(sigma.size()) + " entries at every speed");
    }
  }
  for (size_t i = 0; i < schedule.size(); ++i) {
    const int steps = i + 1 < schedule.size() ? 16 : 1;
    for (int j = 0; j < steps; ++j) {
      const double v0 = schedule[i].speed_mps;
      const double v = j == 0 ? v0 : v0 + (schedule[i + 1].speed_mps - v0) * j / steps;
      spec.gains = AtSpeed(v);
      if (auto e = CheckParameters(spec, r + 1, r)) {
        char at[64];
        std::snprintf(at, sizeof at, "%s%.6g km/h", j == 0 ? "at " : "interpolated at ", v * 3.6);
        return ConfigError("", "schedule." + e->field(), std::string(at) + ": " + e->message());
      }
    }
  }
  return std::nullopt;
}

bool Gains::IsValid(int r, std::string* error) const {
  const std::optional<ConfigError> e = Check(r);
  if (e && error) *error = e->what();
  return !e;
}

Gains PaperExampleGains() {
  Gains g;
  g.sigma = {100.0, 20.0};
  g.k_s1 = 1000.0;
  g.k_z1 = 20.0;
  g.k_z2 = 10.0;
  g.eps1 = 0.1;
  g.eps2 = 0.05;
  return g;
}

}  // namespace bstune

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

ScheduleBracket BracketSchedule(const std::vector<ScheduledGains>& s, double v) noexcept {
  size_t i = 0;
  double f = 0.0;
  if (v >= s.back().speed_mps) {
    i = s.size() - 1;
  } else if (v > s.front().speed_mps) {
    while (s[i + 1].speed_mps < v) ++i;
    f = (v - s[i].speed_mps) / (s[i + 1].speed_mps - s[i].speed_mps);
  }
  return {&s[i], f > 0.0 ? &s[i + 1] : &s[i], f};
}

Gains Gains::AtSpeed(double v) const {
  Gains g = *this;
  g.schedule.clear();
  if (schedule.empty() || !std::isfinite(v)) return g;
  const ScheduleBracket at = BracketSchedule(schedule, v);
  g.sigma = at.a->sigma;
  for (size_t k = 0; k < g.sigma.size() && k < at.b->sigma.size(); ++k)
    g.sigma[k] = at.LerpSigma(k);
  for (const ScheduledScalar& s : kScheduledScalars) g.*s.fixed = at.Lerp(s.point);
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

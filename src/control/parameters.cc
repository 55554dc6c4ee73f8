// The parameter table of every controller kind (controller_spec.h), and what reads it: the
// tuner's names, validation.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <string>
#include <vector>

#include "bstune/control/controller_spec.h"
#include "bstune/format.h"
#include "bstune/model/polynomial.h"

namespace bstune {

namespace {

using P = ParamInfo;
using Shape = ParamInfo::Shape;
using Length = ParamInfo::Length;
using Bound = ParamInfo::Bound;
constexpr S2dSourceKind kAny = S2dSourceKind::kModel;

// clang-format off
constexpr ParamInfo kBacksteppingTable[] = {
    {"sigma", "", Shape::kArray, Length::kR, 0, Bound::kHurwitz, true, true, false, kAny,
     "sigma_0 ... sigma_(r-1) of s1 = e_r + sum sigma_i e_i, eq. (16): s^r + sigma_(r-1) s^(r-1) "
     "+ ... + sigma_0 must be Hurwitz",
     [](ControllerSpec* s, int i) { return &s->gains.sigma[static_cast<size_t>(i)]; }, nullptr},
    {"k_s1", "", Shape::kScalar, Length::kOne, 0, Bound::kPositive, true, true, false, kAny,
     "rate of s1, eq. (20) [1/s]", [](ControllerSpec* s, int) { return &s->gains.k_s1; }, nullptr},
    {"k_z1", "", Shape::kScalar, Length::kOne, 0, Bound::kPositive, true, true, false, kAny,
     "super-twisting phi1 = k_z1 |z2|^(1/2) sgn z2",
     [](ControllerSpec* s, int) { return &s->gains.k_z1; }, nullptr},
    {"k_z2", "", Shape::kScalar, Length::kOne, 0, Bound::kPositive, true, true, false, kAny,
     "super-twisting d(phi2)/dt = -k_z2 sgn z2",
     [](ControllerSpec* s, int) { return &s->gains.k_z2; }, nullptr},
    {"eps1", "", Shape::kScalar, Length::kOne, 0, Bound::kPositive, true, true, false, kAny,
     "DOB time constant of d1_hat, eq. (8) [s]",
     [](ControllerSpec* s, int) { return &s->gains.eps1; }, nullptr},
    {"eps2", "", Shape::kScalar, Length::kOne, 0, Bound::kPositive, true, true, false, kAny,
     "DOB time constant of d2_hat, eq. (8) [s]",
     [](ControllerSpec* s, int) { return &s->gains.eps2; }, nullptr},
    {"tau", "s2d", Shape::kScalar, Length::kOne, 0, Bound::kNonNegative, true, false, true,
     S2dSourceKind::kDifference, "low-pass time constant of the difference source [s], 0 = none",
     [](ControllerSpec* s, int) { return &s->gains.s2d.tau; }, nullptr},
    {"L", "s2d", Shape::kScalar, Length::kOne, 0, Bound::kPositive, true, false, true,
     S2dSourceKind::kLevant, "Lipschitz constant of the Levant differentiator (bound on |s2d''|)",
     [](ControllerSpec* s, int) { return &s->gains.s2d.L; }, nullptr},
    {"lambda0", "s2d", Shape::kScalar, Length::kOne, 0, Bound::kPositive, false, false, true,
     S2dSourceKind::kLevant, "Levant sign-term gain",
     [](ControllerSpec* s, int) { return &s->gains.s2d.lambda0; }, nullptr},
    {"lambda1", "s2d", Shape::kScalar, Length::kOne, 0, Bound::kPositive, false, false, true,
     S2dSourceKind::kLevant, "Levant square-root-term gain",
     [](ControllerSpec* s, int) { return &s->gains.s2d.lambda1; }, nullptr},
    {"substeps", "s2d", Shape::kInteger, Length::kOne, 0, Bound::kSubsteps, false, false, true,
     S2dSourceKind::kLevant, "Euler sub-steps of the Levant differentiator per period",
     nullptr, [](ControllerSpec* s) { return &s->gains.s2d.substeps; }},
};

// The Kalman estimator's scales, for any kind (NaN in the spec: the scenario's own).
constexpr ParamInfo kEstimatorTable[] = {
    {"q_scale", "estimator", Shape::kScalar, Length::kOne, 0, Bound::kPositive, true, false, false,
     kAny, "the Kalman filter's process noise Q x q_scale",
     [](ControllerSpec* s, int) { return &s->estimator.q_scale; }, nullptr},
    {"r_scale", "estimator", Shape::kScalar, Length::kOne, 0, Bound::kPositive, true, false, false,
     kAny, "the Kalman filter's measurement noise R x r_scale",
     [](ControllerSpec* s, int) { return &s->estimator.r_scale; }, nullptr},
};

constexpr ParamInfo kLqrTable[] = {
    {"q_int", "", Shape::kScalar, Length::kOne, 0, Bound::kNonNegative, true, false, false, kAny,
     "weight of e0 = integral of e1", [](ControllerSpec* s, int) { return &s->baseline.lqr_q_int; },
     nullptr},
    {"q", "", Shape::kArray, Length::kN, 1, Bound::kNonNegative, true, false, false, kAny,
     "weights of e1 ... e_n",
     [](ControllerSpec* s, int i) { return &s->baseline.lqr_q[static_cast<size_t>(i)]; }, nullptr},
    {"r", "", Shape::kScalar, Length::kOne, 0, Bound::kPositive, true, false, false, kAny,
     "weight of u", [](ControllerSpec* s, int) { return &s->baseline.lqr_r; }, nullptr},
};

constexpr ParamInfo kPidTable[] = {
    {"kp", "", Shape::kScalar, Length::kOne, 0, Bound::kNonNegative, true, false, false, kAny,
     "proportional gain on e1", [](ControllerSpec* s, int) { return &s->baseline.pid_kp; },
     nullptr},
    {"ki", "", Shape::kScalar, Length::kOne, 0, Bound::kNonNegative, true, false, false, kAny,
     "integral gain on e1", [](ControllerSpec* s, int) { return &s->baseline.pid_ki; }, nullptr},
    {"kd", "", Shape::kScalar, Length::kOne, 0, Bound::kNonNegative, true, false, false, kAny,
     "derivative gain on e1 (e2 measured)",
     [](ControllerSpec* s, int) { return &s->baseline.pid_kd; }, nullptr},
};

constexpr ParamInfo kSmcTable[] = {
    {"c", "", Shape::kArray, Length::kNMinus1, 1, Bound::kFinite, true, true, false, kAny,
     "c1 ... c_(n-1) of the surface s = e_n + sum c_i e_i",
     [](ControllerSpec* s, int i) { return &s->baseline.smc_c[static_cast<size_t>(i)]; }, nullptr},
    {"k", "", Shape::kScalar, Length::kOne, 0, Bound::kPositive, true, false, false, kAny,
     "switching gain", [](ControllerSpec* s, int) { return &s->baseline.smc_k; }, nullptr},
    {"phi", "", Shape::kScalar, Length::kOne, 0, Bound::kPositive, true, false, false, kAny,
     "boundary layer", [](ControllerSpec* s, int) { return &s->baseline.smc_phi; }, nullptr},
};
// clang-format on

std::string Number(double v) { return FormatNumber(v, "%.10g"); }

// The field of a value in messages: "s2d.L", "q[1]".
std::string FieldOf(const ParamInfo& p, int i) {
  std::string f = *p.group ? std::string(p.group) + "." + p.name : std::string(p.name);
  if (p.shape == Shape::kArray) f += "[" + std::to_string(i) + "]";
  return f;
}

std::optional<ConfigError> CheckValue(const ParamInfo& p, int i, double v) {
  switch (p.bound) {
    case Bound::kFinite:
    case Bound::kHurwitz:
      if (std::isfinite(v)) return std::nullopt;
      return ConfigError("", FieldOf(p, i), "not finite");
    case Bound::kPositive:
      if (std::isfinite(v) && v > 0.0) return std::nullopt;
      return ConfigError("", FieldOf(p, i), "must be finite and > 0 (got " + Number(v) + ")");
    case Bound::kNonNegative:
      if (std::isfinite(v) && v >= 0.0) return std::nullopt;
      return ConfigError("", FieldOf(p, i), "must be finite and >= 0 (got " + Number(v) + ")");
    case Bound::kSubsteps:
      if (v >= 1 && v <= 1000) return std::nullopt;
      return ConfigError("", FieldOf(p, i), "must be in [1, 1000] (got " + Number(v) + ")");
  }
  return std::nullopt;
}

}  // namespace

const char* ToString(ControllerKind kind) {
  switch (kind) {
    case ControllerKind::kNone:
      return "none";
    case ControllerKind::kBackstepping:
      return "backstepping_dob_sta";
    case ControllerKind::kBacksteppingNoDob:
      return "backstepping_no_dob";
    case ControllerKind::kLqr:
      return "lqr";
    case ControllerKind::kPid:
      return "pid";
    case ControllerKind::kSmc:
      return "smc";
  }
  return "?";
}

namespace {
constexpr ControllerKind kKinds[] = {
    ControllerKind::kBackstepping, ControllerKind::kBacksteppingNoDob,
    ControllerKind::kLqr,          ControllerKind::kPid,
    ControllerKind::kSmc,          ControllerKind::kNone};
}  // namespace

std::optional<ControllerKind> ControllerKindFromString(std::string_view name) {
  for (ControllerKind k : kKinds) {
    if (name == ToString(k)) return k;
  }
  return std::nullopt;
}

std::string ControllerKindNames() {
  std::string names;
  for (ControllerKind k : kKinds) names += (names.empty() ? "" : ", ") + std::string(ToString(k));
  return names;
}

bool IsBackstepping(ControllerKind kind) {
  return kind == ControllerKind::kBackstepping || kind == ControllerKind::kBacksteppingNoDob;
}

bool NeedsAssumption2(ControllerKind kind) { return IsBackstepping(kind); }

std::span<const ParamInfo> EstimatorParameterTable() { return kEstimatorTable; }

std::span<const ParamInfo> ParameterTable(ControllerKind kind) {
  switch (kind) {
    case ControllerKind::kBackstepping:
    case ControllerKind::kBacksteppingNoDob:
      return kBacksteppingTable;
    case ControllerKind::kLqr:
      return kLqrTable;
    case ControllerKind::kPid:
      return kPidTable;
    case ControllerKind::kSmc:
      return kSmcTable;
    case ControllerKind::kNone:
      break;
  }
  return {};
}

const char* ParameterBlock(ControllerKind kind) {
  return IsBackstepping(kind) ? "gains" : "params";
}

int ParameterLength(const ParamInfo& p, int n, int r) {
  switch (p.length) {
    case Length::kOne:
      return 1;
    case Length::kR:
      return r;
    case Length::kN:
      return n;
    case Length::kNMinus1:
      return n - 1;
  }
  return 1;
}

namespace {

// The field of a schedule point that a gain's table entry (and element) names; null when the
// schedule holds no such gain.
double* ScheduledField(ScheduledGains* g, const ParamInfo& p, int index) {
  const std::string_view name = p.name;
  if (name == "sigma") {
    return index >= 0 && static_cast<size_t>(index) < g->sigma.size()
               ? &g->sigma[static_cast<size_t>(index)]
               : nullptr;
  }
  for (const ScheduledScalar& s : kScheduledScalars) {
    if (name == s.name) return &(g->*s.point);
  }
  return nullptr;
}

double* ScheduledField(ControllerSpec* spec, const ParamRef& ref) {
  if (static_cast<size_t>(ref.point) >= spec->gains.schedule.size()) return nullptr;
  return ScheduledField(&spec->gains.schedule[static_cast<size_t>(ref.point)], *ref.info,
                        ref.index);
}

}  // namespace

double ParamRef::Get(const ControllerSpec& spec) const {
  ControllerSpec& mutable_spec = const_cast<ControllerSpec&>(spec);  // the accessors only read here
  if (point >= 0) {
    const double* v = ScheduledField(&mutable_spec, *this);
    return v ? *v : std::numeric_limits<double>::quiet_NaN();
  }
  if (info->shape == Shape::kInteger) return *info->integer(&mutable_spec);
  return *info->field(&mutable_spec, index);
}

void ParamRef::Set(ControllerSpec* spec, double value) const {
  if (point >= 0) {
    if (double* v = ScheduledField(spec, *this)) *v = value;
    return;
  }
  if (info->shape == Shape::kInteger) {
    *info->integer(spec) = static_cast<int>(std::lround(value));
  } else {
    *info->field(spec, index) = value;
  }
}

std::vector<std::string> TunableNames(ControllerKind kind, int n, int r) {
  std::vector<std::string> names;
  for (const ParamInfo& p : ParameterTable(kind)) {
    if (!p.tunable) continue;
    if (p.shape != Shape::kArray) {
      names.emplace_back(p.name);
      continue;
    }
    const int length = ParameterLength(p, n, r);
    for (int i = 0; i < length; ++i) names.push_back(p.name + std::to_string(i + p.index_base));
  }
  return names;
}

std::optional<ParamRef> FindTunable(ControllerKind kind, std::string_view name, int n, int r) {
  if (name.starts_with(kEstimatorPrefix)) {
    for (const ParamInfo& p : kEstimatorTable) {
      if (name.substr(kEstimatorPrefix.size()) == p.name) return ParamRef{&p, 0};
    }
    return std::nullopt;
  }
  for (const ParamInfo& p : ParameterTable(kind)) {
    if (!p.tunable) continue;
    if (p.shape != Shape::kArray) {
      if (name == p.name) return ParamRef{&p, 0};
      continue;
    }
    const std::string_view prefix(p.name);
    if (name.size() <= prefix.size() || name.substr(0, prefix.size()) != prefix) continue;
    const std::string_view digits = name.substr(prefix.size());
    int k = -1;
    const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), k);
    if (ec != std::errc() || end != digits.data() + digits.size()) continue;
    const int i = k - p.index_base;
    if (i >= 0 && i < ParameterLength(p, n, r)) return ParamRef{&p, i};
  }
  return std::nullopt;
}

std::optional<ParamRef> FindTunable(ControllerKind kind, const Gains& gains, std::string_view name,
                                    int n, int r) {
  const size_t at = name.find('@');
  if (at == std::string_view::npos) return FindTunable(kind, name, n, r);
  if (!IsBackstepping(kind)) return std::nullopt;
  std::optional<ParamRef> ref = FindTunable(kind, name.substr(0, at), n, r);
  if (!ref) return std::nullopt;
  const std::string speed(name.substr(at + 1));
  char* end = nullptr;
  const double kmh = std::strtod(speed.c_str(), &end);
  if (speed.empty() || end != speed.c_str() + speed.size() || !std::isfinite(kmh)) {
    return std::nullopt;
  }
  const std::vector<ScheduledGains>& s = gains.schedule;
  for (size_t i = 0; i < s.size(); ++i) {
    if (std::abs(s[i].speed_mps * 3.6 - kmh) <= 1e-9 * std::max(1.0, kmh)) {
      ref->point = static_cast<int>(i);
      // Only asks whether the point holds this gain (the field is not written).
      if (!ScheduledField(const_cast<ScheduledGains*>(&s[i]), *ref->info, ref->index)) {
        return std::nullopt;
      }
      return ref;
    }
  }
  return std::nullopt;
}

std::optional<ConfigError> CheckParameters(const ControllerSpec& spec, int n, int r) {
  ControllerSpec& s = const_cast<ControllerSpec&>(spec);  // the accessors only read here
  for (const ParamInfo& p : kEstimatorTable) {
    const double v = *p.field(&s, 0);
    if (std::isnan(v)) continue;  // the scenario's own
    if (auto e = CheckValue(p, 0, v)) return e;
  }
  for (const ParamInfo& p : ParameterTable(spec.kind)) {
    if (p.source_specific && p.source != spec.gains.s2d.kind) continue;
    if (p.shape == Shape::kInteger) {
      if (auto e = CheckValue(p, 0, *p.integer(&s))) return e;
      continue;
    }
    const int length = ParameterLength(p, n, r);
    // σ, the only array of variable size (a vector), must have r entries.
    if (p.shape == Shape::kArray && p.length == Length::kR &&
        static_cast<int>(spec.gains.sigma.size()) != r) {
      return ConfigError("", p.name,
                         "needs r = " + std::to_string(r) + " entries " + p.name + "_0.." + p.name +
                             "_" + std::to_string(r - 1) + " (got " +
                             std::to_string(spec.gains.sigma.size()) + ")");
    }
    for (int i = 0; i < length; ++i) {
      if (auto e = CheckValue(p, i, *p.field(&s, i))) return e;
    }
    if (p.bound == Bound::kHurwitz) {
      // s^len + x[len−1] s^(len−1) + … + x[0] must be Hurwitz, eq. (16).
      std::vector<double> poly;
      for (int i = 0; i < length; ++i) poly.push_back(*p.field(&s, i));
      poly.push_back(1.0);
      const HurwitzResult h = TestHurwitz(poly);
      if (!h.hurwitz) {
        return ConfigError("", p.name,
                           "the polynomial " + PolynomialToString(poly) + " is not Hurwitz (root " +
                               Number(h.worst_root_re) + " + " + Number(h.worst_root_im) +
                               "i), eq. (16)");
      }
    }
  }
  return std::nullopt;
}

}  // namespace bstune

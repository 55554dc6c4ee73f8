#include "bstune/control/gains.h"

#include <cmath>
#include <sstream>

#include "bstune/common.h"
#include "bstune/model/polynomial.h"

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

S2dSourceKind S2dSourceFromString(const std::string& name) {
  if (name == "model") return S2dSourceKind::kModel;
  if (name == "difference") return S2dSourceKind::kDifference;
  if (name == "levant") return S2dSourceKind::kLevant;
  throw ConfigError("source: unknown s2d source '" + name +
                    "' (expected \"model\", \"difference\" or \"levant\")");
}

namespace {
bool Fail(std::string* error, const std::string& message) {
  if (error) *error = message;
  return false;
}
std::string Num(double v) {
  std::ostringstream out;
  out.precision(10);
  out << v;
  return out.str();
}
bool Positive(double v, const char* field, std::string* error) {
  if (std::isfinite(v) && v > 0.0) return true;
  return Fail(error, std::string(field) + ": must be finite and > 0 (got " + Num(v) + ")");
}
}  // namespace

bool Gains::IsValid(int r, std::string* error) const {
  if (static_cast<int>(sigma.size()) != r) {
    return Fail(error, "sigma: needs r = " + std::to_string(r) + " entries sigma_0..sigma_" +
                           std::to_string(r - 1) + " (got " + std::to_string(sigma.size()) + ")");
  }
  for (size_t i = 0; i < sigma.size(); ++i) {
    if (!std::isfinite(sigma[i])) {
      return Fail(error, "sigma[" + std::to_string(i) + "]: not finite");
    }
  }
  // s^r + σ_{r−1} s^{r−1} + … + σ₀ must be Hurwitz, eq. (16).
  std::vector<double> poly(sigma);
  poly.push_back(1.0);
  const HurwitzResult h = TestHurwitz(poly);
  if (!h.hurwitz) {
    return Fail(error, "sigma: the polynomial " + PolynomialToString(poly) +
                           " is not Hurwitz (root " + Num(h.worst_root_re) + " + " +
                           Num(h.worst_root_im) + "i), eq. (16)");
  }
  if (!Positive(k_s1, "k_s1", error)) return false;
  if (!Positive(k_z1, "k_z1", error)) return false;
  if (!Positive(k_z2, "k_z2", error)) return false;
  if (!Positive(eps1, "eps1", error)) return false;
  if (!Positive(eps2, "eps2", error)) return false;
  switch (s2d.kind) {
    case S2dSourceKind::kModel:
      break;
    case S2dSourceKind::kDifference:
      if (!std::isfinite(s2d.tau) || s2d.tau < 0.0) {
        return Fail(error, "s2d.tau: must be finite and >= 0 (got " + Num(s2d.tau) + ")");
      }
      break;
    case S2dSourceKind::kLevant:
      if (!Positive(s2d.L, "s2d.L", error)) return false;
      if (!Positive(s2d.lambda0, "s2d.lambda0", error)) return false;
      if (!Positive(s2d.lambda1, "s2d.lambda1", error)) return false;
      if (s2d.substeps < 1 || s2d.substeps > 1000) {
        return Fail(
            error, "s2d.substeps: must be in [1, 1000] (got " + std::to_string(s2d.substeps) + ")");
      }
      break;
  }
  return true;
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

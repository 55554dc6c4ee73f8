#include "bstune/model/coupled_model.h"

#include <cmath>
#include <string>

namespace bstune {

CoupledModel::CoupledModel(int n, int r, int num_w, std::vector<double> a)
    : n_(n), r_(r), num_w_(num_w), a_(std::move(a)) {
  if (r < 1) throw ConfigError("", "r", "must be >= 1 (got " + std::to_string(r) + ")");
  if (n <= r) {
    throw ConfigError("", "n",
                      "must be > r = " + std::to_string(r) + " (got " + std::to_string(n) + ")");
  }
  if (n > kMaxStates) {
    throw ConfigError("", "n",
                      "at most " + std::to_string(kMaxStates) + " states are supported (got " +
                          std::to_string(n) + ")");
  }
  if (num_w < 0 || num_w > kMaxExogenous) {
    throw ConfigError("", "w",
                      "at most " + std::to_string(kMaxExogenous) +
                          " exogenous signals are supported (got " + std::to_string(num_w) + ")");
  }
  if (static_cast<int>(a_.size()) != n - r) {
    throw ConfigError("", "a",
                      "needs n - r = " + std::to_string(n - r) +
                          " coefficients a_{r+1}..a_n (got " + std::to_string(a_.size()) + ")");
  }
  for (size_t i = 0; i < a_.size(); ++i) {
    if (!std::isfinite(a_[i])) {
      throw ConfigError("", "a",
                        "a_" + std::to_string(r + 1 + static_cast<int>(i)) + " is not finite");
    }
  }
  if (a_.back() == 0.0) {
    throw ConfigError("", "a", "a_n = a_" + std::to_string(n) + " must be nonzero (eq. (1))");
  }
}

std::optional<ConfigError> CoupledModel::CheckAssumption2() const {
  const HurwitzResult a2 = Assumption2();
  if (a2.hurwitz) return std::nullopt;
  return ConfigError(
      "", "a",
      "Assumption 2 fails: a_n s^(n-r-1) + ... + a_(r+1) = " +
          PolynomialToString(a_coefficients()) + " is not Hurwitz (root with real part " +
          std::to_string(a2.worst_root_re) + "); the internal dynamics x_b would not be bounded");
}

double CoupledModel::VirtualInput(const double* x) const {
  return VirtualInputOf(n_, r_, a_, x);  // eq. (18)
}

}  // namespace bstune

#include "bstune/model/plants.h"

#include <cmath>

namespace bstune {

std::unique_ptr<CoupledModel> MakePaperExample81(double a3, double a4) {
  return std::make_unique<CoupledModelT<PaperExample81Functions>>(
      4, 2, 0, std::vector<double>{a3, a4}, PaperExample81Functions{});
}

namespace {
void CopyChecked(const std::vector<double>& from, size_t expected, const char* field, double* to) {
  if (from.size() != expected) {
    throw ConfigError(
        "", field,
        "needs " + std::to_string(expected) + " entries (got " + std::to_string(from.size()) + ")");
  }
  for (size_t i = 0; i < from.size(); ++i) {
    if (!std::isfinite(from[i])) {
      throw ConfigError("", std::string(field) + "[" + std::to_string(i) + "]", "not finite");
    }
    to[i] = from[i];
  }
}
}  // namespace

std::unique_ptr<CoupledModel> MakeLinearCoupled(int n, int r, int num_w, std::vector<double> a,
                                                const std::vector<double>& c_r,
                                                const std::vector<double>& c_n,
                                                const std::vector<double>& b_r,
                                                const std::vector<double>& b_n, double k_r,
                                                double k_n, double g0) {
  LinearCoupledFunctions f;
  f.n = n;
  f.r = r;
  f.num_w = num_w;
  if (n > kMaxStates || r < 1 || n <= r || num_w < 0 || num_w > kMaxExogenous) {
    // Let the base class produce the precise message.
    return std::make_unique<CoupledModelT<LinearCoupledFunctions>>(n, r, num_w, std::move(a), f);
  }
  CopyChecked(c_r, static_cast<size_t>(r), "c_r", f.c_r.data());
  CopyChecked(c_n, static_cast<size_t>(n), "c_n", f.c_n.data());
  CopyChecked(b_r, static_cast<size_t>(num_w), "b_r", f.b_r.data());
  CopyChecked(b_n, static_cast<size_t>(num_w), "b_n", f.b_n.data());
  if (!std::isfinite(k_r)) throw ConfigError("", "k_r", "not finite");
  if (!std::isfinite(k_n)) throw ConfigError("", "k_n", "not finite");
  if (!std::isfinite(g0) || g0 == 0.0) {
    throw ConfigError("", "g0", "the input gain g must be finite and nonzero (eq. (1))");
  }
  f.k_r = k_r;
  f.k_n = k_n;
  f.g0 = g0;
  return std::make_unique<CoupledModelT<LinearCoupledFunctions>>(n, r, num_w, std::move(a), f);
}

}  // namespace bstune

#include "bstune/model/polynomial.h"

#include "bstune/format.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>

namespace bstune {

HurwitzResult TestHurwitz(std::span<const double> c) {
  HurwitzResult result;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (double v : c) {
    if (!std::isfinite(v)) {
      result.margin = nan;
      return result;
    }
  }
  if (c.empty() || c.back() == 0.0) {
    result.margin = nan;
    return result;
  }
  const int m = static_cast<int>(c.size()) - 1;  // degree
  if (m == 0) {  // a nonzero constant has no roots: vacuously Hurwitz
    result.hurwitz = true;
    result.margin = std::numeric_limits<double>::infinity();
    return result;
  }
  // Companion matrix of the monic polynomial s^m + (c[m-1]/c[m]) s^(m-1) + ... + c[0]/c[m].
  Eigen::MatrixXd companion = Eigen::MatrixXd::Zero(m, m);
  for (int i = 1; i < m; ++i) companion(i, i - 1) = 1.0;
  for (int i = 0; i < m; ++i) companion(i, m - 1) = -c[i] / c[m];
  Eigen::EigenSolver<Eigen::MatrixXd> solver(companion, /*computeEigenvectors=*/false);
  if (solver.info() != Eigen::Success) {
    result.margin = nan;
    return result;
  }
  const auto& roots = solver.eigenvalues();
  int worst = 0;
  for (int i = 1; i < m; ++i) {
    if (roots[i].real() > roots[worst].real()) worst = i;
  }
  for (int i = 0; i < m; ++i) {
    result.max_root_modulus = std::max(result.max_root_modulus, std::abs(roots[i]));
  }
  result.worst_root_re = roots[worst].real();
  result.worst_root_im = roots[worst].imag();
  result.margin = -roots[worst].real();
  result.hurwitz = result.margin > 0.0;
  return result;
}

std::string PolynomialToString(std::span<const double> c) {
  std::string out;
  for (size_t i = 0; i < c.size(); ++i) {
    if (i > 0) out += " + ";
    out += FormatNumber(c[i], "%.6g");
    if (i == 1) out += " s";
    if (i > 1) out += " s^" + std::to_string(i);
  }
  return out;
}

}  // namespace bstune

// Polynomial stability tests used for Assumption 2 and for the σ polynomial of eq. (16).
#pragma once

#include <span>
#include <string>

namespace bstune {

/// Result of a Hurwitz test on c[0] + c[1] s + ... + c[m] s^m.
struct HurwitzResult {
  bool hurwitz = false;
  /// Stability margin: −max Re(root). Positive iff Hurwitz. +inf for a nonzero constant
  /// (no roots), NaN for an invalid polynomial (zero leading coefficient, non-finite entries).
  double margin = 0.0;
  /// The root whose real part is largest (real and imaginary part).
  double worst_root_re = 0.0;
  double worst_root_im = 0.0;
  /// max |root| (0 for a constant): the fastest mode, e.g. against a sample period.
  double max_root_modulus = 0.0;
};

/// Roots of the polynomial with coefficients in ascending powers (c[0] + c[1] s + ...),
/// by the eigenvalues of the companion matrix. The leading coefficient must be nonzero.
HurwitzResult TestHurwitz(std::span<const double> ascending_coefficients);

/// Human-readable form "c0 + c1 s + c2 s^2" for messages.
std::string PolynomialToString(std::span<const double> ascending_coefficients);

}  // namespace bstune

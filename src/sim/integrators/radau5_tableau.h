// Internal: the 3-stage Radau IIA method of order 5 (Hairer & Wanner, Solving ODEs II, IV.5 and
// IV.8): the continuous mode's integrator for stiff loops (timing.integrator "radau5"). Its
// constants are computed once from the nodes c = ((4 − √6)/10, (4 + √6)/10, 1), not tabled, and the
// small dense LU that its simplified Newton iterations need works on real and complex matrices.
#pragma once

#include <algorithm>
#include <cmath>
#include <complex>

namespace bstune::radau5 {

struct Tableau {
  double c[3];     ///< the nodes
  double a[3][3];  ///< the Butcher matrix A (collocation: a_ij = ∫₀^c_i ℓ_j)
  double gamma;    ///< the real eigenvalue of A⁻¹
  double alpha;    ///< its complex pair is α ± iβ, β > 0
  double beta;
  double t[3][3];   ///< A⁻¹ T = T Λ with Λ = [[γ, 0, 0], [0, α, β], [0, −β, α]]
  double ti[3][3];  ///< T⁻¹
  /// The embedded order-3 error estimate (Hairer's, IV.8 (8.19)–(8.20), scaled by γ):
  /// err = (γ/h I − J)⁻¹ (f(t₀, x₀) + Σᵢ e[i] zᵢ / h).
  double e[3];
  /// The collocation polynomial as dense output: x(t₀ + θh) = x₀ + Σᵢ zᵢ Σⱼ p[i][j] θ^(j+1).
  double p[3][3];
};

/// The method's constants (computed at the first call; thread-safe).
const Tableau& GetTableau();

inline double Magnitude1(double v) { return std::abs(v); }
inline double Magnitude1(const std::complex<double>& v) {
  return std::abs(v.real()) + std::abs(v.imag());
}
inline double Reciprocal(double v) { return 1.0 / v; }
inline std::complex<double> Reciprocal(const std::complex<double>& v) {
  const double n = v.real() * v.real() + v.imag() * v.imag();
  return {v.real() / n, -v.imag() / n};
}
// acc − a b, for complex numbers without std::complex's product (whose check for an infinite
// result after a NaN one costs a branch and a call per product): the same value for finite ones.
inline void SubtractProduct(double* acc, double a, double b) { *acc -= a * b; }
inline void SubtractProduct(std::complex<double>* acc, const std::complex<double>& a,
                            const std::complex<double>& b) {
  *acc = {acc->real() - (a.real() * b.real() - a.imag() * b.imag()),
          acc->imag() - (a.real() * b.imag() + a.imag() * b.real())};
}
inline double Product(double a, double b) { return a * b; }
inline std::complex<double> Product(const std::complex<double>& a, const std::complex<double>& b) {
  return {a.real() * b.real() - a.imag() * b.imag(), a.real() * b.imag() + a.imag() * b.real()};
}

/// LU with partial pivoting of the m × m row-major matrix `a`, in place (P A = L U, rows swapped
/// whole), with U's diagonal stored as its reciprocals; false when a pivot is zero or not finite
/// (the matrix is then unusable). Pivots by |re| + |im| (as LAPACK's izamax).
template <class S>
bool LuFactor(int m, S* a, int* pivots) {
  for (int k = 0; k < m; ++k) {
    int p = k;
    double best = Magnitude1(a[k * m + k]);
    for (int i = k + 1; i < m; ++i) {
      const double v = Magnitude1(a[i * m + k]);
      if (v > best) {
        best = v;
        p = i;
      }
    }
    pivots[k] = p;
    if (!(best > 0.0) || !std::isfinite(best)) return false;
    if (p != k) std::swap_ranges(a + k * m, a + (k + 1) * m, a + p * m);
    const S inv = Reciprocal(a[k * m + k]);
    a[k * m + k] = inv;
    for (int i = k + 1; i < m; ++i) {
      const S l = Product(a[i * m + k], inv);
      a[i * m + k] = l;
      for (int j = k + 1; j < m; ++j) SubtractProduct(&a[i * m + j], l, a[k * m + j]);
    }
  }
  return true;
}

/// Solves A x = b in place (b becomes x) with LuFactor's factors. Column by column, so the
/// updates of one column are independent of each other.
template <class S>
void LuSolve(int m, const S* lu, const int* pivots, S* b) {
  for (int k = 0; k < m; ++k) {
    if (pivots[k] != k) std::swap(b[k], b[pivots[k]]);
  }
  for (int k = 0; k < m; ++k) {
    const S bk = b[k];
    for (int i = k + 1; i < m; ++i) SubtractProduct(&b[i], lu[i * m + k], bk);
  }
  for (int k = m - 1; k >= 0; --k) {
    const S bk = Product(b[k], lu[k * m + k]);
    b[k] = bk;
    for (int i = 0; i < k; ++i) SubtractProduct(&b[i], lu[i * m + k], bk);
  }
}

}  // namespace bstune::radau5

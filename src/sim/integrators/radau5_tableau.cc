#include "radau5_tableau.h"

#include <array>
#include <cmath>
#include <complex>

namespace bstune::radau5 {

namespace {

using M3 = std::array<std::array<double, 3>, 3>;

M3 Inverse(const M3& m) {
  M3 r;
  const double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                     m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                     m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      // The cofactor of m[j][i], over the determinant.
      const int r0 = (j + 1) % 3, r1 = (j + 2) % 3, c0 = (i + 1) % 3, c1 = (i + 2) % 3;
      r[i][j] = (m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0]) / det;
    }
  }
  return r;
}

// A null vector of the singular 3 × 3 matrix B − λI: the cross product of its first two rows.
template <class S>
std::array<S, 3> NullVector(const M3& b, S lambda) {
  std::array<std::array<S, 3>, 2> r;
  for (int i = 0; i < 2; ++i) {
    for (int j = 0; j < 3; ++j) r[i][j] = S(b[i][j]) - (i == j ? lambda : S(0.0));
  }
  return {r[0][1] * r[1][2] - r[0][2] * r[1][1], r[0][2] * r[1][0] - r[0][0] * r[1][2],
          r[0][0] * r[1][1] - r[0][1] * r[1][0]};
}

Tableau Make() {
  Tableau tb{};
  const double s6 = std::sqrt(6.0);
  const double c[3] = {(4.0 - s6) / 10.0, (4.0 + s6) / 10.0, 1.0};
  for (int i = 0; i < 3; ++i) tb.c[i] = c[i];
  // a_ij = ∫₀^c_i ℓ_j with ℓ_j the Lagrange basis on the nodes.
  M3 a;
  for (int j = 0; j < 3; ++j) {
    const double ck = c[(j + 1) % 3], cl = c[(j + 2) % 3];
    const double den = (c[j] - ck) * (c[j] - cl);
    for (int i = 0; i < 3; ++i) {
      const double x = c[i];
      a[i][j] = (x * x * x / 3.0 - (ck + cl) * x * x / 2.0 + ck * cl * x) / den;
      tb.a[i][j] = a[i][j];
    }
  }
  const M3 ai = Inverse(a);
  // The eigenvalues of A⁻¹ in closed form (IV.8 (8.13)): γ, α ± iβ.
  const double r3 = std::cbrt(3.0), r9 = std::cbrt(9.0);
  tb.gamma = 3.0 + r9 - r3;
  tb.alpha = 3.0 + 0.5 * (r3 - r9);
  tb.beta = 0.5 * (std::pow(3.0, 5.0 / 6.0) + std::pow(3.0, 7.0 / 6.0));
  const std::array<double, 3> u = NullVector(ai, tb.gamma);
  const std::array<std::complex<double>, 3> v =
      NullVector(ai, std::complex<double>(tb.alpha, tb.beta));
  M3 t;
  for (int i = 0; i < 3; ++i) {
    t[i][0] = u[i];
    t[i][1] = v[i].real();
    t[i][2] = v[i].imag();
  }
  const M3 ti = Inverse(t);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      tb.t[i][j] = t[i][j];
      tb.ti[i][j] = ti[i][j];
    }
  }
  // The embedded method: nodes 0, c₁, c₂, c₃ with weights γ⁻¹, b̂ and order 3,
  // Σ b̂ᵢ cᵢ^(k−1) = 1/k − γ⁻¹ [k = 1]; e = γ (b̂ − b)ᵀ A⁻¹ with b = A's last row.
  M3 vt;  // vt[k][i] = cᵢ^k
  for (int k = 0; k < 3; ++k) {
    for (int i = 0; i < 3; ++i) vt[k][i] = std::pow(c[i], k);
  }
  const M3 vti = Inverse(vt);
  const double rhs[3] = {1.0 - 1.0 / tb.gamma, 0.5, 1.0 / 3.0};
  double db[3];
  for (int i = 0; i < 3; ++i) {
    double bh = 0.0;
    for (int k = 0; k < 3; ++k) bh += vti[i][k] * rhs[k];
    db[i] = bh - a[2][i];
  }
  for (int j = 0; j < 3; ++j) {
    double s = 0.0;
    for (int i = 0; i < 3; ++i) s += db[i] * ai[i][j];
    tb.e[j] = tb.gamma * s;
  }
  // Dense output: the cubic through 0 at θ = 0 and zᵢ at θ = cᵢ.
  M3 vd;  // vd[i][j] = cᵢ^(j+1)
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) vd[i][j] = std::pow(c[i], j + 1);
  }
  const M3 vdi = Inverse(vd);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) tb.p[i][j] = vdi[j][i];
  }
  return tb;
}

}  // namespace

const Tableau& GetTableau() {
  static const Tableau tableau = Make();
  return tableau;
}

}  // namespace bstune::radau5

// Built-in coupled-normal-form models.
#pragma once

#include <array>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "bstune/model/coupled_model_t.h"

namespace bstune {

/// Section 5.1, eq. (81), with the linear coefficients a₃, a₄ of the first subsystem free
/// (ERRATA 4: the paper's plant has a₃ = 20, its observer 2):
///   ẋ₂ = 3x₁x₂ + sin x₂ + a₃x₃ + a₄x₄ + d₁
///   ẋ₄ = x₁² + 2x₂ + 3 sin 2x₃ + x₄ + (1 + 0.5 cos 0.1x₁) u + d₂
struct PaperExample81Functions {
  template <class T>
  T f_r(const T* x, const T* /*w*/, const T& /*t*/) const {
    using std::sin;
    return 3.0 * x[0] * x[1] + sin(x[1]);
  }
  template <class T>
  T f_n(const T* x, const T* /*w*/, const T& /*t*/) const {
    using std::sin;
    return x[0] * x[0] + 2.0 * x[1] + 3.0 * sin(2.0 * x[2]) + x[3];
  }
  template <class T>
  T g(const T* x, const T* /*w*/, const T& /*t*/) const {
    using std::cos;
    return 1.0 + 0.5 * cos(0.1 * x[0]);
  }
  std::string Describe() const { return "paper_81 (eq. (81))"; }
};

/// k + Σ_{j<nx} c_j x_j + Σ_{k<nw} b_k w_k, summed in that order, for any number types: the
/// coefficients C (double, or a lane vector of the lock-step batch), the states T (double,
/// ceres::Jet, a lane vector), the signals Wt.
template <class C, class T, class Wt>
inline __attribute__((always_inline)) T AffineSum(const C& k, const C* c, int nx, const C* b,
                                                  int nw, const T* x, const Wt* w) {
  T v(k);
  for (int j = 0; j < nx; ++j) v += c[j] * x[j];
  for (int i = 0; i < nw; ++i) v += b[i] * w[i];
  return v;
}
/// The affine f_r (over x_1 … x_r) and f_n (over x_1 … x_n) of LinearCoupledFunctions, or of any
/// `f` with its fields (c_r, c_n, b_r, b_n, k_r, k_n, n, r, num_w) on another coefficient type.
template <class F, class T, class Wt>
inline __attribute__((always_inline)) T AffineFr(const F& f, const T* x, const Wt* w) {
  return AffineSum(f.k_r, &f.c_r[0], f.r, &f.b_r[0], f.num_w, x, w);
}
template <class F, class T, class Wt>
inline __attribute__((always_inline)) T AffineFn(const F& f, const T* x, const Wt* w) {
  return AffineSum(f.k_n, &f.c_n[0], f.n, &f.b_n[0], f.num_w, x, w);
}

/// A coupled-normal-form model whose nonlinearities are affine:
///   f_r = Σ_{j≤r} c_r[j] x_j + Σ_k b_r[k] w_k + k_r
///   f_n = Σ_{j≤n} c_n[j] x_j + Σ_k b_n[k] w_k + k_n
///   g   = g₀
/// The vehicle's lateral error model, eq. (83), is of this form with n = 4, r = 2, w = (δ, ψ̇_des).
struct LinearCoupledFunctions {
  int n = 0;
  int r = 0;
  int num_w = 0;
  std::array<double, kMaxStates> c_r{};
  std::array<double, kMaxStates> c_n{};
  std::array<double, kMaxExogenous> b_r{};
  std::array<double, kMaxExogenous> b_n{};
  double k_r = 0.0;
  double k_n = 0.0;
  double g0 = 1.0;

  template <class T>
  T f_r(const T* x, const T* w, const T& /*t*/) const {
    return AffineFr(*this, x, w);
  }
  template <class T>
  T f_n(const T* x, const T* w, const T& /*t*/) const {
    return AffineFn(*this, x, w);
  }
  template <class T>
  T g(const T* /*x*/, const T* /*w*/, const T& /*t*/) const {
    return T(g0);
  }
  std::string Describe() const {
    std::ostringstream out;
    out << "linear (n = " << n << ", r = " << r << ", g0 = " << g0 << ")";
    return out.str();
  }
};

/// The paper example, eq. (81).
std::unique_ptr<CoupledModel> MakePaperExample81(double a3, double a4);

/// An affine model (see LinearCoupledFunctions). c_r has r entries, c_n has n, b_r and b_n
/// num_w each; a has n − r. Throws ConfigError naming the field on a size mismatch or g0 = 0.
std::unique_ptr<CoupledModel> MakeLinearCoupled(int n, int r, int num_w, std::vector<double> a,
                                                const std::vector<double>& c_r,
                                                const std::vector<double>& c_n,
                                                const std::vector<double>& b_r,
                                                const std::vector<double>& b_n, double k_r,
                                                double k_n, double g0);

}  // namespace bstune

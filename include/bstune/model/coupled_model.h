// The coupled normal form of eq. (1), as a const description: a chain of r integrators into
// ẋ_r = f_r(x_a, w, t) + Σ a_i x_i (+ d₁), a chain of n − r into ẋ_n = f_n(x, w, t) + g u (+ d₂),
// with known exogenous signals w; the disturbances are the plant's, not the model's. f_r, f_n
// and g are written once, templated on the scalar type (CoupledModelT), so the same code runs in
// double and in ceres::Jet (docs/equations.md#the-coupled-normal-form-1).
#pragma once

#include <array>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "bstune/common.h"
#include "bstune/model/polynomial.h"

namespace bstune {

/// s₂ = Σ_{i=r+1}^{n} a_i x_i, eq. (18), summed from 0 in i's order, for any number types (a:
/// a_{r+1} … a_n); the one definition (the model, the plants, the controller's lanes).
template <class T, class A>
inline __attribute__((always_inline)) T VirtualInputOf(int n, int r, const A& a, const T* x) {
  T s2{};  // 0
  for (int i = r; i < n; ++i) s2 += a[i - r] * x[i];
  return s2;
}

class CoupledModel {
 public:
  /// n: state dimension; r: dimension of the first subsystem (n > r ≥ 1); num_w: number of
  /// exogenous signals; a: the linear coefficients a_{r+1} … a_n (size n − r), a_n ≠ 0.
  /// Throws ConfigError (naming the field) for an invalid structure.
  CoupledModel(int n, int r, int num_w, std::vector<double> a);
  virtual ~CoupledModel() = default;

  int n() const { return n_; }
  int r() const { return r_; }
  int num_w() const { return num_w_; }
  /// a_i in the paper's 1-based numbering, i ∈ [r+1, n].
  double a(int i) const { return a_[static_cast<size_t>(i - r_ - 1)]; }
  /// a_{r+1} … a_n in ascending order (also the ascending coefficients of Assumption 2).
  std::span<const double> a_coefficients() const { return a_; }
  double a_n() const { return a_.back(); }

  /// Assumption 2: a_n s^{n−r−1} + … + a_{r+1} Hurwitz; with its margin (−max Re root).
  HurwitzResult Assumption2() const { return TestHurwitz(a_); }
  /// An error (field "a") when Assumption 2 fails: the internal dynamics x_b would not be
  /// bounded, and the backstepping controller cannot run on the model.
  std::optional<ConfigError> CheckAssumption2() const;

  /// s₂ = Σ_{i=r+1}^{n} a_i x_i, eq. (18). x is 0-based (x[0] = x_1).
  double VirtualInput(const double* x) const;

  /// f_r, f_n, g at (x, w, t).
  virtual void Evaluate(const double* x, const double* w, double t, double* f_r, double* f_n,
                        double* g) const = 0;
  /// f_r alone.
  virtual double f_r(const double* x, const double* w, double t) const = 0;
  /// f_r and its directional derivative along (dx_a, dw, dt), by forward-mode automatic
  /// differentiation: d/dτ f_r(x_a + τ dx_a, w + τ dw, t + τ dt) at τ = 0. dx_a has r entries,
  /// dw num_w entries.
  virtual double f_r_directional(const double* x, const double* w, double t, const double* dx_a,
                                 const double* dw, double dt, double* derivative) const = 0;

  /// One line naming the model and its parameters.
  virtual std::string Describe() const = 0;

 private:
  int n_;
  int r_;
  int num_w_;
  std::vector<double> a_;
};

}  // namespace bstune

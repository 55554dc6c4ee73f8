// CoupledModelT: turns a struct of templated f_r, f_n, g into a CoupledModel.
//
// A `Functions` type provides, for every scalar type T (double and ceres::Jet):
//   template <class T> T f_r(const T* x, const T* w, const T& t) const;   // depends on x_1 … x_r
//   template <class T> T f_n(const T* x, const T* w, const T& t) const;
//   template <class T> T g  (const T* x, const T* w, const T& t) const;
//   std::string Describe() const;
// Constants are wrapped as T(k) or used as double (Jet supports mixed arithmetic).
#pragma once

#include <ceres/jet.h>

#include <string>
#include <utility>
#include <vector>

#include "bstune/model/coupled_model.h"

namespace bstune {

template <class Functions>
class CoupledModelT final : public CoupledModel {
 public:
  CoupledModelT(int n, int r, int num_w, std::vector<double> a, Functions functions)
      : CoupledModel(n, r, num_w, std::move(a)), functions_(std::move(functions)) {}

  const Functions& functions() const { return functions_; }

  void Evaluate(const double* x, const double* w, double t, double* f_r, double* f_n,
                double* g) const override {
    *f_r = functions_.f_r(x, w, t);
    *f_n = functions_.f_n(x, w, t);
    *g = functions_.g(x, w, t);
  }

  double f_r(const double* x, const double* w, double t) const override {
    return functions_.f_r(x, w, t);
  }

  double f_r_directional(const double* x, const double* w, double t, const double* dx_a,
                         const double* dw, double dt, double* derivative) const override {
    using Jet = ceres::Jet<double, 1>;
    std::array<Jet, kMaxStates> xj;
    std::array<Jet, kMaxExogenous> wj;
    // Jet(a, k) would seed the k-th infinitesimal; set the tangent explicitly instead.
    auto seeded = [](double value, double tangent) {
      Jet j(value);
      j.v[0] = tangent;
      return j;
    };
    for (int i = 0; i < n(); ++i) xj[i] = seeded(x[i], i < r() ? dx_a[i] : 0.0);
    for (int i = 0; i < num_w(); ++i) wj[i] = seeded(w[i], dw[i]);
    const Jet tj = seeded(t, dt);
    const Jet f = functions_.f_r(xj.data(), wj.data(), tj);
    *derivative = f.v[0];
    return f.a;
  }

  std::string Describe() const override { return functions_.Describe(); }

 private:
  Functions functions_;
};

}  // namespace bstune

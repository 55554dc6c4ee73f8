// Internal: the lock-step kernel's lane type (kLockstepLanes doubles in a GCC / Clang vector,
// element-wise IEEE arithmetic) and the linear model on lanes: arithmetic only, inlined into the
// kernel's instruction-set copies. The lane operations with masks are vector_lane_ops.inc, which
// each copy includes in its own region (GCC splits a vector comparison of code compiled for SSE2
// into scalar ones before inlining it into an AVX-512 function: measured 2.3x slower). No function
// here takes a lane by value without being inlined (the sets' calling conventions differ).
#pragma once

#include <cmath>
#include <cstdint>

#include "bstune/model/coupled_model.h"
#include "bstune/model/plants.h"
#include "bstune/tune/lockstep.h"
#include "lane_ops.h"

namespace bstune::tune_internal {

constexpr int W = kLockstepLanes;
static_assert(W == 8, "vector_lane_ops.inc's Splat lists 8 lanes");

typedef double LaneV __attribute__((vector_size(W * sizeof(double))));
typedef int64_t LaneM __attribute__((vector_size(W * sizeof(double))));

using V = LaneV;
using M = LaneM;

/// A value and its derivative along one direction, on lanes: the lanes' ceres::Jet<double, 1>
/// (the same operations, so AffineFr on it gives f_r's directional derivative as the one-run
/// controller's Jet does).
struct DualV {
  V a, d;
  BSTUNE_LANES DualV() = default;
  BSTUNE_LANES explicit DualV(const V& value) : a(value), d() {}
  BSTUNE_LANES DualV(const V& value, const V& tangent) : a(value), d(tangent) {}
  BSTUNE_LANES DualV& operator+=(const DualV& o) {
    a += o.a;
    d += o.d;
    return *this;
  }
};
BSTUNE_LANES DualV operator*(const V& s, const DualV& f) { return {f.a * s, f.d * s}; }

/// A linear coupled model's coefficients lane by lane (LinearCoupledFunctions' names, for
/// AffineFr and AffineFn), with its a_{r+1} … a_n.
template <int N, int R, int NW>
struct LinearLanes {
  static constexpr int n = N, r = R, num_w = NW, kW = NW > 0 ? NW : 1;
  V c_r[R], c_n[N], b_r[kW], b_n[kW], k_r, k_n, g0, a[N - R];

  void Set(int l, const LinearCoupledFunctions& f, std::span<const double> a_coefficients) {
    for (int j = 0; j < R; ++j) c_r[j][l] = f.c_r[static_cast<size_t>(j)];
    for (int j = 0; j < N; ++j) c_n[j][l] = f.c_n[static_cast<size_t>(j)];
    for (int k = 0; k < NW; ++k) {
      b_r[k][l] = f.b_r[static_cast<size_t>(k)];
      b_n[k][l] = f.b_n[static_cast<size_t>(k)];
    }
    k_r[l] = f.k_r;
    k_n[l] = f.k_n;
    g0[l] = f.g0;
    for (int i = 0; i < N - R; ++i) a[i][l] = a_coefficients[static_cast<size_t>(i)];
  }
};

/// The controller's model on lanes for the laws' bodies (backstepping_step.h, baseline_step.h).
template <int N, int R, int NW>
struct LaneModel {
  static constexpr int n = N, r = R, kMaxN = N, kMaxR = R;
  const LinearLanes<N, R, NW>& f;
  struct At {
    V f_r, f_n, g, s2;
    const V* a;
  };
  BSTUNE_LANES At Sample(const V* x, const V* w, double /*t*/) const {
    return {AffineFr(f, x, w), AffineFn(f, x, w), f.g0, VirtualInputOf(N, R, f.a, x), f.a};
  }
  // f_r along (ẋ_a, ẇ): AffineFr on duals (it reads no t).
  BSTUNE_LANES V FrDot(const V* x, const V* w, double /*t*/, const V* dx_a, const V* w_dot) const {
    DualV xs[R], ws[NW > 0 ? NW : 1];
    for (int j = 0; j < R; ++j) xs[j] = DualV(x[j], dx_a[j]);
    for (int k = 0; k < NW; ++k) ws[k] = DualV(w[k], w_dot[k]);
    return AffineFr(f, xs, ws).d;
  }
};

}  // namespace bstune::tune_internal

// The lock-step lanes' operations (lane_ops.h's set on lanes.h's vectors), without an include
// guard or a namespace: the kernel includes it in each instruction-set region
// (lockstep_kernel.cc), so that its masks are compiled for that set.

/// The lane set of the laws' bodies (lane_ops.h): comparisons give masks of all-ones / all-zeros
/// lanes.
struct VectorLaneOps {
  using T = LaneV;
  using Mask = LaneM;
  static BSTUNE_LANES T Splat(double s) {
    const T v = {s, s, s, s, s, s, s, s};
    return v;
  }
  static BSTUNE_LANES Mask SplatMask(int64_t s) {
    const Mask m = {s, s, s, s, s, s, s, s};
    return m;
  }
  static BSTUNE_LANES T Select(Mask m, T a, T b) { return (T)(((Mask)a & m) | ((Mask)b & ~m)); }
  static BSTUNE_LANES T Abs(T a) { return (T)((Mask)a & SplatMask(INT64_MAX)); }
  static BSTUNE_LANES Mask Finite(T a) { return Abs(a) <= DBL_MAX; }  // std::isfinite
  static BSTUNE_LANES Mask And(Mask a, Mask b) { return a & b; }
  static BSTUNE_LANES Mask Or(Mask a, Mask b) { return a | b; }
  static BSTUNE_LANES Mask Not(Mask a) { return ~a; }
  static BSTUNE_LANES bool Any(Mask m) {
    bool any = false;
    for (int l = 0; l < W; ++l) any |= m[l] != 0;
    return any;
  }
  // Sgn(v) = (v > 0) − (v < 0) (common.h).
  static BSTUNE_LANES T Sgn(T a) {
    return Select(a > 0.0, Splat(1.0), Splat(0.0)) - Select(a < 0.0, Splat(1.0), Splat(0.0));
  }
  static BSTUNE_LANES T Sqrt(T a) {
    T r = a;
    for (int l = 0; l < W; ++l) r[l] = std::sqrt(a[l]);
    return r;
  }
  static BSTUNE_LANES T SqrtSgn(T a) { return Sqrt(Abs(a)) * Sgn(a); }  // √|v| sgn v
  static BSTUNE_LANES T Clamp(T v, T lo, T hi) { return Select(v < lo, lo, Select(hi < v, hi, v)); }
};

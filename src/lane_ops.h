// Internal: the operations a law's one body uses on its number type (docs/architecture.md, "One
// body for each law"). A law is a template on `Ops`: ScalarLaneOps below for one run (T = double,
// Mask = bool), the lock-step kernel's lane set for kLockstepLanes runs side by side (T a vector
// of doubles, Mask a vector of all-ones / all-zeros lanes). Each lane does the IEEE operations the
// scalar run does, in its order: branches on data are masks and Select; branches on time are
// shared (plain bool and double).
//
// Ops supplies: T, Mask; Splat(double); Select(m, a, b); Finite(a) (std::isfinite); And, Or, Not;
// Abs; Sqrt; Sgn (common.h's, sgn 0 = 0); SqrtSgn; Clamp(v, lo, hi) (std::clamp's order:
// v < lo ? lo : hi < v ? hi : v). T has + − × ÷ with T and double, and < <= > >= == giving a Mask.
#pragma once

#include <cmath>

#include "bstune/common.h"

/// A law's body and its lane operations: inlined into the caller, so that the lock-step kernel's
/// instruction-set copies each compile it for their own set.
#define BSTUNE_LANES inline __attribute__((always_inline))

namespace bstune {

struct ScalarLaneOps {
  using T = double;
  using Mask = bool;
  static BSTUNE_LANES T Splat(double v) { return v; }
  static BSTUNE_LANES T Select(Mask m, T a, T b) { return m ? a : b; }
  static BSTUNE_LANES Mask Finite(T a) { return std::isfinite(a); }
  static BSTUNE_LANES Mask And(Mask a, Mask b) { return a && b; }
  static BSTUNE_LANES Mask Or(Mask a, Mask b) { return a || b; }
  static BSTUNE_LANES Mask Not(Mask a) { return !a; }
  static BSTUNE_LANES T Abs(T a) { return std::abs(a); }
  static BSTUNE_LANES T Sqrt(T a) { return std::sqrt(a); }
  static BSTUNE_LANES T Sgn(T a) { return bstune::Sgn(a); }
  static BSTUNE_LANES T SqrtSgn(T a) { return bstune::SqrtSgn(a); }
  static BSTUNE_LANES T Clamp(T v, T lo, T hi) { return v < lo ? lo : hi < v ? hi : v; }
};

}  // namespace bstune

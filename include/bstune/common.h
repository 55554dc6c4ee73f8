// bstune — common definitions shared by every module.
#pragma once

#include <cmath>
#include <stdexcept>
#include <string>

namespace bstune {

/// Largest state dimension n of a coupled-normal-form model, and largest number of exogenous
/// signals w. Fixed capacities let the controller step live entirely on fixed-size storage (no
/// heap), which is what a real-time task needs.
inline constexpr int kMaxStates = 16;
inline constexpr int kMaxExogenous = 8;

/// Thrown for invalid user input (configs, gains, models). The message names the field.
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// sgn with sgn(0) = 0 (ERRATA 10).
inline double Sgn(double v) { return (v > 0.0) - (v < 0.0); }

/// |v|^(1/2) sgn(v), the super-twisting / Levant nonlinearity.
inline double SqrtSgn(double v) { return std::sqrt(std::abs(v)) * Sgn(v); }

}  // namespace bstune

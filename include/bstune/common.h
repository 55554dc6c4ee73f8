// bstune — common definitions shared by every module.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>

namespace bstune {

/// Largest state dimension n of a coupled-normal-form model, and largest number of exogenous
/// signals w. Fixed capacities let the controller step live entirely on fixed-size storage (no
/// heap), which is what a real-time task needs.
inline constexpr int kMaxStates = 16;
inline constexpr int kMaxExogenous = 8;

/// A number not known (a metric with no window, a parameter not identified).
inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// FNV-1a (64 bit) of `text`, continuing from `hash`: the journals' and jobs' fingerprints, an
/// exported FMU's GUID.
inline uint64_t Fnv1a(std::string_view text, uint64_t hash = 14695981039346656037ull) {
  for (unsigned char c : text) {
    hash ^= c;
    hash *= 1099511628211ull;
  }
  return hash;
}

/// Thrown for invalid user input (configs, gains, models, options, output paths). It carries the
/// file (`origin`), the dotted path of the field inside it (`field`, e.g. "controller.gains.k_s1";
/// empty for the file as a whole) and the message; what() is "origin: field: message" with the
/// empty parts left out. A library function throws with the field relative to its own argument
/// ("k_s1" from the gains); callers put it in scope with Within() and In(), never by editing the
/// text.
class ConfigError : public std::runtime_error {
 public:
  /// A message that names everything itself.
  explicit ConfigError(const std::string& message);
  ConfigError(std::string origin, std::string field, std::string message);

  const std::string& origin() const { return origin_; }
  const std::string& field() const { return field_; }
  const std::string& message() const { return message_; }

  /// The same error one level down: field "k_s1" Within("controller.gains") is
  /// "controller.gains.k_s1" ("[2]" joins as "scope[2]").
  [[nodiscard]] ConfigError Within(std::string_view scope) const;
  /// The same error in a file (kept when it already names one, e.g. a nested VEHICLE.json).
  [[nodiscard]] ConfigError In(std::string_view origin) const;

 private:
  std::string origin_;
  std::string field_;
  std::string message_;
};

/// Appends the bytes of a plain value to `key`: a cache key that is equal when the values are
/// equal bit for bit (so −0 and 0, or two NaNs of other payloads, give other keys).
template <class T>
void AppendKeyBytes(std::string* key, const T& value) {
  static_assert(std::is_trivially_copyable_v<T>);
  key->append(reinterpret_cast<const char*>(&value), sizeof value);
}

/// sgn with sgn(0) = 0 (ERRATA 10).
inline double Sgn(double v) { return (v > 0.0) - (v < 0.0); }

/// |v|^(1/2) sgn(v), the super-twisting / Levant nonlinearity.
inline double SqrtSgn(double v) { return std::sqrt(std::abs(v)) * Sgn(v); }

}  // namespace bstune

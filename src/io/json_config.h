// Internal: reading JSON configs with errors that name the file and the field, and that reject
// unknown keys (a typo like "k_s2" must not silently fall back to a default).
#pragma once

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdint>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "bstune/common.h"
#include "bstune/sim/substeps.h"

namespace bstune::io {

using Json = nlohmann::json;

/// A number for output, or null when it is not finite (JSON has no NaN or infinity).
inline Json JsonNumber(double v) { return std::isfinite(v) ? Json(v) : Json(); }

/// timing.plant_substeps "auto"'s choice as the outputs record it (summary.json, GAINS.json,
/// the bench's report): substeps, tolerance, held, max_relative_difference, metric, where,
/// candidates, plant_steps, stopped_by_limit.
Json SubstepsChoiceJson(const SubstepsChoice& choice);

/// A path in a config, relative to the directory of the config file `origin` (absolute paths are
/// kept).
std::string ResolvePath(const std::string& origin, const std::string& path);

/// The largest JSON file bstune reads (a GAINS.json of a 10⁴-case job is a few MB).
inline constexpr size_t kMaxJsonBytes = size_t{64} << 20;
/// The deepest nesting of objects and arrays in a JSON file (the formats need 6).
inline constexpr size_t kMaxJsonDepth = 64;

/// Parses JSON text; a syntax error names file:line:column, so do a number beyond a double's
/// range (1e400), nesting deeper than kMaxJsonDepth (with the field) and a key written twice in
/// one object (with both places; keys compared as written, escapes and all).
Json ParseJson(const std::string& text, const std::string& origin);
/// The longest name a user gives a signal, a controller or an axis (a column of a CSV file).
inline constexpr size_t kMaxNameBytes = 256;
/// What is wrong with a name that becomes a column or a cell of a CSV file ("" if nothing): empty,
/// longer than kMaxNameBytes, or holding a comma, a quote or a control character (a newline).
std::string NameProblem(std::string_view name);

/// Reads a file; a failure is a ConfigError naming it.
std::string ReadConfigText(const std::string& path);
/// A user's input file of at most `max_bytes` (ReadFile), its failures as ConfigError naming it
/// (exit code 2): what every reader of a log, a job or a journal uses.
std::string ReadInputFile(const std::string& path, size_t max_bytes);
/// Reads and parses a file.
Json LoadJsonFile(const std::string& path);

/// A view of one JSON object at a path (e.g. "controller.gains") in a file.
class Node {
 public:
  Node(const Json& value, std::string origin, std::string path);

  const Json& json() const { return *value_; }
  const std::string& path() const { return path_; }
  const std::string& origin() const { return origin_; }

  /// "file: path.key: message"
  [[noreturn]] void Fail(const std::string& key, const std::string& message) const;
  std::string FieldName(const std::string& key) const;

  bool Has(const std::string& key) const;
  /// Sub-object (must be an object).
  Node Object(const std::string& key) const;
  /// Element i of an array value at `key` as a node.
  Node Element(const std::string& key, size_t i) const;
  size_t ArraySize(const std::string& key) const;

  double Number(const std::string& key) const;
  double Number(const std::string& key, double fallback) const;
  /// A number, or null / absent for ±infinity given as fallback.
  double NumberOrInfinity(const std::string& key, double fallback) const;
  int Integer(const std::string& key, int fallback) const;
  uint64_t Unsigned(const std::string& key, uint64_t fallback) const;
  bool Bool(const std::string& key, bool fallback) const;
  std::string String(const std::string& key) const;
  std::string String(const std::string& key, const std::string& fallback) const;
  std::vector<double> Numbers(const std::string& key) const;
  std::vector<double> Numbers(const std::string& key, std::vector<double> fallback) const;

  /// Fails on any key not in `allowed` (keys starting with '_' and "description"/"comment" are
  /// always allowed).
  void RejectUnknownKeys(const std::set<std::string>& allowed) const;

 private:
  const Json* value_;
  std::string origin_;
  std::string path_;
};

}  // namespace bstune::io

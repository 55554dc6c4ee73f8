#include "json_config.h"

#include <filesystem>

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <map>

#include "bstune/io/atomic_file.h"

namespace bstune::io {

namespace {

// "file:line:column" of byte `offset` of `text`.
std::string Position(const std::string& text, const std::string& origin, size_t offset) {
  size_t line = 1, column = 1;
  for (size_t i = 0; i < offset && i < text.size(); ++i) {
    if (text[i] == '\n') {
      ++line;
      column = 1;
    } else {
      ++column;
    }
  }
  return origin + ":" + std::to_string(line) + ":" + std::to_string(column);
}

// One pass over the text before nlohmann sees it: the nesting depth and numbers beyond a
// double's range (nlohmann's own message names neither line nor field) are refused with the
// position and the field. Tolerant of invalid JSON: syntax errors are nlohmann's to report.
void CheckJsonLimits(const std::string& text, const std::string& origin) {
  struct Frame {
    bool object;
    std::string key;                     // object: the current key
    size_t index;                        // array: the current element
    std::map<std::string, size_t> keys;  // object: each key's offset (bounded by the text)
  };
  std::vector<Frame> stack;
  bool expect_key = false;
  auto field = [&] {
    std::string f;
    for (const Frame& fr : stack) {
      if (fr.object) {
        if (!fr.key.empty()) f += (f.empty() ? "" : ".") + fr.key;
      } else {
        f += "[" + std::to_string(fr.index) + "]";
      }
    }
    return f;
  };
  const size_t n = text.size();
  for (size_t i = 0; i < n; ++i) {
    const char c = text[i];
    if (c == '"') {
      const bool key = !stack.empty() && stack.back().object && expect_key;
      std::string value;  // a key whole (with its escapes as written), a value's first 256 bytes
      size_t j = i + 1;
      for (; j < n && text[j] != '"'; ++j) {
        if (text[j] == '\\' && j + 1 < n) {
          if (key) value.push_back('\\');
          ++j;
        }
        if (key || value.size() < 256) value.push_back(text[j]);
      }
      if (key) {
        // nlohmann keeps the last of two equal keys: a duplicate is refused, naming both.
        Frame& object = stack.back();
        const auto [it, fresh] = object.keys.emplace(value, i);
        const std::string shown = value.size() > 64 ? value.substr(0, 64) + "…" : value;
        object.key = shown;
        if (!fresh) {
          throw ConfigError(Position(text, origin, i), field(),
                            "duplicate key \"" + shown + "\" (first at " +
                                Position(text, origin, it->second) + ")");
        }
      }
      i = j;
    } else if (c == '/' && i + 1 < n && (text[i + 1] == '/' || text[i + 1] == '*')) {
      const bool line = text[i + 1] == '/';
      const size_t end = line ? text.find('\n', i) : text.find("*/", i + 2);
      i = end == std::string::npos ? n : end + (line ? 0 : 1);
    } else if (c == '{' || c == '[') {
      if (stack.size() >= kMaxJsonDepth) {
        throw ConfigError(Position(text, origin, i), field(),
                          "nested deeper than " + std::to_string(kMaxJsonDepth) + " levels");
      }
      stack.push_back({c == '{', "", 0, {}});
      expect_key = c == '{';
    } else if (c == '}' || c == ']') {
      if (!stack.empty()) stack.pop_back();
      expect_key = false;
    } else if (c == ',') {
      if (!stack.empty()) {
        if (stack.back().object) {
          expect_key = true;
        } else {
          ++stack.back().index;
        }
      }
    } else if (c == ':') {
      expect_key = false;
    } else if (c == '-' || (c >= '0' && c <= '9')) {
      size_t j = i + 1;
      while (j < n && (std::isdigit(static_cast<unsigned char>(text[j])) || text[j] == '.' ||
                       text[j] == 'e' || text[j] == 'E' || text[j] == '+' || text[j] == '-')) {
        ++j;
      }
      const std::string number = text.substr(i, j - i);
      const double v = std::strtod(number.c_str(), nullptr);
      if (std::isinf(v)) {
        throw ConfigError(Position(text, origin, i), field(),
                          (number.size() > 40 ? number.substr(0, 40) + "…" : number) +
                              " is beyond the range of a double (±1.8e308)");
      }
      i = j - 1;
    }
  }
}

}  // namespace

Json ParseJson(const std::string& text, const std::string& origin) {
  CheckJsonLimits(text, origin);
  try {
    return Json::parse(text, nullptr, /*allow_exceptions=*/true, /*ignore_comments=*/true);
  } catch (const Json::parse_error& e) {
    // Turn the byte offset into line:column.
    const size_t offset = std::min<size_t>(e.byte == 0 ? 0 : e.byte - 1, text.size());
    size_t line = 1, column = 1;
    for (size_t i = 0; i < offset; ++i) {
      if (text[i] == '\n') {
        ++line;
        column = 1;
      } else {
        ++column;
      }
    }
    std::string what = e.what();
    const size_t colon = what.find("syntax error");
    if (colon != std::string::npos) what = what.substr(colon);
    throw ConfigError(origin + ":" + std::to_string(line) + ":" + std::to_string(column), "",
                      "invalid JSON: " + what);
  } catch (const Json::exception& e) {  // anything the scan above did not foresee
    throw ConfigError(origin, "", std::string("invalid JSON: ") + e.what());
  }
}

std::string NameProblem(std::string_view name) {
  if (name.empty()) return "an empty name";
  if (name.size() > kMaxNameBytes) {
    return "a name of " + std::to_string(name.size()) + " bytes (at most " +
           std::to_string(kMaxNameBytes) + ")";
  }
  for (const char c : name) {
    const auto u = static_cast<unsigned char>(c);
    if (c == ',' || c == '"' || u < 0x20 || u == 0x7f) {
      return "a name holding " +
             std::string(c == ','   ? "a comma"
                         : c == '"' ? "a quote"
                                    : "a control character") +
             " (it names a CSV column)";
    }
  }
  return "";
}

std::string ReadInputFile(const std::string& path, size_t max_bytes) {
  try {
    return ReadFile(path, max_bytes);
  } catch (const std::exception& e) {
    throw ConfigError(e.what());
  }
}

std::string ReadConfigText(const std::string& path) { return ReadInputFile(path, kMaxJsonBytes); }

std::string ResolvePath(const std::string& origin, const std::string& path) {
  const std::filesystem::path p(path);
  if (p.is_absolute()) return path;
  return (std::filesystem::path(origin).parent_path() / p).lexically_normal().string();
}

Json LoadJsonFile(const std::string& path) { return ParseJson(ReadConfigText(path), path); }

Node::Node(const Json& value, std::string origin, std::string path)
    : value_(&value), origin_(std::move(origin)), path_(std::move(path)) {
  if (!value.is_object()) {
    throw ConfigError(origin_, path_.empty() ? std::string("top level") : path_,
                      "must be a JSON object");
  }
}

std::string Node::FieldName(const std::string& key) const {
  if (path_.empty()) return key;
  if (key.empty()) return path_;
  if (key[0] == '[') return path_ + key;
  return path_ + "." + key;
}

void Node::Fail(const std::string& key, const std::string& message) const {
  throw ConfigError(origin_, FieldName(key), message);
}

bool Node::Has(const std::string& key) const {
  return value_->contains(key) && !(*value_)[key].is_null();
}

Node Node::Object(const std::string& key) const {
  if (!value_->contains(key)) Fail(key, "missing (an object is required)");
  const Json& v = (*value_)[key];
  if (!v.is_object()) Fail(key, "must be an object");
  return Node(v, origin_, FieldName(key));
}

size_t Node::ArraySize(const std::string& key) const {
  if (!value_->contains(key)) Fail(key, "missing (an array is required)");
  const Json& v = (*value_)[key];
  if (!v.is_array()) Fail(key, "must be an array");
  return v.size();
}

Node Node::Element(const std::string& key, size_t i) const {
  const size_t size = ArraySize(key);
  if (i >= size) Fail(key, "index out of range");
  const Json& v = (*value_)[key][i];
  const std::string name = FieldName(key) + "[" + std::to_string(i) + "]";
  if (!v.is_object()) throw ConfigError(origin_, name, "must be an object");
  return Node(v, origin_, name);
}

double Node::Number(const std::string& key) const {
  if (!Has(key)) Fail(key, "missing (a number is required)");
  const Json& v = (*value_)[key];
  if (!v.is_number()) Fail(key, "must be a number (got " + v.dump() + ")");
  const double d = v.get<double>();
  if (!std::isfinite(d)) Fail(key, "must be finite");
  return d;
}

double Node::Number(const std::string& key, double fallback) const {
  return Has(key) ? Number(key) : fallback;
}

double Node::NumberOrInfinity(const std::string& key, double fallback) const {
  return Has(key) ? Number(key) : fallback;
}

int Node::Integer(const std::string& key, int fallback) const {
  if (!Has(key)) return fallback;
  const Json& v = (*value_)[key];
  if (!v.is_number_integer()) Fail(key, "must be an integer (got " + v.dump() + ")");
  const auto i = v.get<int64_t>();
  if (i < std::numeric_limits<int>::min() || i > std::numeric_limits<int>::max()) {
    Fail(key, "out of range");
  }
  return static_cast<int>(i);
}

uint64_t Node::Unsigned(const std::string& key, uint64_t fallback) const {
  if (!Has(key)) return fallback;
  const Json& v = (*value_)[key];
  if (!v.is_number_unsigned()) Fail(key, "must be a non-negative integer (got " + v.dump() + ")");
  return v.get<uint64_t>();
}

bool Node::Bool(const std::string& key, bool fallback) const {
  if (!Has(key)) return fallback;
  const Json& v = (*value_)[key];
  if (!v.is_boolean()) Fail(key, "must be true or false (got " + v.dump() + ")");
  return v.get<bool>();
}

std::string Node::String(const std::string& key) const {
  if (!Has(key)) Fail(key, "missing (a string is required)");
  const Json& v = (*value_)[key];
  if (!v.is_string()) Fail(key, "must be a string (got " + v.dump() + ")");
  return v.get<std::string>();
}

std::string Node::String(const std::string& key, const std::string& fallback) const {
  return Has(key) ? String(key) : fallback;
}

std::vector<double> Node::Numbers(const std::string& key) const {
  if (!Has(key)) Fail(key, "missing (an array of numbers is required)");
  const Json& v = (*value_)[key];
  if (!v.is_array()) Fail(key, "must be an array of numbers (got " + v.dump() + ")");
  std::vector<double> out;
  for (size_t i = 0; i < v.size(); ++i) {
    if (!v[i].is_number()) {
      Fail(key + "[" + std::to_string(i) + "]", "must be a number (got " + v[i].dump() + ")");
    }
    const double d = v[i].get<double>();
    if (!std::isfinite(d)) Fail(key + "[" + std::to_string(i) + "]", "must be finite");
    out.push_back(d);
  }
  return out;
}

std::vector<double> Node::Numbers(const std::string& key, std::vector<double> fallback) const {
  return Has(key) ? Numbers(key) : fallback;
}

void Node::RejectUnknownKeys(const std::set<std::string>& allowed) const {
  for (auto it = value_->begin(); it != value_->end(); ++it) {
    const std::string& key = it.key();
    if (allowed.count(key) || key.empty() || key[0] == '_' || key == "description" ||
        key == "comment") {
      continue;
    }
    std::string list;
    for (const std::string& a : allowed) list += (list.empty() ? "" : ", ") + a;
    Fail(key, "unknown field (expected one of: " + list + ")");
  }
}

}  // namespace bstune::io

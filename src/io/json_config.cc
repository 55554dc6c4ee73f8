#include "json_config.h"

#include <filesystem>

#include <cmath>
#include <limits>

#include "bstune/io/atomic_file.h"

namespace bstune::io {

Json ParseJson(const std::string& text, const std::string& origin) {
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
  }
}

std::string ReadConfigText(const std::string& path) {
  try {
    return ReadFile(path);
  } catch (const std::exception& e) {
    throw ConfigError(e.what());
  }
}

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

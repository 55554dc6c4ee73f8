#include "config_fields.h"

#include <algorithm>
#include <cmath>

namespace bstune::io {

std::string ChoiceMessage(std::span<const char* const> choices) {
  std::string list;
  for (size_t i = 0; i < choices.size(); ++i) {
    if (i > 0) list += i + 1 == choices.size() ? " or " : ", ";
    list += "\"" + std::string(choices[i]) + "\"";
  }
  return "must be " + list;
}

namespace {

void CheckBound(const Node& node, const std::string& key, FieldBound bound, double v) {
  switch (bound) {
    case FieldBound::kAny:
      return;
    case FieldBound::kPositive:
      if (!(v > 0.0)) node.Fail(key, "must be > 0");
      return;
    case FieldBound::kNonNegative:
      if (!(v >= 0.0)) node.Fail(key, "must be >= 0");
      return;
    case FieldBound::kAtLeastOne:
      if (!(v >= 1.0)) node.Fail(key, "must be >= 1");
      return;
    case FieldBound::kFinitePositive:
      if (!(v > 0.0) || !std::isfinite(v)) node.Fail(key, "must be finite and > 0");
      return;
  }
}

// One of the spellings, as its index (a kString's as itself).
FieldValue ReadChoice(const Node& node, const FieldSpec& spec) {
  const std::string v = node.String(spec.name);
  const auto found = std::find(spec.choices.begin(), spec.choices.end(), v);
  if (found == spec.choices.end()) {
    node.Fail(spec.name, ChoiceMessage(spec.choices) + " (got \"" + v + "\")");
  }
  if (spec.type == FieldType::kString) return v;
  return static_cast<int64_t>(found - spec.choices.begin());
}

}  // namespace

FieldValue ReadFieldValue(const Node& node, const FieldSpec& spec) {
  const std::string key = spec.name;
  switch (spec.type) {
    case FieldType::kNumber: {
      const double v = node.Number(key);
      CheckBound(node, key, spec.bound, v);
      return v;
    }
    case FieldType::kInteger: {
      if (!node.Has(key)) node.Fail(key, "missing (an integer is required)");
      const int v = node.Integer(key, 0);
      CheckBound(node, key, spec.bound, v);
      return int64_t{v};
    }
    case FieldType::kUnsigned:
      if (!node.Has(key)) node.Fail(key, "missing (a non-negative integer is required)");
      return node.Unsigned(key, 0);
    case FieldType::kBool:
      if (!node.Has(key)) node.Fail(key, "missing (true or false is required)");
      return node.Bool(key, false);
    case FieldType::kString:
      if (!spec.choices.empty()) return ReadChoice(node, spec);
      return node.String(key);
    case FieldType::kChoice:
      return ReadChoice(node, spec);
    case FieldType::kNumbers: {
      std::vector<double> v = node.Numbers(key);
      if (spec.length > 0 && static_cast<int>(v.size()) != spec.length) {
        std::string names;
        for (const char* c : spec.choices) names += (names.empty() ? "" : ", ") + std::string(c);
        node.Fail(key, "needs " + std::to_string(spec.length) + " entries" +
                           (names.empty() ? " (got " + std::to_string(v.size()) + ")"
                                          : " (" + names + ")"));
      }
      for (size_t i = 0; i < v.size(); ++i) {
        CheckBound(node, key + "[" + std::to_string(i) + "]", spec.bound, v[i]);
      }
      return v;
    }
  }
  node.Fail(key, "unknown field type");
}

Json FieldJson(const FieldSpec& spec, const FieldValue& value) {
  switch (spec.type) {
    case FieldType::kNumber:
      return JsonNumber(std::get<double>(value));
    case FieldType::kChoice:
      return spec.choices[static_cast<size_t>(std::get<int64_t>(value))];
    case FieldType::kNumbers: {
      Json out = Json::array();
      for (double v : std::get<std::vector<double>>(value)) out.push_back(JsonNumber(v));
      return out;
    }
    default:
      return std::visit([](const auto& v) { return Json(v); }, value);
  }
}

}  // namespace bstune::io

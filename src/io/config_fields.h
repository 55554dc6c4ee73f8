// Internal: a config struct's fields as one table (key, type, bound, default), which the reader,
// the writer and the error messages use, as the controller parameters have it (ParamInfo). The
// default is the struct's value when the reader starts: a key that is absent (or null) keeps it
// (null is how the writer gives ±∞ and NaN, which a default may be and a given value not).
#pragma once

#include <array>
#include <cstdint>
#include <set>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <variant>
#include <vector>

#include "json_config.h"

namespace bstune::io {

enum class FieldType {
  kNumber,    ///< a finite double; null (or absent) keeps the default, which may be ±∞ or NaN
  kInteger,   ///< an int
  kUnsigned,  ///< a uint64_t (a seed)
  kBool,
  kString,   ///< with `choices`: one of them
  kChoice,   ///< an enum whose values 0, 1, … are spelled `choices`
  kNumbers,  ///< a std::vector<double> (any length) or a std::array<double, length>
};

/// A bound the reader checks, with its message.
enum class FieldBound {
  kAny,
  kPositive,        ///< "must be > 0"
  kNonNegative,     ///< "must be >= 0"
  kAtLeastOne,      ///< "must be >= 1"
  kFinitePositive,  ///< "must be finite and > 0"
};

using FieldValue = std::variant<double, int64_t, uint64_t, bool, std::string, std::vector<double>>;

/// What a field is, apart from where it lives.
struct FieldSpec {
  const char* group = "";               ///< "" or the sub-object that holds it ("tyre", "camera")
  const char* name = "";                ///< the JSON key
  FieldType type = FieldType::kNumber;  ///< set by Field from the member's type
  FieldBound bound = FieldBound::kAny;
  bool required = false;  ///< no default: the key must be given
  int length = 0;         ///< kNumbers: a fixed length (0 = any)
  /// kChoice, kString: the spellings (an enum's in the order of its values); what `length`'s
  /// message names for kNumbers ("c0, c1, c2, c3").
  std::span<const char* const> choices = {};
  const char* doc = "";  ///< meaning and unit
};

template <class S>
struct ConfigField : FieldSpec {
  FieldValue (*get)(const S&);
  void (*set)(S&, const FieldValue&);
};

/// The value of `spec`'s key in `node` (which must have it), checked against its type and bound.
FieldValue ReadFieldValue(const Node& node, const FieldSpec& spec);
/// The value as JSON (null for a number that is not finite).
Json FieldJson(const FieldSpec& spec, const FieldValue& value);
/// "must be \"a\", \"b\" or \"c\"".
std::string ChoiceMessage(std::span<const char* const> choices);

namespace field_internal {

template <class M>
struct MemberOf;
template <class C, class T>
struct MemberOf<T C::*> {
  using Class = C;
  using Type = T;
};

template <auto M, auto... Rest>
constexpr auto& Follow(auto& s) {
  if constexpr (sizeof...(Rest) == 0) {
    return s.*M;
  } else {
    return Follow<Rest...>(s.*M);
  }
}

template <auto M, auto... Rest>
struct Last {
  using Type = typename Last<Rest...>::Type;
};
template <auto M>
struct Last<M> {
  using Type = typename MemberOf<decltype(M)>::Type;
};

template <class T>
struct IsArray : std::false_type {};
template <size_t N>
struct IsArray<std::array<double, N>> : std::true_type {
  static constexpr int kLength = static_cast<int>(N);
};

template <class T>
constexpr FieldType TypeOf() {
  if constexpr (std::is_same_v<T, double>) return FieldType::kNumber;
  if constexpr (std::is_same_v<T, int>) return FieldType::kInteger;
  if constexpr (std::is_same_v<T, uint64_t>) return FieldType::kUnsigned;
  if constexpr (std::is_same_v<T, bool>) return FieldType::kBool;
  if constexpr (std::is_same_v<T, std::string>) return FieldType::kString;
  if constexpr (std::is_enum_v<T>) return FieldType::kChoice;
  if constexpr (std::is_same_v<T, std::vector<double>> || IsArray<T>::value) {
    return FieldType::kNumbers;
  }
}

template <class T>
FieldValue Get(const T& v) {
  if constexpr (std::is_same_v<T, int>) {
    return int64_t{v};
  } else if constexpr (std::is_enum_v<T>) {
    return static_cast<int64_t>(v);
  } else if constexpr (IsArray<T>::value) {
    return std::vector<double>(v.begin(), v.end());
  } else {
    return v;
  }
}

template <class T>
void Set(T& member, const FieldValue& v) {
  if constexpr (std::is_same_v<T, int>) {
    member = static_cast<int>(std::get<int64_t>(v));
  } else if constexpr (std::is_enum_v<T>) {
    member = static_cast<T>(std::get<int64_t>(v));
  } else if constexpr (IsArray<T>::value) {
    const auto& values = std::get<std::vector<double>>(v);
    for (size_t i = 0; i < member.size(); ++i) member[i] = values[i];
  } else {
    member = std::get<T>(v);
  }
}

}  // namespace field_internal

/// The field at the member path `Path…` (&S::timing, &Timing::duration_s) of key `group.name`.
template <auto First, auto... Path>
constexpr auto Field(FieldSpec spec) {
  using S = typename field_internal::MemberOf<decltype(First)>::Class;
  using T = typename field_internal::Last<First, Path...>::Type;
  spec.type = field_internal::TypeOf<T>();
  if constexpr (field_internal::IsArray<T>::value)
    spec.length = field_internal::IsArray<T>::kLength;
  ConfigField<S> f{spec, nullptr, nullptr};
  f.get = [](const S& s) { return field_internal::Get(field_internal::Follow<First, Path...>(s)); };
  f.set = [](S& s, const FieldValue& v) {
    field_internal::Set(field_internal::Follow<First, Path...>(s), v);
  };
  return f;
}

/// The keys of a node that holds the table's fields of `group`: at the top (group ""), the
/// groups' names too.
template <class S>
std::set<std::string> FieldKeys(std::span<const ConfigField<S>> table,
                                std::string_view group = "") {
  std::set<std::string> keys;
  for (const ConfigField<S>& f : table) {
    if (f.group == group) {
      keys.insert(f.name);
    } else if (group.empty()) {
      keys.insert(f.group);
    }
  }
  return keys;
}

/// Reads an object: a key neither in the table nor in `extra` fails (as does one inside a
/// group's sub-object), each field present is read into *s in the table's order (a required one
/// absent fails), an absent one keeps *s's value; `skip` names fields the caller reads itself.
template <class S>
void ReadFields(const Node& node, std::span<const ConfigField<S>> table, S* s,
                const std::set<std::string>& extra = {}, const std::set<std::string>& skip = {}) {
  std::set<std::string> keys = FieldKeys(table);
  keys.insert(extra.begin(), extra.end());
  node.RejectUnknownKeys(keys);
  std::set<std::string_view> checked;
  for (const ConfigField<S>& f : table) {
    if (skip.count(f.name)) continue;
    const std::string_view group = f.group;
    if (!group.empty()) {
      if (!node.Has(f.group)) continue;
      const Node sub = node.Object(f.group);
      if (checked.insert(group).second) sub.RejectUnknownKeys(FieldKeys(table, group));
      if (sub.Has(f.name)) f.set(*s, ReadFieldValue(sub, f));
      continue;
    }
    if (node.Has(f.name)) {
      f.set(*s, ReadFieldValue(node, f));
    } else if (f.required) {
      ReadFieldValue(node, f);  // fails: "missing (… is required)"
    }
  }
}

/// The table's fields of *s as JSON, a group's as a sub-object.
template <class S>
Json WriteFields(std::span<const ConfigField<S>> table, const S& s) {
  Json out = Json::object();
  for (const ConfigField<S>& f : table) {
    Json& at = *f.group ? out[f.group] : out;
    at[f.name] = FieldJson(f, f.get(s));
  }
  return out;
}

}  // namespace bstune::io

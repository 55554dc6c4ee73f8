// modelDescription.xml through expat: one pass, the elements that bstune needs, every other
// element and attribute skipped (vendor annotations, the model structure's outputs). An error
// inside a callback stops the parser and is thrown after it returns: no exception crosses expat.
#include "fmi/model_description.h"

#include <expat.h>

#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <map>
#include <optional>

#include "bstune/common.h"
#include "fmi/printf.h"

namespace bstune::fmi {

const Variable* ModelDescription::Find(std::string_view name) const {
  for (const Variable& v : variables) {
    if (v.name == name) return &v;
  }
  return nullptr;
}

namespace {

constexpr const char* kBaseUnits[8] = {"kg", "m", "s", "A", "K", "mol", "cd", "rad"};

struct Reader {
  XML_Parser parser = nullptr;
  std::string origin;
  ModelDescription md;
  std::vector<std::string> path;                  // the open elements
  std::map<std::string, std::string> type_units;  // SimpleType name → its unit
  std::vector<std::string> declared_types;        // per variable
  std::string open_unit, open_type;               // the Unit / SimpleType being read
  std::string error;
  bool seen_root = false;
  bool v3 = false;                              // FMI 3.0: variables by type element
  std::vector<long long> derivative_vrs;        // FMI 3.0: a variable's `derivative` (a VR), or -1
  std::vector<long long> state_derivative_vrs;  // FMI 3.0: ContinuousStateDerivative VRs

  int Line() const { return static_cast<int>(XML_GetCurrentLineNumber(parser)); }
  void Fail(const std::string& field, const std::string& message) {
    if (!error.empty()) return;
    error = Format("line %d: %s: %s", Line(), field.c_str(), message.c_str());
    XML_StopParser(parser, XML_FALSE);
  }
  bool Parent(const char* name) const { return path.size() >= 1 && path.back() == name; }
};

std::optional<std::string_view> Attr(const char** attrs, const char* name) {
  for (int i = 0; attrs[i]; i += 2) {
    if (std::strcmp(attrs[i], name) == 0) return std::string_view(attrs[i + 1]);
  }
  return std::nullopt;
}

bool ParseNumber(std::string_view s, double* out) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '+')) s.remove_prefix(1);
  while (!s.empty() && s.back() == ' ') s.remove_suffix(1);
  if (s.empty()) return false;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), *out);
  return ec == std::errc() && end == s.data() + s.size();
}

bool ParseInt(std::string_view s, long long lo, long long hi, long long* out) {
  double d = 0.0;
  if (!ParseNumber(s, &d) || d != static_cast<double>(static_cast<long long>(d))) return false;
  *out = static_cast<long long>(d);
  return *out >= lo && *out <= hi;
}

// xs:boolean; `fallback` when absent.
bool BoolAttr(Reader* r, const char** attrs, const char* name, bool fallback) {
  const auto v = Attr(attrs, name);
  if (!v) return fallback;
  if (*v == "true" || *v == "1") return true;
  if (*v == "false" || *v == "0") return false;
  r->Fail(name, "expected true or false (got \"" + std::string(*v) + "\")");
  return fallback;
}

void ReadRoot(Reader* r, const char** attrs) {
  r->seen_root = true;
  const auto version = Attr(attrs, "fmiVersion");
  if (!version) return r->Fail("fmiModelDescription.fmiVersion", "missing");
  r->md.fmi_version = std::string(*version);
  r->v3 = r->md.fmi_version.rfind("3.", 0) == 0;
  r->md.model_name = std::string(Attr(attrs, "modelName").value_or(""));
  const auto guid = Attr(attrs, "guid");
  const auto token = Attr(attrs, "instantiationToken");  // FMI 3.0's name for it
  r->md.guid = std::string(guid ? *guid : token.value_or(""));
  if (const auto n = Attr(attrs, "numberOfEventIndicators")) {
    long long v = 0;
    if (!ParseInt(*n, 0, 1 << 20, &v)) {
      return r->Fail("fmiModelDescription.numberOfEventIndicators", "expected a count");
    }
    r->md.num_event_indicators = static_cast<int>(v);
  }
}

void ReadInterface(Reader* r, const char* element, const char** attrs, Interface* out) {
  if (out->present) return r->Fail(element, "appears twice");
  const auto id = Attr(attrs, "modelIdentifier");
  if (!id || id->empty()) return r->Fail(std::string(element) + ".modelIdentifier", "missing");
  for (char c : *id) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_')) {
      return r->Fail(std::string(element) + ".modelIdentifier",
                     "must be a C identifier (got \"" + std::string(*id) + "\")");
    }
  }
  out->present = true;
  out->model_identifier = std::string(*id);
  out->once_per_process = BoolAttr(r, attrs, "canBeInstantiatedOnlyOncePerProcess", false);
  out->provides_directional_derivative = BoolAttr(
      r, attrs, r->v3 ? "providesDirectionalDerivatives" : "providesDirectionalDerivative", false);
  out->completed_integrator_step_not_needed =
      r->v3 ? !BoolAttr(r, attrs, "needsCompletedIntegratorStep", false)
            : BoolAttr(r, attrs, "completedIntegratorStepNotNeeded", false);
}

void ReadBaseUnit(Reader* r, const char** attrs) {
  Unit& u = r->md.units[r->open_unit];
  u.has_base = true;
  for (int i = 0; i < 8; ++i) {
    if (const auto v = Attr(attrs, kBaseUnits[i])) {
      long long e = 0;
      if (!ParseInt(*v, -100, 100, &e)) {
        return r->Fail(Format("Unit \"%s\".BaseUnit.%s", r->open_unit.c_str(), kBaseUnits[i]),
                       "expected an integer exponent");
      }
      u.exponents[static_cast<size_t>(i)] = static_cast<int>(e);
    }
  }
  for (const char* name : {"factor", "offset"}) {
    if (const auto v = Attr(attrs, name)) {
      double d = 0.0;
      if (!ParseNumber(*v, &d) || !std::isfinite(d) || (name[0] == 'f' && d == 0.0)) {
        return r->Fail(Format("Unit \"%s\".BaseUnit.%s", r->open_unit.c_str(), name),
                       "expected a finite number (a non-zero factor)");
      }
      (name[0] == 'f' ? u.factor : u.offset) = d;
    }
  }
}

void ReadScalarVariable(Reader* r, const char** attrs) {
  r->derivative_vrs.push_back(-1);
  if (r->md.variables.size() >= kMaxVariables) {
    return r->Fail("ModelVariables", Format("more than %zu variables", kMaxVariables));
  }
  Variable v;
  v.line = r->Line();
  const auto name = Attr(attrs, "name");
  if (!name || name->empty()) return r->Fail("ScalarVariable.name", "missing");
  v.name = std::string(*name);
  const auto vr = Attr(attrs, "valueReference");
  long long ref = 0;
  if (!vr || !ParseInt(*vr, 0, 0xffffffffLL, &ref)) {
    return r->Fail("ScalarVariable \"" + v.name + "\".valueReference",
                   "missing or not an unsigned 32-bit integer");
  }
  v.value_reference = static_cast<unsigned>(ref);
  v.causality = std::string(Attr(attrs, "causality").value_or("local"));
  v.variability = std::string(Attr(attrs, "variability").value_or("continuous"));
  r->md.variables.push_back(std::move(v));
  r->declared_types.emplace_back();
}

void ReadVariableType(Reader* r, const char* element, const char** attrs) {
  if (r->md.variables.empty()) return r->Fail(element, "outside a variable");
  Variable& v = r->md.variables.back();
  if (!v.type.empty()) return r->Fail("ScalarVariable \"" + v.name + "\"", "has two types");
  v.type = element;
  v.unit = std::string(Attr(attrs, "unit").value_or(""));
  r->declared_types.back() = std::string(Attr(attrs, "declaredType").value_or(""));
  if (const auto d = Attr(attrs, "derivative")) {
    long long i = 0;
    // FMI 2.0: the state's 1-based index; FMI 3.0: its value reference.
    if (r->v3 ? !ParseInt(*d, 0, 0xffffffffLL, &i)
              : !ParseInt(*d, 1, static_cast<long long>(kMaxVariables), &i)) {
      return r->Fail("\"" + v.name + "\"." + element + ".derivative",
                     r->v3 ? "expected a value reference" : "expected an index");
    }
    if (r->v3) {
      r->derivative_vrs.back() = i;
    } else {
      v.derivative_of = static_cast<int>(i);
    }
  }
  if (const auto start = Attr(attrs, "start"); start && v.type != "String") {
    v.has_start = true;
    if (*start == "true") {
      v.start = 1.0;
    } else if (*start == "false") {
      v.start = 0.0;
    } else if (!ParseNumber(*start, &v.start)) {
      if (r->v3) {  // an array's starts ("0 0 0"): the array is not mapped
        v.has_start = false;
        return;
      }
      return r->Fail("ScalarVariable \"" + v.name + "\"." + element + ".start",
                     "expected a number (got \"" + std::string(*start) + "\")");
    }
  }
}

void ReadDerivative(Reader* r, const char** attrs) {
  const auto index = Attr(attrs, "index");
  long long i = 0;
  if (!index || !ParseInt(*index, 1, static_cast<long long>(kMaxVariables), &i)) {
    return r->Fail("ModelStructure.Derivatives.Unknown.index", "missing or not an index");
  }
  r->md.derivatives.push_back(static_cast<int>(i));
}

void XMLCALL Start(void* data, const char* element, const char** attrs) {
  auto* r = static_cast<Reader*>(data);
  const std::string el = element;
  // After an error expat may still deliver the callbacks of the buffer's rest: nothing is read.
  if (!r->error.empty()) return;
  if (r->path.empty()) {
    if (el != "fmiModelDescription") {
      r->Fail(el, "the root element must be fmiModelDescription");
    } else {
      ReadRoot(r, attrs);
    }
  } else if (r->path.size() == 1 && el == "CoSimulation") {
    ReadInterface(r, element, attrs, &r->md.co_simulation);
  } else if (r->path.size() == 1 && el == "ModelExchange") {
    ReadInterface(r, element, attrs, &r->md.model_exchange);
  } else if (el == "Unit" && r->Parent("UnitDefinitions")) {
    const auto name = Attr(attrs, "name");
    if (!name) return r->Fail("UnitDefinitions.Unit.name", "missing");
    if (r->md.units.size() >= kMaxUnits) return r->Fail("UnitDefinitions", "too many units");
    r->open_unit = std::string(*name);
    r->md.units[r->open_unit];
  } else if (el == "BaseUnit" && r->Parent("Unit") && !r->open_unit.empty()) {
    ReadBaseUnit(r, attrs);
  } else if (el == "SimpleType" && r->Parent("TypeDefinitions")) {
    r->open_type = std::string(Attr(attrs, "name").value_or(""));
  } else if ((el == "Real" || el == "Float64") && r->Parent("SimpleType")) {
    if (r->type_units.size() >= kMaxUnits) return r->Fail("TypeDefinitions", "too many types");
    r->type_units[r->open_type] = std::string(Attr(attrs, "unit").value_or(""));
  } else if (r->v3 && r->Parent("TypeDefinitions") && el.size() > 4 &&
             el.compare(el.size() - 4, 4, "Type") == 0) {  // Float64Type name="…" unit="…"
    if (r->type_units.size() >= kMaxUnits) return r->Fail("TypeDefinitions", "too many types");
    r->type_units[std::string(Attr(attrs, "name").value_or(""))] =
        std::string(Attr(attrs, "unit").value_or(""));
  } else if (r->v3 && el == "ScalarVariable") {
    return r->Fail(el, "an FMI 2.0 element in an FMI 3.0 model description (fmiVersion \"" +
                           r->md.fmi_version + "\")");
  } else if (r->v3 && r->Parent("ModelVariables")) {  // <Float64 name=… valueReference=… …/>
    ReadScalarVariable(r, attrs);
    if (r->error.empty()) ReadVariableType(r, element, attrs);
  } else if (r->v3 && el == "Dimension" && r->path.size() >= 2 &&
             r->path[r->path.size() - 2] == "ModelVariables" && !r->md.variables.empty()) {
    Variable& v = r->md.variables.back();
    if (v.type.find('[') == std::string::npos) v.type += "[]";  // an array: not mapped
  } else if (r->v3 && el == "ContinuousStateDerivative" && r->Parent("ModelStructure")) {
    long long vr = 0;
    const auto a = Attr(attrs, "valueReference");
    if (!a || !ParseInt(*a, 0, 0xffffffffLL, &vr)) {
      return r->Fail("ModelStructure.ContinuousStateDerivative.valueReference",
                     "missing or not a value reference");
    }
    if (r->state_derivative_vrs.size() >= kMaxVariables) return r->Fail(el, "too many");
    r->state_derivative_vrs.push_back(vr);
  } else if (el == "ScalarVariable" && r->Parent("ModelVariables")) {
    ReadScalarVariable(r, attrs);
  } else if (r->Parent("ScalarVariable") && (el == "Real" || el == "Integer" || el == "Boolean" ||
                                             el == "String" || el == "Enumeration")) {
    ReadVariableType(r, element, attrs);
  } else if (el == "Unknown" && r->Parent("Derivatives")) {
    ReadDerivative(r, attrs);
  }
  if (r->path.size() >= 64) return r->Fail(el, "elements nested deeper than 64");
  r->path.push_back(el);
}

void XMLCALL End(void* data, const char* /*element*/) {
  auto* r = static_cast<Reader*>(data);
  if (r->error.empty() && !r->path.empty()) r->path.pop_back();
}

// FMI 3.0 names states and derivatives by value reference: as FMI 2.0's 1-based indices.
void ResolveValueReferences(Reader* r) {
  ModelDescription& md = r->md;
  std::map<long long, int> index;  // value reference → 1-based index of its first variable
  for (size_t i = 0; i < md.variables.size(); ++i) {
    index.emplace(md.variables[i].value_reference, static_cast<int>(i + 1));
  }
  for (size_t i = 0; i < md.variables.size(); ++i) {
    const long long vr = r->derivative_vrs[i];
    if (vr < 0) continue;
    const auto it = index.find(vr);
    if (it == index.end()) {
      throw ConfigError(
          r->origin,
          Format("line %d: \"%s\".derivative", md.variables[i].line, md.variables[i].name.c_str()),
          Format("value reference %lld names no variable", vr));
    }
    md.variables[i].derivative_of = it->second;
  }
  for (long long vr : r->state_derivative_vrs) {
    const auto it = index.find(vr);
    if (it == index.end()) {
      throw ConfigError(r->origin, "ModelStructure.ContinuousStateDerivative",
                        Format("value reference %lld names no variable", vr));
    }
    md.derivatives.push_back(it->second);
  }
}

// After the document: declared types' units, every variable typed, the derivatives' indices.
void Finish(Reader* r) {
  ModelDescription& md = r->md;
  for (size_t i = 0; i < md.variables.size(); ++i) {
    Variable& v = md.variables[i];
    if (v.type.empty()) {
      throw ConfigError(r->origin, Format("line %d: ScalarVariable \"%s\"", v.line, v.name.c_str()),
                        "has no type element (Real, Integer, Boolean, String, Enumeration)");
    }
    const std::string& declared = r->declared_types[i];
    if (v.unit.empty() && !declared.empty()) {
      const auto it = r->type_units.find(declared);
      if (it == r->type_units.end()) {
        throw ConfigError(
            r->origin,
            Format("line %d: ScalarVariable \"%s\".declaredType", v.line, v.name.c_str()),
            "\"" + declared + "\" is not in TypeDefinitions");
      }
      v.unit = it->second;
    }
  }
  const int count = static_cast<int>(md.variables.size());
  if (r->v3) ResolveValueReferences(r);
  for (int index : md.derivatives) {
    if (index > count || (md.variables[static_cast<size_t>(index - 1)].type != "Real" &&
                          md.variables[static_cast<size_t>(index - 1)].type != "Float64")) {
      throw ConfigError(r->origin, Format("ModelStructure.Derivatives.Unknown.index %d", index),
                        "names no Real variable");
    }
    const Variable& d = md.variables[static_cast<size_t>(index - 1)];
    if (d.derivative_of > count) {
      throw ConfigError(
          r->origin,
          Format("line %d: ScalarVariable \"%s\".Real.derivative", d.line, d.name.c_str()),
          Format("%d names no variable", d.derivative_of));
    }
  }
}

}  // namespace

ModelDescription ParseModelDescription(std::string_view text, const std::string& origin) {
  if (text.size() > kMaxModelDescriptionBytes) {
    throw ConfigError(origin, "", Format("larger than %zu bytes", kMaxModelDescriptionBytes));
  }
  Reader r;
  r.origin = origin;
  r.parser = XML_ParserCreate(nullptr);
  if (!r.parser) throw ConfigError(origin, "", "cannot create an XML parser");
  XML_SetUserData(r.parser, &r);
  XML_SetElementHandler(r.parser, Start, End);
  const XML_Status status =
      XML_Parse(r.parser, text.data(), static_cast<int>(text.size()), XML_TRUE);
  std::string message;
  if (!r.error.empty()) {
    message = r.error;
  } else if (status != XML_STATUS_OK) {
    message = Format("line %d: %s", static_cast<int>(XML_GetCurrentLineNumber(r.parser)),
                     XML_ErrorString(XML_GetErrorCode(r.parser)));
  }
  XML_ParserFree(r.parser);
  r.parser = nullptr;
  if (!message.empty()) throw ConfigError(origin, "", "not a model description: " + message);
  if (!r.seen_root) throw ConfigError(origin, "", "not a model description: no root element");
  Finish(&r);
  return std::move(r.md);
}

}  // namespace bstune::fmi

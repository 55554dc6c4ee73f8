// The binary of every controller FMU that `bstune export-fmu` writes (FMI 2.0 co-simulation):
// it reads its configuration from the FMU's resources (fmi/controller_fmu_config.h), builds the
// control law of bstune::control at fmi2ExitInitializationMode from its parameters' values, and
// takes one controller sample per period in fmi2DoStep: the inputs at the step's start, the
// output held over the period. Links bstune::control only; no exception leaves an FMI function.
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <exception>
#include <memory>
#include <string>
#include <vector>

#include "bstune/common.h"
#include "fmi/controller_fmu_config.h"
#include "fmi/fmi2_api.h"

namespace {

using bstune::ControlInput;
using bstune::ControlLawState;
using bstune::ControlOutput;
using bstune::fmi::BuiltController;
using bstune::fmi::ControllerFmuConfig;
using bstune::fmi::ControllerFmuVariable;
using Role = ControllerFmuVariable::Role;

constexpr size_t kMaxConfigBytes = size_t{1} << 20;

struct Controller {
  fmi2CallbackFunctions callbacks{};
  std::string name;
  ControllerFmuConfig config;
  std::vector<ControllerFmuVariable> variables;
  std::vector<double> x, w, w_dot, y_d, diagnostics;
  double u = 0.0;
  BuiltController built;
  ControlLawState state;
  bool initialised = false;
  double time = 0.0;
};

void Log(Controller* c, fmi2Status status, const std::string& message) {
  if (c->callbacks.logger) {
    c->callbacks.logger(c->callbacks.componentEnvironment, c->name.c_str(), status,
                        status == fmi2OK ? "logAll" : "logStatusError", "%s", message.c_str());
  }
}

// The resources folder of a "file://" URI (an FMU unpacked on this machine), as a path.
std::string ResourcesPath(const char* uri) {
  std::string u = uri ? uri : "";
  if (u.rfind("file://", 0) == 0) u = u.substr(7);
  if (u.rfind("localhost/", 0) == 0) u = u.substr(9);
  std::string path;  // %XX escapes decoded
  for (size_t i = 0; i < u.size(); ++i) {
    if (u[i] == '%' && i + 2 < u.size()) {
      path += static_cast<char>(std::strtol(u.substr(i + 1, 2).c_str(), nullptr, 16));
      i += 2;
    } else {
      path += u[i];
    }
  }
  if (!path.empty() && path.back() != '/') path += '/';
  return path;
}

bool ReadConfig(Controller* c, const char* resources) {
  const std::string path = ResourcesPath(resources) + bstune::fmi::kControllerConfigFile;
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) {
    Log(c, fmi2Error, "cannot open " + path);
    return false;
  }
  std::string text;
  char chunk[4096];
  size_t got = 0;
  while ((got = std::fread(chunk, 1, sizeof chunk, f)) > 0 && text.size() < kMaxConfigBytes) {
    text.append(chunk, got);
  }
  std::fclose(f);
  c->config = bstune::fmi::ReadControllerFmuConfig(text);
  // The law's diagnostics' names: from a law built on the exported values.
  BuiltController probe = bstune::fmi::BuildController(c->config);
  c->variables = bstune::fmi::ControllerFmuVariables(c->config, probe.law->DiagnosticNames());
  c->x.assign(static_cast<size_t>(c->config.n), 0.0);
  c->w.assign(static_cast<size_t>(c->config.num_w), 0.0);
  c->w_dot = c->w;
  c->y_d.assign(static_cast<size_t>(c->config.r + 2), 0.0);
  c->diagnostics.assign(probe.law->DiagnosticNames().size(), 0.0);
  return true;
}

// Runs f, turning an exception into fmi2Error with its message in the log.
template <class F>
fmi2Status Guard(fmi2Component component, F f) {
  auto* c = static_cast<Controller*>(component);
  if (!c) return fmi2Error;
  try {
    return f(c);
  } catch (const std::exception& e) {
    Log(c, fmi2Error, e.what());
    return fmi2Error;
  }
}

double* Slot(Controller* c, const ControllerFmuVariable& v) {
  const auto i = static_cast<size_t>(v.index);
  switch (v.role) {
    case Role::kX:
      return &c->x[i];
    case Role::kW:
      return &c->w[i];
    case Role::kWDot:
      return &c->w_dot[i];
    case Role::kYd:
      return &c->y_d[i];
    case Role::kOutput:
      return &c->u;
    case Role::kDiagnostic:
      return &c->diagnostics[i];
    case Role::kParameter:
      return &c->config.numbers[i].second;
  }
  return nullptr;
}

}  // namespace

extern "C" {

#define BSTUNE_EXPORT __attribute__((visibility("default")))

BSTUNE_EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String /*guid*/,
                                            fmi2String resources,
                                            const fmi2CallbackFunctions* functions,
                                            fmi2Boolean /*visible*/, fmi2Boolean /*logging*/) {
  auto c = std::make_unique<Controller>();
  if (functions) c->callbacks = *functions;
  c->name = name ? name : "";
  if (type != fmi2CoSimulation) {
    Log(c.get(), fmi2Error, "this FMU is co-simulation only");
    return nullptr;
  }
  try {
    if (!ReadConfig(c.get(), resources)) return nullptr;
  } catch (const std::exception& e) {
    Log(c.get(), fmi2Error, e.what());
    return nullptr;
  }
  return c.release();
}

BSTUNE_EXPORT void fmi2FreeInstance(fmi2Component c) { delete static_cast<Controller*>(c); }

BSTUNE_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean, fmi2Real,
                                             fmi2Real start, fmi2Boolean, fmi2Real) {
  return Guard(component, [&](Controller* c) {
    c->time = start;
    return fmi2OK;
  });
}

BSTUNE_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component component) {
  return Guard(component, [](Controller*) { return fmi2OK; });
}

BSTUNE_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component component) {
  return Guard(component, [](Controller* c) {
    c->built = bstune::fmi::BuildController(c->config);  // the parameters as set
    c->built.law->Reset(&c->state);
    c->initialised = true;
    return fmi2OK;
  });
}

BSTUNE_EXPORT fmi2Status fmi2Terminate(fmi2Component component) {
  return Guard(component, [](Controller*) { return fmi2OK; });
}

BSTUNE_EXPORT fmi2Status fmi2Reset(fmi2Component component) {
  return Guard(component, [](Controller* c) {
    c->initialised = false;
    c->built = {};
    c->u = 0.0;
    std::fill(c->diagnostics.begin(), c->diagnostics.end(), 0.0);
    std::fill(c->x.begin(), c->x.end(), 0.0);
    std::fill(c->w.begin(), c->w.end(), 0.0);
    std::fill(c->w_dot.begin(), c->w_dot.end(), 0.0);
    std::fill(c->y_d.begin(), c->y_d.end(), 0.0);
    for (const ControllerFmuVariable& v : c->variables) {
      if (v.role == Role::kParameter)
        c->config.numbers[static_cast<size_t>(v.index)].second = v.start;
    }
    return fmi2OK;
  });
}

BSTUNE_EXPORT fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[],
                                     size_t nvr, fmi2Real value[]) {
  return Guard(component, [&](Controller* c) {
    for (size_t i = 0; i < nvr; ++i) {
      if (vr[i] >= c->variables.size()) return fmi2Error;
      value[i] = *Slot(c, c->variables[vr[i]]);
    }
    return fmi2OK;
  });
}

BSTUNE_EXPORT fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[],
                                     size_t nvr, const fmi2Real value[]) {
  return Guard(component, [&](Controller* c) {
    for (size_t i = 0; i < nvr; ++i) {
      if (vr[i] >= c->variables.size()) return fmi2Error;
      const ControllerFmuVariable& v = c->variables[vr[i]];
      if (v.role == Role::kOutput || v.role == Role::kDiagnostic) {
        Log(c, fmi2Error, v.name + " is an output");
        return fmi2Error;
      }
      if (v.role == Role::kParameter && c->initialised) {
        Log(c, fmi2Error, v.name + ": a parameter is set before initialisation");
        return fmi2Error;
      }
      *Slot(c, v) = value[i];
    }
    return fmi2OK;
  });
}

BSTUNE_EXPORT fmi2Status fmi2DoStep(fmi2Component component, fmi2Real t, fmi2Real h,
                                    fmi2Boolean /*no_set_prior*/) {
  return Guard(component, [&](Controller* c) {
    if (!c->initialised) return fmi2Error;
    const double period = c->config.Get("period_s");
    const double samples = std::round(h / period);
    if (!(samples >= 1.0) || std::abs(samples * period - h) > 1e-9 * period || samples > 1e9) {
      Log(c, fmi2Error,
          "the communication step must be a multiple of the period " + std::to_string(period) +
              " s");
      return fmi2Error;
    }
    ControlInput in;
    in.x = c->x.data();
    in.w = c->w.data();
    in.w_dot = c->w_dot.data();
    in.y_d = c->y_d.data();
    ControlOutput out;
    for (long k = 0; k < static_cast<long>(samples); ++k) {
      in.t = t + static_cast<double>(k) * period;
      c->built.law->Step(in, &c->state, &out);
    }
    c->u = out.u;
    for (size_t i = 0; i < c->diagnostics.size(); ++i) c->diagnostics[i] = out.diagnostics[i];
    c->time = t + h;
    if (!out.finite) {
      Log(c, fmi2Discard, "a non-finite input or result at t = " + std::to_string(t));
      return fmi2Discard;
    }
    return fmi2OK;
  });
}

BSTUNE_EXPORT const char* fmi2GetTypesPlatform(void) { return "default"; }
BSTUNE_EXPORT const char* fmi2GetVersion(void) { return "2.0"; }
BSTUNE_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component, fmi2Boolean, size_t,
                                             const fmi2String[]) {
  return fmi2OK;
}

// The rest of the FMI 2.0 co-simulation interface, which this FMU does not use: no Integer,
// Boolean or String variables, no saved states, no input derivatives, no asynchronous steps.
#define BSTUNE_NO_VARIABLES(function, values)                                              \
  BSTUNE_EXPORT fmi2Status function(fmi2Component, const fmi2ValueReference[], size_t nvr, \
                                    values) {                                              \
    return nvr == 0 ? fmi2OK : fmi2Error;                                                  \
  }
BSTUNE_NO_VARIABLES(fmi2GetInteger, fmi2Integer[])
BSTUNE_NO_VARIABLES(fmi2SetInteger, const fmi2Integer[])
BSTUNE_NO_VARIABLES(fmi2GetBoolean, fmi2Boolean[])
BSTUNE_NO_VARIABLES(fmi2SetBoolean, const fmi2Boolean[])
BSTUNE_NO_VARIABLES(fmi2GetString, fmi2String[])
BSTUNE_NO_VARIABLES(fmi2SetString, const fmi2String[])
#undef BSTUNE_NO_VARIABLES
BSTUNE_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component, fmi2FMUstate*) { return fmi2Error; }
BSTUNE_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component, fmi2FMUstate) { return fmi2Error; }
BSTUNE_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component, fmi2FMUstate*) { return fmi2Error; }
BSTUNE_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component, fmi2FMUstate, size_t*) {
  return fmi2Error;
}
BSTUNE_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component, fmi2FMUstate, fmi2Byte[], size_t) {
  return fmi2Error;
}
BSTUNE_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component, const fmi2Byte[], size_t,
                                                 fmi2FMUstate*) {
  return fmi2Error;
}
BSTUNE_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component, const fmi2ValueReference[],
                                                      size_t, const fmi2ValueReference[], size_t,
                                                      const fmi2Real[], fmi2Real[]) {
  return fmi2Error;
}
BSTUNE_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component, const fmi2ValueReference[],
                                                     size_t, const fmi2Integer[],
                                                     const fmi2Real[]) {
  return fmi2Error;
}
BSTUNE_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component, const fmi2ValueReference[],
                                                      size_t, const fmi2Integer[], fmi2Real[]) {
  return fmi2Error;
}
BSTUNE_EXPORT fmi2Status fmi2CancelStep(fmi2Component) { return fmi2Error; }
BSTUNE_EXPORT fmi2Status fmi2GetStatus(fmi2Component, const fmi2StatusKind, fmi2Status*) {
  return fmi2Discard;
}
BSTUNE_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind kind,
                                           fmi2Real* value) {
  if (kind != fmi2LastSuccessfulTime || !component) return fmi2Discard;
  *value = static_cast<Controller*>(component)->time;
  return fmi2OK;
}
BSTUNE_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component, const fmi2StatusKind, fmi2Integer*) {
  return fmi2Discard;
}
BSTUNE_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component, const fmi2StatusKind, fmi2Boolean*) {
  return fmi2Discard;
}
BSTUNE_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component, const fmi2StatusKind, fmi2String*) {
  return fmi2Discard;
}

}  // extern "C"

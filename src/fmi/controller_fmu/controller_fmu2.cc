// The FMI 2.0 co-simulation functions of the exported controller FMU (controller_fmu.cc).
#include <string>

#include "controller_instance.h"
#include "fmi/fmi2_api.h"

namespace {

namespace cf = bstune::fmi::controller_fmu;

// An FMI 2.0 instance: the importer's callbacks and the controller.
struct Instance2 {
  fmi2CallbackFunctions callbacks{};
  std::string name;
  cf::Controller* controller = nullptr;
};

void Report2(void* host, int status, const char* message) {
  auto* in = static_cast<Instance2*>(host);
  if (in->callbacks.logger) {
    in->callbacks.logger(in->callbacks.componentEnvironment, in->name.c_str(),
                         static_cast<fmi2Status>(status),
                         status == cf::kOK ? "logAll" : "logStatusError", "%s", message);
  }
}

cf::Controller* Of(fmi2Component c) { return c ? static_cast<Instance2*>(c)->controller : nullptr; }

fmi2Status Status(int s) { return static_cast<fmi2Status>(s); }

}  // namespace

extern "C" {

#define BSTUNE_EXPORT __attribute__((visibility("default")))

BSTUNE_EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String /*guid*/,
                                            fmi2String resources,
                                            const fmi2CallbackFunctions* functions,
                                            fmi2Boolean /*visible*/, fmi2Boolean /*logging*/) {
  auto* in = new Instance2();
  if (functions) in->callbacks = *functions;
  in->name = name ? name : "";
  if (type != fmi2CoSimulation) {
    Report2(in, cf::kError, "this FMU is co-simulation only");
  } else {
    in->controller = cf::NewController(cf::ResourcesFromUri(resources), Report2, in);
  }
  if (!in->controller) {
    delete in;
    return nullptr;
  }
  return in;
}

BSTUNE_EXPORT void fmi2FreeInstance(fmi2Component c) {
  if (!c) return;
  cf::DeleteController(Of(c));
  delete static_cast<Instance2*>(c);
}

BSTUNE_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean, fmi2Real, fmi2Real start,
                                             fmi2Boolean, fmi2Real) {
  if (!Of(c)) return fmi2Error;
  cf::SetStartTime(Of(c), start);
  return fmi2OK;
}

BSTUNE_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  return Of(c) ? fmi2OK : fmi2Error;
}

BSTUNE_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  return Status(cf::ExitInitialization(Of(c)));
}

BSTUNE_EXPORT fmi2Status fmi2Terminate(fmi2Component c) { return Of(c) ? fmi2OK : fmi2Error; }

BSTUNE_EXPORT fmi2Status fmi2Reset(fmi2Component c) { return Status(cf::ResetController(Of(c))); }

BSTUNE_EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     fmi2Real value[]) {
  return Status(cf::GetReals(Of(c), vr, nvr, value));
}

BSTUNE_EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2Real value[]) {
  return Status(cf::SetReals(Of(c), vr, nvr, value));
}

BSTUNE_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h,
                                    fmi2Boolean /*no_set_prior*/) {
  return Status(cf::StepController(Of(c), t, h));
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
  if (kind != fmi2LastSuccessfulTime || !Of(component)) return fmi2Discard;
  *value = cf::LastTime(Of(component));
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

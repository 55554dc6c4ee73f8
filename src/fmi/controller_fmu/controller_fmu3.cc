// The FMI 3.0 co-simulation functions of the exported controller FMU (controller_fmu.cc):
// co-simulation without event mode, Float64 variables.
#include <string>

#include "controller_instance.h"
#include "fmi/fmi3_api.h"

namespace {

namespace cf = bstune::fmi::controller_fmu;

struct Instance3 {
  fmi3InstanceEnvironment environment = nullptr;
  fmi3LogMessageCallback log = nullptr;
  cf::Controller* controller = nullptr;
};

void Report3(void* host, int status, const char* message) {
  auto* in = static_cast<Instance3*>(host);
  if (in->log) {
    in->log(in->environment, static_cast<fmi3Status>(status),
            status == cf::kOK ? "logAll" : "logStatusError", message);
  }
}

cf::Controller* Of(fmi3Instance c) { return c ? static_cast<Instance3*>(c)->controller : nullptr; }

fmi3Status Status(int s) { return static_cast<fmi3Status>(s); }

}  // namespace

extern "C" {

#define BSTUNE_EXPORT __attribute__((visibility("default")))

BSTUNE_EXPORT const char* fmi3GetVersion(void) { return "3.0"; }

BSTUNE_EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance, fmi3Boolean, size_t,
                                             const fmi3String[]) {
  return fmi3OK;
}

BSTUNE_EXPORT fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String /*name*/, fmi3String /*token*/, fmi3String resource_path, fmi3Boolean /*visible*/,
    fmi3Boolean /*logging_on*/, fmi3Boolean event_mode_used, fmi3Boolean /*early_return*/,
    const fmi3ValueReference[], size_t, fmi3InstanceEnvironment environment,
    fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback) {
  auto* in = new Instance3();
  in->environment = environment;
  in->log = log;
  std::string resources = resource_path ? resource_path : "";
  if (!resources.empty() && resources.back() != '/') resources += '/';
  if (event_mode_used) {
    Report3(in, cf::kError, "this FMU has no event mode");
  } else {
    in->controller = cf::NewController(resources, Report3, in);
  }
  if (!in->controller) {
    delete in;
    return nullptr;
  }
  return in;
}

BSTUNE_EXPORT fmi3Instance fmi3InstantiateModelExchange(fmi3String, fmi3String, fmi3String,
                                                        fmi3Boolean, fmi3Boolean,
                                                        fmi3InstanceEnvironment environment,
                                                        fmi3LogMessageCallback log) {
  if (log) log(environment, fmi3Error, "logStatusError", "this FMU is co-simulation only");
  return nullptr;
}

BSTUNE_EXPORT void fmi3FreeInstance(fmi3Instance c) {
  if (!c) return;
  cf::DeleteController(Of(c));
  delete static_cast<Instance3*>(c);
}

BSTUNE_EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean, fmi3Float64,
                                                     fmi3Float64 start, fmi3Boolean, fmi3Float64) {
  if (!Of(c)) return fmi3Error;
  cf::SetStartTime(Of(c), start);
  return fmi3OK;
}

BSTUNE_EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
  return Status(cf::ExitInitialization(Of(c)));
}

BSTUNE_EXPORT fmi3Status fmi3EnterStepMode(fmi3Instance c) { return Of(c) ? fmi3OK : fmi3Error; }
BSTUNE_EXPORT fmi3Status fmi3Terminate(fmi3Instance c) { return Of(c) ? fmi3OK : fmi3Error; }
BSTUNE_EXPORT fmi3Status fmi3Reset(fmi3Instance c) { return Status(cf::ResetController(Of(c))); }

BSTUNE_EXPORT fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                        fmi3Float64 values[], size_t n_values) {
  if (n_values != nvr) return fmi3Error;  // scalars only
  return Status(cf::GetReals(Of(c), vr, nvr, values));
}

BSTUNE_EXPORT fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                        const fmi3Float64 values[], size_t n_values) {
  if (n_values != nvr) return fmi3Error;
  return Status(cf::SetReals(Of(c), vr, nvr, values));
}

BSTUNE_EXPORT fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean,
                                    fmi3Boolean* event_handling_needed, fmi3Boolean* terminate,
                                    fmi3Boolean* early_return, fmi3Float64* last_successful_time) {
  *event_handling_needed = *terminate = *early_return = false;
  const fmi3Status s = Status(cf::StepController(Of(c), t, h));
  *last_successful_time = s <= fmi3Warning ? t + h : t;
  return s;
}

// The other variable types: this FMU has none, so only an empty request succeeds.
#define BSTUNE_NO_VARIABLES(function, values)                                                     \
  BSTUNE_EXPORT fmi3Status function(fmi3Instance, const fmi3ValueReference[], size_t nvr, values, \
                                    size_t) {                                                     \
    return nvr == 0 ? fmi3OK : fmi3Error;                                                         \
  }
BSTUNE_NO_VARIABLES(fmi3GetFloat32, float[])
BSTUNE_NO_VARIABLES(fmi3SetFloat32, const float[])
BSTUNE_NO_VARIABLES(fmi3GetInt8, int8_t[])
BSTUNE_NO_VARIABLES(fmi3SetInt8, const int8_t[])
BSTUNE_NO_VARIABLES(fmi3GetUInt8, uint8_t[])
BSTUNE_NO_VARIABLES(fmi3SetUInt8, const uint8_t[])
BSTUNE_NO_VARIABLES(fmi3GetInt16, int16_t[])
BSTUNE_NO_VARIABLES(fmi3SetInt16, const int16_t[])
BSTUNE_NO_VARIABLES(fmi3GetUInt16, uint16_t[])
BSTUNE_NO_VARIABLES(fmi3SetUInt16, const uint16_t[])
BSTUNE_NO_VARIABLES(fmi3GetInt32, int32_t[])
BSTUNE_NO_VARIABLES(fmi3SetInt32, const int32_t[])
BSTUNE_NO_VARIABLES(fmi3GetUInt32, uint32_t[])
BSTUNE_NO_VARIABLES(fmi3SetUInt32, const uint32_t[])
BSTUNE_NO_VARIABLES(fmi3GetInt64, int64_t[])
BSTUNE_NO_VARIABLES(fmi3SetInt64, const int64_t[])
BSTUNE_NO_VARIABLES(fmi3GetUInt64, uint64_t[])
BSTUNE_NO_VARIABLES(fmi3SetUInt64, const uint64_t[])
BSTUNE_NO_VARIABLES(fmi3GetBoolean, fmi3Boolean[])
BSTUNE_NO_VARIABLES(fmi3SetBoolean, const fmi3Boolean[])
BSTUNE_NO_VARIABLES(fmi3GetString, fmi3String[])
BSTUNE_NO_VARIABLES(fmi3SetString, const fmi3String[])
#undef BSTUNE_NO_VARIABLES

// The rest of the FMI 3.0 interface (binaries, clocks, dependencies, saved states, derivatives,
// configuration and event modes, model exchange, scheduled execution): not offered by this FMU
// (its model description says so), present so that an importer that binds every function at load
// finds them, each fmi3Error (fmi3InstantiateScheduledExecution: no instance). They read none of
// their arguments, so they are declared without them.
#define BSTUNE_UNSUPPORTED(function) \
  BSTUNE_EXPORT fmi3Status function() { return fmi3Error; }
BSTUNE_UNSUPPORTED(fmi3GetBinary)
BSTUNE_UNSUPPORTED(fmi3SetBinary)
BSTUNE_UNSUPPORTED(fmi3GetClock)
BSTUNE_UNSUPPORTED(fmi3SetClock)
BSTUNE_UNSUPPORTED(fmi3GetNumberOfVariableDependencies)
BSTUNE_UNSUPPORTED(fmi3GetVariableDependencies)
BSTUNE_UNSUPPORTED(fmi3GetFMUState)
BSTUNE_UNSUPPORTED(fmi3SetFMUState)
BSTUNE_UNSUPPORTED(fmi3FreeFMUState)
BSTUNE_UNSUPPORTED(fmi3SerializedFMUStateSize)
BSTUNE_UNSUPPORTED(fmi3SerializeFMUState)
BSTUNE_UNSUPPORTED(fmi3DeserializeFMUState)
BSTUNE_UNSUPPORTED(fmi3GetDirectionalDerivative)
BSTUNE_UNSUPPORTED(fmi3GetAdjointDerivative)
BSTUNE_UNSUPPORTED(fmi3EnterConfigurationMode)
BSTUNE_UNSUPPORTED(fmi3ExitConfigurationMode)
BSTUNE_UNSUPPORTED(fmi3GetIntervalDecimal)
BSTUNE_UNSUPPORTED(fmi3GetIntervalFraction)
BSTUNE_UNSUPPORTED(fmi3GetShiftDecimal)
BSTUNE_UNSUPPORTED(fmi3GetShiftFraction)
BSTUNE_UNSUPPORTED(fmi3SetIntervalDecimal)
BSTUNE_UNSUPPORTED(fmi3SetIntervalFraction)
BSTUNE_UNSUPPORTED(fmi3SetShiftDecimal)
BSTUNE_UNSUPPORTED(fmi3SetShiftFraction)
BSTUNE_UNSUPPORTED(fmi3EvaluateDiscreteStates)
BSTUNE_UNSUPPORTED(fmi3UpdateDiscreteStates)
BSTUNE_UNSUPPORTED(fmi3EnterEventMode)
BSTUNE_UNSUPPORTED(fmi3EnterContinuousTimeMode)
BSTUNE_UNSUPPORTED(fmi3CompletedIntegratorStep)
BSTUNE_UNSUPPORTED(fmi3SetTime)
BSTUNE_UNSUPPORTED(fmi3SetContinuousStates)
BSTUNE_UNSUPPORTED(fmi3GetContinuousStateDerivatives)
BSTUNE_UNSUPPORTED(fmi3GetEventIndicators)
BSTUNE_UNSUPPORTED(fmi3GetContinuousStates)
BSTUNE_UNSUPPORTED(fmi3GetNominalsOfContinuousStates)
BSTUNE_UNSUPPORTED(fmi3GetNumberOfEventIndicators)
BSTUNE_UNSUPPORTED(fmi3GetNumberOfContinuousStates)
BSTUNE_UNSUPPORTED(fmi3GetOutputDerivatives)
BSTUNE_UNSUPPORTED(fmi3ActivateModelPartition)
#undef BSTUNE_UNSUPPORTED
BSTUNE_EXPORT fmi3Instance fmi3InstantiateScheduledExecution() { return nullptr; }

}  // extern "C"

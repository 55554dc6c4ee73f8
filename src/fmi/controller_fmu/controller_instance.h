// The generic controller inside an exported FMU, for the FMI 2.0 and 3.0 functions around it
// (controller_fmu2.cc, controller_fmu3.cc): statuses in the two versions' common values.
#pragma once

#include <cstddef>
#include <string>

namespace bstune::fmi::controller_fmu {

enum : int { kOK = 0, kWarning = 1, kDiscard = 2, kError = 3 };  // fmi2Status = fmi3Status

struct Controller;
/// The version's logger: the host its glue gave, a status and the message.
using Report = void (*)(void* host, int status, const char* message);

/// The resources folder (ending in '/') of a "file://" URI (FMI 2.0).
std::string ResourcesFromUri(const char* uri);
/// From the configuration in `resources` (a folder ending in '/'); null, reported, when it
/// cannot be read.
Controller* NewController(const std::string& resources, Report report, void* host);
void DeleteController(Controller* c);
void SetStartTime(Controller* c, double t);
double LastTime(const Controller* c);
/// Builds the law from the parameters as set.
int ExitInitialization(Controller* c);
int ResetController(Controller* c);
int GetReals(Controller* c, const unsigned vr[], size_t n, double value[]);
int SetReals(Controller* c, const unsigned vr[], size_t n, const double value[]);
/// One sample per period in [t, t + h); h a multiple of the period.
int StepController(Controller* c, double t, double h);

}  // namespace bstune::fmi::controller_fmu

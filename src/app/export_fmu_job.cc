#include "bstune/app/export_fmu_job.h"

#include "bstune/common.h"
#include "bstune/fmi/controller_export.h"
#include "bstune/io/atomic_file.h"
#include "bstune/io/scenario_io.h"

namespace bstune {

ExportFmuSummary RunExportFmu(const ExportFmuOptions& o) {
  if (!o.out.empty()) CheckOutputFile(o.out);
  Scenario scenario = LoadScenario(o.scenario);
  if (!o.gains.empty()) ApplyGainsFile(o.gains, &scenario);
  const std::string binary = ReadFile(o.binary, size_t{256} << 20);
  const std::string description =
      "The " + scenario.controller.Name() + " controller of scenario " + scenario.name +
      (o.gains.empty()
           ? ""
           : " with the gains of " + std::filesystem::path(o.gains).filename().string()) +
      ", exported by bstune";
  ControllerFmu fmu;
  try {
    fmu = ExportControllerFmu(scenario, binary, description, o.fmi_version);
  } catch (const ConfigError& e) {
    if (!e.origin().empty()) throw;
    throw e.In(o.scenario);
  }
  if (!o.out.empty()) WriteFileAtomic(o.out, fmu.archive);
  return {fmu.controller, fmu.inputs, fmu.outputs, fmu.parameters,
          static_cast<long>(fmu.archive.size())};
}

}  // namespace bstune

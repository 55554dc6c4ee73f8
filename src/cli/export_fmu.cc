// `bstune export-fmu [GAINS.json] --scenario SCENARIO.json --out controller.fmu`
#include <cstdio>
#include <filesystem>
#include <string>

#include "bstune/app/export_fmu_job.h"
#include "cli.h"

namespace bstune::cli {

namespace {

class ExportFmuCommand final : public Command {
 public:
  CLI::App* Register(CLI::App& app) override {
    CLI::App* c = app.add_subcommand(
        "export-fmu",
        "Writes the scenario's controller (with the tuned gains of GAINS.json) as an FMI 2.0\n"
        "(--fmi-version 3: 3.0) co-simulation FMU: inputs the measured model coordinates (e1..e4), "
        "the exogenous\n"
        "signals and their derivatives, y_d; output F_bs (or u) and the diagnostics;\n"
        "parameters the gains, the model's coefficients and the limits.");
    c->add_option("gains", o_.gains, "GAINS.json (default: the scenario's own gains)")
        ->check(CLI::ExistingFile);
    c->add_option("--scenario", o_.scenario, "SCENARIO.json the controller was tuned on")
        ->required()
        ->check(CLI::ExistingFile);
    c->add_option("--out", out_, "the FMU to write (controller.fmu)")->required();
    c->add_option("--binary", binary_,
                  "the generic controller binary (default: bstune_controller.so of this build "
                  "or installation)")
        ->check(CLI::ExistingFile);
    c->add_option("--fmi-version", o_.fmi_version, "the FMI version of the FMU: 2 or 3")
        ->default_val(2)
        ->check(CLI::IsMember({2, 3}));
    c->add_flag("--quiet,-q", quiet_, "print nothing on success");
    return c;
  }

  ExitCode Run() override {
    InterruptAtOnce("the FMU is written whole or not at all");
    o_.out = out_;
    o_.binary = binary_;  // empty: DefaultControllerBinary()
    const ExportFmuSummary s = RunExportFmu(o_);
    if (!quiet_) {
      std::printf("%s: %s controller, %d inputs, %d outputs, %d parameters (%ld bytes)\n",
                  out_.c_str(), s.controller.c_str(), s.inputs, s.outputs, s.parameters, s.bytes);
    }
    return ExitCode::kSuccess;
  }

 private:
  ExportFmuOptions o_;
  std::string out_, binary_;
  bool quiet_ = false;
};

}  // namespace

std::unique_ptr<Command> MakeExportFmuCommand() { return std::make_unique<ExportFmuCommand>(); }

}  // namespace bstune::cli

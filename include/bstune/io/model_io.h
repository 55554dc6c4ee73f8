// MODEL.json (what `bstune identify` writes and scenarios and tuning jobs read; DESIGN "Model and
// gains"), its markdown report and the plots of measured against simulated e₁ … e₄.
#pragma once

#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include "bstune/identify/identify.h"
#include "bstune/vehicle/vehicle.h"

namespace bstune {

/// MODEL.json: the estimate, how its uncertainty was obtained, the fit per log, the warnings and
/// the solver's report.
std::string ModelToJson(const IdentifiedModel& model, const IdentifySummary& summary,
                        const IdentifyOptions& options);
/// How the inputs entered between samples, and why: "delta zoh (auto), psi_dot_des cubic (not
/// excited), F_bs zoh (default)" — the console's and the report's line.
std::string IntersampleSummary(const IdentifiedModel& model);
/// MODEL_report.md, linking `plots`.
std::string ModelReportMarkdown(const IdentifiedModel& model, const IdentifySummary& summary,
                                const std::vector<std::string>& plots);

/// One log's measured e₁ … e₄ against the model's pure simulation over it.
struct ModelFitData {
  std::string name;  ///< STEM_LOGSTEM: the file names of the data and the plot
  const VehicleLog* log = nullptr;
  std::array<std::vector<double>, 4> simulated;
  /// The log's residual tests (LogFit::residual_tests), or null: no residual plot.
  const std::array<ResidualTest, 4>* residuals = nullptr;
};
/// Writes `dir`/NAME.csv (measured and simulated e₁ … e₄) and draws `dir`/NAME.png for each;
/// with its residual tests also `dir`/NAME_resid.csv and NAME_resid.png (each output's
/// autocorrelation, and its cross-correlation with F_bs, or δ where F_bs is constant, with their
/// 99 % bounds). Returns the PNG names. Throws std::runtime_error if gnuplot fails.
std::vector<std::string> PlotModelFits(const std::filesystem::path& dir,
                                       const std::vector<ModelFitData>& fits);

/// Reads the coefficients of a MODEL.json (null entries are an error).
LateralCoefficients LoadModelCoefficients(const std::string& path);

/// What a scenario or a tuning job needs of a MODEL.json: the coefficients with their standard
/// deviations and, for a grey-box model, the vehicle (known m, l_f, l_r, t_w with the identified
/// C_f, C_r, I_z) and the covariance of (C_f, C_r, I_z), so the model follows at any speed and
/// can be moved along its uncertainty.
struct ModelFile {
  std::string path;
  bool grey_box = false;
  LateralCoefficients coefficients;  ///< at coefficients.vx
  /// Standard deviation of each coefficient (kNames order); NaN where not identifiable.
  std::array<double, 11> std{};
  VehicleParams vehicle;                                       ///< grey-box only
  std::array<double, 3> physical{};                            ///< C_f, C_r, I_z (grey-box)
  std::array<std::array<double, 3>, 3> physical_covariance{};  ///< of C_f, C_r, I_z
  double brake_lag_s = 0.0;
  /// How the logged inputs entered between samples (`inputs.intersample`; a MODEL.json
  /// without it: δ and ψ̇_des cubic, F_bs held).
  std::array<Intersample, kNumLogInputs> intersample = ModelInputs{}.intersample;

  /// The coefficients at speed vx [m/s]: grey-box from the vehicle; a free model only at its
  /// own speed (ConfigError otherwise).
  LateralCoefficients AtSpeed(double vx) const;
};
/// Reads a MODEL.json; errors name the file and field.
ModelFile LoadModelFile(const std::string& path);
ModelFile ParseModelFile(const std::string& text, const std::string& origin);

}  // namespace bstune

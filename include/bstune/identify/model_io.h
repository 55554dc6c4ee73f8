// MODEL.json (what `bstune identify` writes; DESIGN "Model and gains"), its markdown report and
// the plots of measured against simulated e₁ … e₄.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "bstune/identify/identify.h"

namespace bstune {

std::string ModelToJson(const IdentifiedModel& model, const IdentifyOptions& options);
std::string ModelReportMarkdown(const IdentifiedModel& model, const IdentifyOptions& options,
                                const std::vector<std::string>& plots);
/// Writes `dir`/STEM_LOG.csv (measured and simulated e₁ … e₄) and draws STEM_LOG.png for each
/// log; returns the PNG names. Throws std::runtime_error if gnuplot fails.
std::vector<std::string> PlotModelFits(const std::filesystem::path& dir, const std::string& stem,
                                       const IdentifiedModel& model,
                                       const std::vector<const VehicleLog*>& logs);

/// Reads the coefficients of a MODEL.json (null entries are an error).
LateralCoefficients LoadModelCoefficients(const std::string& path);

}  // namespace bstune

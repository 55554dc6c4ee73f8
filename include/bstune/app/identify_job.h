// `bstune identify`: the lateral model (83) from logs, with MODEL.json, its report and the fit
// plots.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "bstune/identify/identify.h"
#include "bstune/io/log_io.h"

namespace bstune {

/// The most samples `identify` takes over all its logs, and over its estimation logs (each
/// estimation sample costs about 2.2 kB in the solve: 2.2 GB at the bound; a log row about
/// 0.2 kB as read).
inline constexpr size_t kMaxIdentifyRows = 2000000;
inline constexpr size_t kMaxIdentifyEstimationRows = 1000000;

struct IdentifyRunOptions {
  std::vector<std::string> logs;        ///< estimation LOG.csv files
  std::vector<std::string> validation;  ///< validation LOG.csv files
  LogColumnMap columns;                 ///< a user's own CSV columns and units (all the logs)
  /// MODEL.json; MODEL_report.md and, per validation log (else per estimation log), the fit plot
  /// MODEL_LOG.png with its data MODEL_LOG.csv beside it.
  std::filesystem::path out;
  IdentifyOptions identify;  ///< the method
  bool plots = true;
};

struct IdentifyRunSummary {
  IdentifiedModel model;
  IdentifySummary summary;
  std::string report;                 ///< MODEL_report.md
  std::vector<std::string> plots;     ///< the fit plots (file names beside MODEL.json)
  std::vector<std::string> files;     ///< written: MODEL.json first
  std::vector<std::string> warnings;  ///< of the workflow (plots skipped); the method's are in
                                      ///< summary.warnings
};

/// Reads the logs, checks every output location, identifies, and writes MODEL.json, the report
/// and the plots. Throws ConfigError for a bad log (file, line, column) or invalid options.
IdentifyRunSummary RunIdentify(const IdentifyRunOptions& options);

}  // namespace bstune

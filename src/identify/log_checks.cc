#include "log_checks.h"

#include <algorithm>
#include <cmath>

#include "bstune/common.h"
#include "bstune/format.h"

namespace bstune::identify_internal {

namespace {

// "LOG.csv:LINE" for row k (the file's line when the log was read from one).
std::string Where(const VehicleLog& log, size_t k) {
  if (k < log.line.size()) return log.path + ":" + std::to_string(log.line[k]);
  return log.path + ": row " + std::to_string(k + 1);
}

// Refuses the first row of `column` outside [lo, hi], with the count of such rows.
void CheckRange(const VehicleLog& log, const std::vector<double>& v, const char* column, double lo,
                double hi, const std::string& why) {
  size_t count = 0, first = 0;
  for (size_t k = 0; k < v.size(); ++k) {
    if (v[k] >= lo && v[k] <= hi) continue;
    if (count++ == 0) first = k;
  }
  if (count == 0) return;
  throw ConfigError(Where(log, first), std::string("column '") + column + "'",
                    FormatNumber(v[first], "%.6g") + " is outside [" + FormatNumber(lo, "%g") +
                        ", " + FormatNumber(hi, "%g") + "] (" + std::to_string(count) + " of " +
                        std::to_string(v.size()) + " rows): " + why);
}

}  // namespace

void CheckLog(const VehicleLog& log, std::vector<std::string>* warnings) {
  using L = LogLimits;
  const std::string units = "not in the schema's SI units?";
  CheckRange(log, log.vx, "vx", L::kMinSpeed, L::kMaxSpeed,
             "eq. (83) divides by the speed; identification needs rows above " +
                 FormatNumber(L::kMinSpeed, "%g") + " m/s (cut the stops from the log)");
  CheckRange(log, log.delta, "delta", -L::kMaxSteer, L::kMaxSteer,
             "a road-wheel angle in rad is expected (" + units + ")");
  CheckRange(log, log.F_bs, "F_bs", -L::kMaxForce, L::kMaxForce, "a force in N is expected");
  CheckRange(log, log.psi_dot_des, "psi_dot_des", -L::kMaxYawRate, L::kMaxYawRate,
             "a yaw rate in rad/s is expected");
  CheckRange(log, log.e[0], "e1", -L::kMaxOffset, L::kMaxOffset, "an offset in m is expected");
  CheckRange(log, log.e[1], "e2", -L::kMaxLateralSpeed, L::kMaxLateralSpeed,
             "the offset's rate ė₁ in m/s is expected");
  CheckRange(log, log.e[2], "e3", -L::kMaxHeading, L::kMaxHeading,
             "a heading error in rad is expected");
  CheckRange(log, log.e[3], "e4", -L::kMaxYawRate, L::kMaxYawRate,
             "a yaw-rate error in rad/s is expected");

  // Sample times: the median period, gaps and the spread.
  if (log.size() < 2) return;
  std::vector<double> dt(log.size() - 1);
  for (size_t k = 0; k + 1 < log.size(); ++k) dt[k] = log.t[k + 1] - log.t[k];
  std::vector<double> sorted = dt;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double median = sorted[sorted.size() / 2];
  if (!(median > 0.0) || median > L::kMaxPeriod) {
    throw ConfigError(log.path, "column 't'",
                      "median sample period " + FormatNumber(median, "%.6g") +
                          " s: time must be in seconds (is it in ms?)");
  }
  double lo = dt[0], hi = dt[0];
  for (size_t k = 0; k < dt.size(); ++k) {
    if (dt[k] > L::kGapPeriods * median) {
      throw ConfigError(Where(log, k + 1), "column 't'",
                        "a gap of " + FormatNumber(dt[k], "%.6g") +
                            " s after t = " + FormatNumber(log.t[k], "%.10g") +
                            " s (median sample period " + FormatNumber(median, "%.6g") +
                            " s); identification needs evenly sampled rows: split the log at "
                            "the gap");
    }
    lo = std::min(lo, dt[k]);
    hi = std::max(hi, dt[k]);
  }
  if ((hi - lo) > L::kIrregularSpread * median) {
    warnings->push_back(log.path + ": irregular sampling: periods " + FormatNumber(lo, "%.4g") +
                        " … " + FormatNumber(hi, "%.4g") + " s around a median of " +
                        FormatNumber(median, "%.4g") +
                        " s; each step is integrated over its own period");
  }
}

void CheckDistinctLogs(const std::vector<VehicleLog>& logs,
                       const std::vector<VehicleLog>& validation,
                       std::vector<std::string>* warnings) {
  auto same = [](const VehicleLog& a, const VehicleLog& b) {
    return a.t == b.t && a.vx == b.vx && a.delta == b.delta && a.psi_dot_des == b.psi_dot_des &&
           a.F_bs == b.F_bs && a.e == b.e;
  };
  for (size_t i = 0; i < logs.size(); ++i) {
    for (size_t j = 0; j < i; ++j) {
      if (!same(logs[i], logs[j])) continue;
      throw ConfigError(logs[i].path, "",
                        "the same data as estimation log " + logs[j].path +
                            ": a log given twice would shrink the stated std as if it were "
                            "independent");
    }
  }
  for (const VehicleLog& v : validation) {
    for (const VehicleLog& l : logs) {
      if (!same(v, l)) continue;
      warnings->push_back(v.path + ": this validation log holds the same data as estimation log " +
                          l.path + ": its fit is not a validation");
    }
  }
}

}  // namespace bstune::identify_internal

#include "log_checks.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <limits>

#include "bstune/common.h"
#include "bstune/format.h"
#include "excitation.h"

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

// The median sample period; a time column in the wrong unit is refused.
double MedianPeriod(const VehicleLog& log) {
  std::vector<double> dt(log.size() - 1);
  for (size_t k = 0; k + 1 < log.size(); ++k) dt[k] = log.t[k + 1] - log.t[k];
  std::nth_element(dt.begin(), dt.begin() + static_cast<std::ptrdiff_t>(dt.size() / 2), dt.end());
  const double median = dt[dt.size() / 2];
  if (!(median > 0.0) || median > LogLimits::kMaxPeriod) {
    throw ConfigError(log.path, "column 't'",
                      "median sample period " + FormatNumber(median, "%.6g") +
                          " s: time must be in seconds (is it in ms?)");
  }
  return median;
}

}  // namespace

void CheckLog(const VehicleLog& log) {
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
}

}  // namespace bstune::identify_internal

namespace bstune {

double SteeringRatio(const IdentifyOptions& options) {
  return options.steering_ratio > 0.0 ? options.steering_ratio
         : options.vehicle            ? options.vehicle->steering_ratio
                                      : 0.0;
}

VehicleLog WithRoadWheelAngle(const VehicleLog& log, const IdentifyOptions& options) {
  if (!log.delta_from_steering_wheel || !log.delta.empty()) return log;
  const double ratio = SteeringRatio(options);
  if (!(ratio > 0.0)) {
    throw ConfigError(log.path, "column 'steering_wheel'",
                      "the log has no delta column: the road-wheel angle is the steering wheel's "
                      "divided by the steering ratio; give --steering-ratio R or --vehicle "
                      "VEHICLE.json (its steering.ratio)");
  }
  VehicleLog r = log;
  const auto wheel = log.optional.find("steering_wheel");
  if (wheel == log.optional.end() || wheel->second.size() != log.size()) {
    throw ConfigError(log.path, "column 'steering_wheel'", "not read with the log's rows");
  }
  r.delta.resize(log.size());
  for (size_t k = 0; k < log.size(); ++k) r.delta[k] = wheel->second[k] / ratio;
  return r;
}

}  // namespace bstune

namespace bstune::identify_internal {

void WarnOfASteeringWheelAngle(const VehicleLog& log, const VehicleParams* vehicle,
                               std::vector<std::string>* warnings) {
  if (log.delta_from_steering_wheel) return;
  constexpr double kWheelAngle = 0.3, kAtSpeed = 10.0;  // rad, m/s
  double peak = 0.0, at = 0.0;
  for (size_t k = 0; k < log.size(); ++k) {
    if (log.vx[k] > kAtSpeed && std::abs(log.delta[k]) > peak) {
      peak = std::abs(log.delta[k]);
      at = log.vx[k];
    }
  }
  if (!(peak > kWheelAngle)) return;
  warnings->push_back(
      log.path + ": delta reaches " + FormatNumber(peak, "%.3g") + " rad at " +
      FormatNumber(at * 3.6, "%.3g") +
      " km/h, more than a road wheel steers at speed: is it the steering-wheel angle? Map it "
      "as steering_wheel (--columns 'steering_wheel=NAME'); identify divides it by the "
      "steering ratio (" +
      (vehicle ? FormatNumber(vehicle->steering_ratio, "%g") + " in the vehicle's file"
               : std::string("--steering-ratio R or the vehicle's")) +
      "). Fitted as it is, the factor goes into C_f and b_d2, b_d4");
}

std::vector<VehicleLog> SplitAtGaps(const VehicleLog& log, std::vector<std::string>* warnings) {
  using L = LogLimits;
  if (log.size() < 2) return {log};
  const double median = MedianPeriod(log);
  // Pieces between the gaps: [begin, end) row ranges.
  std::vector<std::pair<size_t, size_t>> ranges;
  std::string gaps;
  size_t begin = 0, n_gaps = 0;
  size_t next_break = 0;
  for (size_t k = 0; k + 1 < log.size(); ++k) {
    const double dt = log.t[k + 1] - log.t[k];
    while (next_break < log.breaks.size() && log.breaks[next_break] < k + 1) ++next_break;
    const bool dropout = next_break < log.breaks.size() && log.breaks[next_break] == k + 1;
    if (dt <= L::kGapPeriods * median && !dropout) continue;
    ranges.emplace_back(begin, k + 1);
    begin = k + 1;
    if (n_gaps++ < 5) {
      gaps += (gaps.empty() ? "" : ", ") + FormatNumber(dt, "%.4g") + " s" +
              (dropout ? " (rows with empty or NaN cells left out)" : "") + " before " +
              (k + 1 < log.line.size() ? "line " + std::to_string(log.line[k + 1])
                                       : "row " + std::to_string(k + 2));
    }
  }
  ranges.emplace_back(begin, log.size());
  // Irregular sampling: each step is integrated over its own period (no resampling, which would
  // interpolate the measurements and correlate their noise).
  double lo = std::numeric_limits<double>::infinity(), hi = 0.0;
  for (const auto& [a, b] : ranges) {
    for (size_t k = a; k + 1 < b; ++k) {
      lo = std::min(lo, log.t[k + 1] - log.t[k]);
      hi = std::max(hi, log.t[k + 1] - log.t[k]);
    }
  }
  if (hi > lo && (hi - lo) > L::kIrregularSpread * median) {
    warnings->push_back(log.path + ": irregular sampling: periods " + FormatNumber(lo, "%.4g") +
                        " … " + FormatNumber(hi, "%.4g") + " s around a median of " +
                        FormatNumber(median, "%.4g") +
                        " s; each step is integrated over its own period");
  }
  if (ranges.size() == 1) return {log};
  std::vector<VehicleLog> pieces;
  size_t dropped = 0;
  for (const std::pair<size_t, size_t>& range : ranges) {
    const size_t a = range.first, b = range.second;
    if (b - a < kMinPieceSamples) {
      dropped += b - a;
      continue;
    }
    VehicleLog p = log.Rows(a, b);
    pieces.push_back(std::move(p));
  }
  for (size_t i = 0; i < pieces.size(); ++i) {
    pieces[i].piece = static_cast<int>(i + 1);
    pieces[i].pieces = static_cast<int>(pieces.size());
  }
  warnings->push_back(
      log.path + ": " + std::to_string(n_gaps) + " gap(s) (" + gaps + (n_gaps > 5 ? ", …" : "") +
      "; median sample period " + FormatNumber(median, "%.4g") + " s) split it into " +
      std::to_string(pieces.size()) + " pieces, identified without continuity across the gaps" +
      (dropped > 0 ? "; " + std::to_string(dropped) + " rows in pieces of fewer than " +
                         std::to_string(kMinPieceSamples) + " samples dropped"
                   : std::string()));
  if (pieces.empty()) {
    throw ConfigError(
        log.path, "column 't'",
        "no piece between its gaps has " + std::to_string(kMinPieceSamples) + " samples");
  }
  return pieces;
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

namespace {

// The signals two drives are compared on: the inputs that excite and the measured states.
std::array<const std::vector<double>*, 6> DriveSignals(const VehicleLog& l) {
  return {&l.delta, &l.F_bs, &l.e[0], &l.e[1], &l.e[2], &l.e[3]};
}

double MedianStep(const VehicleLog& l) {
  std::vector<double> dt;
  for (size_t k = 1; k < l.t.size(); ++k) dt.push_back(l.t[k] - l.t[k - 1]);
  if (dt.empty()) return 0.0;
  std::nth_element(dt.begin(), dt.begin() + dt.size() / 2, dt.end());
  return dt[dt.size() / 2];
}

// Whether b is a's drive: b[j] = a[j + shift] within each signal's tolerance over the overlap.
// *work counts the sample comparisons.
// What a log is compared by, computed once per log: its sample period, and each drive signal's
// noise and spread.
struct DriveStats {
  double dt = 0.0;
  std::array<double, 6> noise{}, spread{};
};
DriveStats StatsOf(const VehicleLog& l) {
  DriveStats s;
  s.dt = MedianStep(l);
  const auto signals = DriveSignals(l);
  for (size_t i = 0; i < signals.size(); ++i) {
    s.noise[i] = DistinctNoiseStd({signals[i]});
    s.spread[i] = StdOf({signals[i]});
  }
  return s;
}

bool SameDrive(const VehicleLog& a, const DriveStats& ka, const VehicleLog& b, const DriveStats& kb,
               long* shift_out, double* work) {
  const size_t na = a.size(), nb = b.size(), n = std::min(na, nb);
  if (n < kMinPieceSamples) return false;
  if (!(std::abs(ka.dt - kb.dt) <= 0.01 * std::max(ka.dt, kb.dt))) return false;
  const auto sa = DriveSignals(a), sb = DriveSignals(b);
  std::array<double, 6> tol{};
  for (size_t i = 0; i < tol.size(); ++i) {
    tol[i] = std::max(kDuplicateTolerance * std::min(ka.noise[i], kb.noise[i]),
                      1e-5 * std::max(ka.spread[i], kb.spread[i]));
  }
  const long max_shift = static_cast<long>(std::min(kMaxDuplicateShift, n / 10));
  const size_t min_overlap = (9 * n + 9) / 10;
  const size_t stride = std::max<size_t>(1, n / 2000);
  auto range = [&](long s) {  // b's rows j with a's row j + s
    const long lo = std::max(0L, -s);
    const long hi = std::min(static_cast<long>(nb), static_cast<long>(na) - s);
    return std::pair<long, long>(lo, std::max(lo, hi));
  };
  long best = 0;
  double best_score = std::numeric_limits<double>::infinity();
  for (long s = -max_shift; s <= max_shift; ++s) {
    const auto [lo, hi] = range(s);
    if (static_cast<size_t>(hi - lo) < min_overlap) continue;
    double score = 0.0;
    size_t count = 0;
    for (long j = lo; j < hi; j += static_cast<long>(stride), ++count) {
      for (size_t i = 0; i < tol.size(); ++i) {
        const double d = ((*sa[i])[static_cast<size_t>(j + s)] - (*sb[i])[static_cast<size_t>(j)]) /
                         std::max(tol[i], 1e-300);
        score += d * d;
      }
    }
    *work += static_cast<double>(count * tol.size());
    if (count > 0 && score / static_cast<double>(count) < best_score) {
      best_score = score / static_cast<double>(count);
      best = s;
    }
  }
  if (!std::isfinite(best_score)) return false;
  const auto [lo, hi] = range(best);
  *work += static_cast<double>(static_cast<size_t>(hi - lo) * tol.size());
  for (size_t i = 0; i < tol.size(); ++i) {
    double sum = 0.0;
    for (long j = lo; j < hi; ++j) {
      const double d = (*sa[i])[static_cast<size_t>(j + best)] - (*sb[i])[static_cast<size_t>(j)];
      sum += d * d;
    }
    if (!(std::sqrt(sum / static_cast<double>(hi - lo)) <= tol[i])) return false;
  }
  *shift_out = best;
  return true;
}

std::string ShiftText(long shift) {
  return shift == 0 ? std::string("sample for sample")
                    : "after a shift of " + std::to_string(std::abs(shift)) + " sample(s)";
}

}  // namespace

std::vector<size_t> NearDuplicateLogs(const std::vector<VehicleLog>& logs,
                                      const std::vector<VehicleLog>& validation,
                                      std::vector<std::string>* warnings) {
  std::vector<size_t> drop;
  double work = 0.0;
  bool stopped = false;
  auto within_bound = [&] {
    if (work <= kMaxDuplicateWork) return true;
    if (!stopped) {
      warnings->push_back("the check for one drive given twice stopped at its bound (" +
                          FormatNumber(kMaxDuplicateWork, "%.0e") +
                          " sample comparisons): the remaining pairs of logs were not compared");
    }
    stopped = true;
    return false;
  };
  std::vector<DriveStats> stats;
  for (const VehicleLog& l : logs) stats.push_back(StatsOf(l));
  for (size_t i = 0; i < logs.size(); ++i) {
    for (size_t j = 0; j < i && within_bound(); ++j) {
      if (std::find(drop.begin(), drop.end(), j) != drop.end()) continue;
      long shift = 0;
      if (!SameDrive(logs[j], stats[j], logs[i], stats[i], &shift, &work)) continue;
      warnings->push_back(
          logs[i].Name() + " holds the drive of " + logs[j].Name() +
          " (δ, F_bs and e1 … e4 agree to within a third of their noise, " + ShiftText(shift) +
          "): one drive given twice, left out of the estimation so that the stated std is one "
          "drive's, not as if two were independent");
      drop.push_back(i);
      break;
    }
  }
  for (const VehicleLog& v : validation) {
    const DriveStats validation_stats = StatsOf(v);
    for (size_t j = 0; j < logs.size() && within_bound(); ++j) {
      long shift = 0;
      if (!SameDrive(logs[j], stats[j], v, validation_stats, &shift, &work)) continue;
      warnings->push_back(v.Name() + ": this validation log holds the drive of estimation log " +
                          logs[j].Name() + " (" + ShiftText(shift) +
                          "): its fit is not a validation");
      break;
    }
  }
  return drop;
}

}  // namespace bstune::identify_internal

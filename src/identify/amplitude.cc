// The amplitude check (stage 0): how far a log goes beyond the tyres' linear range, and the
// samples --max-lateral-acceleration leaves out.
#include "amplitude.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <utility>

#include "bstune/format.h"

namespace bstune::identify_internal {

LogAmplitude EstimateAmplitude(const VehicleLog& log, const VehicleParams* vehicle) {
  LogAmplitude a;
  const size_t n = log.size();
  a.ay.resize(n);
  const auto logged = log.optional.find("ay");
  if (logged != log.optional.end() && logged->second.size() == n) {
    a.ay = logged->second;
    a.from_accelerometer = true;
  } else {
    // a_y = v̇_y + v_x r = ë₁ + v_x ψ̇_des: the slope of the measured ė₁ over about 0.1 s (a
    // central difference over one sample would amplify the sensor's noise tenfold).
    const double span =
        n > 1 ? 0.05 * static_cast<double>(n - 1) / (log.t.back() - log.t.front()) : 1.0;
    const size_t m = std::max<size_t>(1, static_cast<size_t>(std::llround(span)));
    for (size_t k = 0; k < n; ++k) {
      const size_t lo = k >= m ? k - m : 0, hi = std::min(n - 1, k + m);
      const double slope = hi > lo ? (log.e[1][hi] - log.e[1][lo]) / (log.t[hi] - log.t[lo]) : 0.0;
      a.ay[k] = slope + log.vx[k] * log.psi_dot_des[k];
    }
  }
  if (vehicle) {
    a.alpha_f.resize(n);
    a.alpha_r.resize(n);
    for (size_t k = 0; k < n; ++k) {
      // v_y = ė₁ − v_x e₂ (e₂: the heading error, e3 in the log), r = ė₂ + ψ̇_des.
      const double vx = log.vx[k], vy = log.e[1][k] - vx * log.e[2][k];
      const double r = log.e[3][k] + log.psi_dot_des[k];
      a.alpha_f[k] = log.delta[k] - (vy + vehicle->lf * r) / vx;
      a.alpha_r[k] = -(vy - vehicle->lr * r) / vx;
    }
  }
  return a;
}

bool LogAmplitude::Beyond(size_t k) const {
  if (std::abs(ay[k]) > kLinearLateralAcceleration) return true;
  return !alpha_f.empty() &&
         (std::abs(alpha_f[k]) > kLinearSlipAngle || std::abs(alpha_r[k]) > kLinearSlipAngle);
}

std::vector<VehicleLog> LimitAmplitude(std::vector<VehicleLog> pieces, const VehicleParams* vehicle,
                                       double max_lateral_acceleration,
                                       std::vector<std::string>* warnings) {
  if (pieces.empty()) return pieces;
  const std::string path = pieces.front().path;
  const bool limit = std::isfinite(max_lateral_acceleration);
  std::vector<VehicleLog> out;
  size_t total = 0, kept = 0, beyond = 0;
  double peak_ay = 0.0, peak_front = 0.0, peak_rear = 0.0;
  bool accelerometer = false, split = false;
  for (VehicleLog& piece : pieces) {
    const LogAmplitude a = EstimateAmplitude(piece, vehicle);
    accelerometer = a.from_accelerometer;
    const size_t n = piece.size();
    total += n;
    auto over = [&](size_t k) { return limit && std::abs(a.ay[k]) > max_lateral_acceleration; };
    // The runs of samples within the limit that are long enough to fit: the pieces kept.
    std::vector<std::pair<size_t, size_t>> runs;
    for (size_t k = 0; k < n;) {
      while (k < n && over(k)) ++k;
      const size_t begin = k;
      while (k < n && !over(k)) ++k;
      if (k - begin >= kMinPieceSamples || (!limit && k > begin)) runs.emplace_back(begin, k);
    }
    for (const std::pair<size_t, size_t>& run : runs) {
      for (size_t k = run.first; k < run.second; ++k) {
        ++kept;
        beyond += a.Beyond(k) ? 1 : 0;
        peak_ay = std::max(peak_ay, std::abs(a.ay[k]));
        if (!a.alpha_f.empty()) {
          peak_front = std::max(peak_front, std::abs(a.alpha_f[k]));
          peak_rear = std::max(peak_rear, std::abs(a.alpha_r[k]));
        }
      }
    }
    if (runs.size() == 1 && runs.front().first == 0 && runs.front().second == n) {
      out.push_back(std::move(piece));  // all of it within the limit
      continue;
    }
    split = true;
    for (const std::pair<size_t, size_t>& run : runs) {
      out.push_back(piece.Rows(run.first, run.second));
    }
  }
  if (split) {
    for (size_t i = 0; i < out.size(); ++i) {
      out[i].piece = static_cast<int>(i + 1);
      out[i].pieces = static_cast<int>(out.size());
    }
    warnings->push_back(path + ": --max-lateral-acceleration " +
                        FormatNumber(max_lateral_acceleration, "%.4g") + " m/s^2 left out " +
                        std::to_string(total - kept) + " of " + std::to_string(total) +
                        " samples (with the runs between them too short to fit); " +
                        std::to_string(out.size()) + " piece(s) remain");
    if (out.empty()) {
      throw ConfigError(
          path, "--max-lateral-acceleration",
          "no piece of " + std::to_string(kMinPieceSamples) + " samples within the limit remains");
    }
  }
  const double share = kept > 0 ? static_cast<double>(beyond) / static_cast<double>(kept) : 0.0;
  if (share > kSaturatedShare) {
    const double deg = 180.0 / std::numbers::pi;
    warnings->push_back(
        path + ": " + FormatNumber(100.0 * share, "%.3g") +
        " % of the samples are beyond the tyres' linear range (|a_y| > " +
        FormatNumber(kLinearLateralAcceleration, "%.2g") + " m/s^2" +
        (vehicle ? " or a slip angle > " + FormatNumber(kLinearSlipAngle * deg, "%.2g") + " deg"
                 : std::string()) +
        "; peak |a_y| " + FormatNumber(peak_ay, "%.3g") + " m/s^2" +
        (accelerometer ? " (logged ay)" : " (from the slope of e2)") +
        (vehicle ? ", slip front " + FormatNumber(peak_front * deg, "%.3g") + " deg, rear " +
                       FormatNumber(peak_rear * deg, "%.3g") + " deg"
                 : std::string()) +
        "): tyre saturation biases a24, a42 and a43 (the model fits the secant stiffness); "
        "--max-lateral-acceleration A leaves the samples above A out");
  }
  return out;
}

}  // namespace bstune::identify_internal

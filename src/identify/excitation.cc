#include "excitation.h"

#include <algorithm>
#include <cmath>

namespace bstune::identify_internal {

double NoiseStd(const std::vector<const std::vector<double>*>& series) {
  std::vector<double> d2;
  double scale = 0.0;
  for (const auto* y : series) {
    for (size_t k = 1; k + 1 < y->size(); ++k) {
      d2.push_back(std::abs((*y)[k + 1] - 2.0 * (*y)[k] + (*y)[k - 1]));
      scale = std::max(scale, std::abs((*y)[k]));
    }
  }
  if (d2.empty()) return 1.0;
  std::nth_element(d2.begin(), d2.begin() + d2.size() / 2, d2.end());
  const double mad = d2[d2.size() / 2];
  return std::max(mad / (0.6745 * std::sqrt(6.0)), 1e-9 * (scale + 1e-9));
}

double StdOf(const std::vector<const std::vector<double>*>& series) {
  double sum = 0, sq = 0;
  size_t n = 0;
  for (const auto* y : series) {
    for (double v : *y) {
      sum += v;
      sq += v * v;
      ++n;
    }
  }
  if (n < 2) return 0.0;
  const double mean = sum / n;
  return std::sqrt(std::max(0.0, sq / n - mean * mean));
}

double DistinctNoiseStd(const std::vector<const std::vector<double>*>& u) {
  std::vector<std::vector<double>> distinct(u.size());
  std::vector<const std::vector<double>*> views;
  for (size_t i = 0; i < u.size(); ++i) {
    for (size_t k = 0; k < u[i]->size(); ++k) {
      if (k == 0 || (*u[i])[k] != (*u[i])[k - 1]) distinct[i].push_back((*u[i])[k]);
    }
    views.push_back(&distinct[i]);
  }
  return NoiseStd(views);
}

Excitation AnalyseExcitation(const std::vector<VehicleLog>& logs, bool grey_box, double vx,
                             std::vector<std::string>* warnings) {
  Excitation ex;
  std::vector<const std::vector<double>*> deltas, psids, forces, speeds;
  for (const VehicleLog& l : logs) {
    deltas.push_back(&l.delta);
    psids.push_back(&l.psi_dot_des);
    forces.push_back(&l.F_bs);
    speeds.push_back(&l.vx);
  }
  // An input is excited when it varies clearly above its own sample-to-sample noise (a signal
  // that is only sensor noise, like ψ̇_des on a straight road, does not count).
  // Measured inputs: held samples (a 20 Hz camera logged at 100 Hz) are dropped before the noise
  // estimate.
  auto excited = [](const std::vector<const std::vector<double>*>& u, double floor) {
    const double spread = StdOf(u);
    return spread > floor && spread > 5.0 * DistinctNoiseStd(u);
  };
  ex.delta = excited(deltas, 1e-5);
  // ψ̇_des comes from the camera's curvature: count it as excited only if its 1 s moving average
  // keeps most of its spread (real curvature), not if it is frame-to-frame noise.
  auto low_frequency = [&](const std::vector<const std::vector<double>*>& u) {
    std::vector<std::vector<double>> smooth(u.size());
    std::vector<const std::vector<double>*> views;
    for (size_t i = 0; i < u.size(); ++i) {
      const VehicleLog& l = logs[i];
      const double dt = (l.t.back() - l.t.front()) / std::max<size_t>(1, l.size() - 1);
      const size_t w = std::max<size_t>(1, static_cast<size_t>(1.0 / dt));
      double acc = 0.0;
      for (size_t k = 0; k < u[i]->size(); ++k) {
        acc += (*u[i])[k];
        if (k >= w) acc -= (*u[i])[k - w];
        if (k + 1 >= w) smooth[i].push_back(acc / w);
      }
      views.push_back(&smooth[i]);
    }
    return StdOf(views) > 0.5 * StdOf(u);
  };
  ex.psid = excited(psids, 1e-5) && low_frequency(psids);
  ex.force = StdOf(forces) > 1.0;  // a command: no sensor noise
  if (!grey_box && StdOf(speeds) > 0.05 * vx) {
    warnings->push_back(
        "the estimation logs' speeds vary by more than 5 % (free mode "
        "fits one set of coefficients; use grey-box across speeds)");
  }
  if (ex.none()) return ex;
  if (!ex.delta) warnings->push_back("the steering angle delta is not excited");
  if (!ex.psid) {
    warnings->push_back(
        "psi_dot_des is not excited (straight road): b_w2 and b_w4 are not identifiable" +
        std::string(grey_box ? " from the data (they follow from Cf, Cr, Iz)" : ""));
  }
  if (!ex.force) warnings->push_back("F_bs is not excited: b_F4 is not identifiable");
  return ex;
}

}  // namespace bstune::identify_internal

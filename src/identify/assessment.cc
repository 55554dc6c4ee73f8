#include <ceres/jet.h>

#include <cmath>
#include <limits>
#include <optional>

#include "bstune/format.h"
#include "covariance.h"
#include "excitation.h"

namespace bstune::identify_internal {

void Assess(Shooting* s, const Covariances& covariances, const std::vector<VehicleLog>& validation,
            IdentifiedModel* model, IdentifySummary* summary) {
  const IdentifyOptions& opt = *s->options;
  const std::vector<VehicleLog>& logs = *s->logs;
  const int P = covariances.P, Pc = s->Pc;
  const std::vector<double>& cov = covariances.stated;
  const std::vector<double>& cov_white = covariances.white;
  // Coefficients at the mean speed, with standard deviations.
  if (s->grey) {
    using Jet = ceres::Jet<double, 3>;
    Jet p[3], c[kNumCoefficients];
    for (int i = 0; i < 3; ++i) p[i] = Jet(s->theta_grey[i], i);
    const VehicleParams& v = *opt.vehicle;
    LateralCoefficientsOf(p[0], p[1], p[2], v.m, v.lf, v.lr, v.tw, model->vx, c);
    std::array<double, 11> values;
    for (int i = 0; i < kNumCoefficients; ++i) {
      values[i] = c[i].a;
      double var = 0;
      for (int a = 0; a < 3; ++a) {
        for (int b = 0; b < 3; ++b) var += c[i].v[a] * cov[a * P + b] * c[i].v[b];
      }
      model->std[i] = std::sqrt(std::max(0.0, var));
      model->identifiable[i] = std::isfinite(model->std[i]);
      double var_white = 0;
      for (int a = 0; a < 3; ++a) {
        for (int b = 0; b < 3; ++b) var_white += c[i].v[a] * cov_white[a * P + b] * c[i].v[b];
      }
      model->std_white[i] = std::sqrt(std::max(0.0, var_white));
      // Never below the white std, for the derived coefficients too.
      if (model->std_white[i] > model->std[i]) model->std[i] = model->std_white[i];
    }
    model->coefficients = LateralCoefficients::FromValues(values.data(), model->vx);
    for (int i = 0; i < 3; ++i) {
      model->physical[i] = s->theta_grey[i];
      model->physical_std[i] = std::sqrt(std::max(0.0, cov[i * P + i]));
      for (int j = 0; j < 3; ++j) {
        model->physical_correlation[i][j] =
            cov[i * P + j] / std::sqrt(cov[i * P + i] * cov[j * P + j]);
      }
    }
    const char* names[] = {"Cf", "Cr", "Iz"};
    for (int i = 0; i < 3; ++i) {
      if (!std::isfinite(model->physical_std[i])) {
        summary->warnings.push_back(std::string(names[i]) + " is not identifiable from these logs");
      } else if (!(model->physical_std[i] < 0.2 * std::abs(model->physical[i]))) {
        summary->warnings.push_back(
            std::string(names[i]) +
            " is poorly identified (relative standard deviation above 20 %)");
      }
    }
  } else {
    model->coefficients = LateralCoefficients::FromValues(s->theta_free.data(), model->vx);
    for (int i = 0; i < kNumCoefficients; ++i) {
      model->identifiable[i] = !s->fixed[i] && std::isfinite(cov[i * P + i]);
      model->std[i] = model->identifiable[i] ? std::sqrt(std::max(0.0, cov[i * P + i])) : kNaN;
      if (!s->fixed[i] && !model->identifiable[i]) {
        summary->warnings.push_back(std::string(LateralCoefficients::kNames[i]) +
                                    " is not identifiable from these logs (rank deficiency)");
      }
      if (model->identifiable[i] && !(model->std[i] < 0.2 * std::abs(s->theta_free[i]))) {
        summary->warnings.push_back(
            std::string(LateralCoefficients::kNames[i]) +
            " is poorly identified (relative standard deviation above 20 %)");
      }
    }
  }
  if (model->brake_lag_estimated) {
    const double var = cov[Pc * P + Pc], lag = model->inputs.brake_lag_s;
    model->brake_lag_std = std::isfinite(var) ? std::sqrt(std::max(0.0, var)) : kNaN;
    if (!std::isfinite(model->brake_lag_std)) {
      summary->warnings.push_back("the brake lag is not identifiable from these logs");
    } else if (!(model->brake_lag_std < 0.2 * lag)) {
      summary->warnings.push_back("the brake lag is poorly identified (" +
                                  FormatNumber(lag, "%.3g") + " +- " +
                                  FormatNumber(model->brake_lag_std, "%.3g") + " s)");
    }
    if (lag >= 0.999 * kMaxBrakeLag) {
      summary->warnings.push_back("the brake lag is at its upper bound (" +
                                  FormatNumber(kMaxBrakeLag, "%.3g") +
                                  " s): F_bs may not be the force the car sees");
    }
  }
  // Model adequacy: residuals far above the measurement's own sample-to-sample noise are
  // structured error the model leaves (unmodelled dynamics, or filtered sensors).
  {
    std::string structured;
    for (int i = 0; i < 4; ++i) {
      std::vector<const std::vector<double>*> y;
      for (const VehicleLog& l : logs) y.push_back(&l.e[i]);
      const double floor = DistinctNoiseStd(y), spread = StdOf(y);
      model->residual_to_noise[i] = model->noise_std[i] / floor;
      if (model->residual_to_noise[i] > 3.0 && model->noise_std[i] > 1e-3 * spread) {
        structured += std::string(structured.empty() ? "" : ", ") + "e" + std::to_string(i + 1) +
                      " " + FormatNumber(model->residual_to_noise[i], "%.3g") + "x";
      }
    }
    if (!structured.empty()) {
      summary->warnings.push_back(
          "model mismatch: the residuals are well above the measurements' sample-to-sample "
          "noise (" +
          structured +
          "), so the model does not explain everything in these logs (unmodelled dynamics or "
          "filtered sensors); the stated std covers the part of the mismatch that varies over "
          "the logs, not a bias common to all of them: check the model with --validate on other "
          "logs");
    }
  }
  // The steering's sign: a road-wheel angle to the left pushes the car left and yaws it left
  // (b_d2 = C_f/m > 0, b_d4 = l_f C_f/I_z > 0 in eq. (83)). Both below 0 by more than 3 std is a
  // log whose angle counts the other way (grey-box mode cannot fit it: C_f > 0 there).
  {
    const LateralCoefficients& c = model->coefficients;
    const double sd2 = model->std[LateralCoefficients::kBd2],
                 sd4 = model->std[LateralCoefficients::kBd4];
    if (c.b_d2 + 3.0 * sd2 < 0.0 && c.b_d4 + 3.0 * sd4 < 0.0) {
      summary->warnings.push_back(
          "the steering's sign looks flipped: b_d2 = " + FormatNumber(c.b_d2, "%.3g") + " +- " +
          FormatNumber(sd2, "%.3g") + " and b_d4 = " + FormatNumber(c.b_d4, "%.3g") + " +- " +
          FormatNumber(sd4, "%.3g") +
          " are both below 0 (a road-wheel angle to the left moves and yaws the car left, "
          "b_d2, b_d4 > 0): the log's delta likely counts to the right; negate it (ISO 8855: "
          "left positive) before identifying, or the controller's model is mirrored");
    }
  }
  // Assumption 2: one verdict, from a24 and its std.
  const Assumption2Report a2 = CheckAssumption2(model->coefficients);
  model->assumption2_holds = a2.holds;
  model->assumption2_margin = a2.margin;
  const double a24 = model->coefficients.a24, a24_std = model->std[kA24];
  using V = IdentifiedModel::Verdict;
  model->assumption2_verdict = !std::isfinite(a24_std)     ? V::kNotEstablished
                               : a24 - 3.0 * a24_std > 0.0 ? V::kHolds
                               : a24 + 3.0 * a24_std < 0.0 ? V::kFails
                                                           : V::kNotEstablished;
  model->assumption2_confident = model->assumption2_verdict == V::kHolds;
  const std::string a24_text =
      "a24 = " + FormatNumber(a24, "%.3g") + " +- " + FormatNumber(a24_std, "%.3g");
  if (model->assumption2_verdict == V::kNotEstablished) {
    summary->warnings.push_back("Assumption 2 (a24 > 0) is not established: " + a24_text +
                                ", within 3 std of 0 (or without a std): these logs do not "
                                "determine its sign");
  } else if (model->assumption2_verdict == V::kFails) {
    summary->warnings.push_back("Assumption 2 (a24 > 0) fails: " + a24_text +
                                ", more than 3 std below 0; " + a2.message);
  }

  // Fit % by pure simulation, per log (coefficients following the logged speed as in the fit).

  auto fit = [&](const VehicleLog& l, bool is_validation, std::array<double, 2> off) {
    LogFit f;
    f.path = l.Name();
    f.validation = is_validation;
    f.offsets = off;
    f.mean_speed = l.MeanSpeed();
    LateralCoefficients c = model->coefficients;
    if (s->grey) {
      double values[kNumCoefficients];
      const VehicleParams& v = *opt.vehicle;
      LateralCoefficientsOf(s->theta_grey[0], s->theta_grey[1], s->theta_grey[2], v.m, v.lf, v.lr,
                            v.tw, f.mean_speed, values);
      c = LateralCoefficients::FromValues(values, f.mean_speed);
    }
    f.coefficients = c;
    // Estimation logs keep their estimated offsets; a validation log's own offsets (its bank,
    // crosswind) are unknown and fitted with its initial state.
    const InitialFit start =
        FitInitialState(c, l, off, model->inputs, is_validation && opt.estimate_offsets);
    f.x0 = start.x0;
    f.offsets = start.offsets;
    const auto sim = SimulateLateralModel(c, l, f.offsets, f.x0, model->inputs);
    double mean = 0;
    for (int i = 0; i < 4; ++i) {
      f.fit_percent[i] = FitPercent(l.e[i], sim[i]);
      mean += f.fit_percent[i];
    }
    f.mean_fit_percent = mean / 4;
    const std::array<const std::vector<double>*, 3> inputs = {&l.delta, &l.psi_dot_des, &l.F_bs};
    for (int i = 0; i < 4; ++i) {
      std::vector<double> residual(l.e[i].size());
      bool finite = sim[i].size() == residual.size();
      for (size_t k = 0; finite && k < residual.size(); ++k) {
        residual[k] = l.e[i][k] - sim[i][k];
        finite = std::isfinite(residual[k]);
      }
      if (finite) {
        f.residual_tests[i] = TestResiduals(residual, inputs);
      } else {
        f.residual_tests[i].verdict = "not tested (the simulation is not finite)";
      }
    }
    f.ahead_fit_percent = AheadFitPercent(c, l, f.offsets, model->inputs, opt.ahead_horizon_s);
    return f;
  };
  for (size_t li = 0; li < logs.size(); ++li)
    model->fits.push_back(fit(logs[li], false, s->offsets[li]));
  for (const VehicleLog& l : validation) model->fits.push_back(fit(l, true, {0.0, 0.0}));
  model->ahead_horizon_s = opt.ahead_horizon_s;
  // A pure-simulation fit below 50 % is said, with the k-step-ahead fit beside it.
  for (const LogFit& f : model->fits) {
    std::string low, ahead;
    for (int i = 0; i < 4; ++i) {
      if (!(f.fit_percent[i] < 50.0)) continue;
      low += (low.empty() ? "" : ", ") + std::string("e") + std::to_string(i + 1) + " " +
             FormatNumber(f.fit_percent[i], "%.3g") + " %";
      ahead += (ahead.empty() ? "" : ", ") + std::string("e") + std::to_string(i + 1) + " " +
               FormatNumber(f.ahead_fit_percent[i], "%.3g") + " %";
    }
    if (low.empty()) continue;
    summary->warnings.push_back(
        f.path + (f.validation ? " (validation)" : " (estimation)") +
        ": pure-simulation fit below 50 % (" + low +
        "): the model drifts from this log over its length (a marginally damped model does, even "
        "when right); its " +
        FormatNumber(opt.ahead_horizon_s, "%g") + " s-ahead fit: " + ahead);
  }
  // Never a number that was not identified: the vehicle's value (eq. (83) at the model's
  // speed), or none.
  auto values = model->coefficients.Values();
  const std::optional<std::array<double, kNumCoefficients>> vehicle =
      opt.vehicle ? std::optional(LateralErrorCoefficients(*opt.vehicle, model->vx).Values())
                  : std::nullopt;
  for (int i = 0; i < kNumCoefficients; ++i) {
    model->source[i] = model->identifiable[i] ? CoefficientSource::kEstimated
                       : vehicle              ? CoefficientSource::kVehicle
                                              : CoefficientSource::kNone;
    if (model->source[i] == CoefficientSource::kVehicle) values[i] = (*vehicle)[i];
  }
  model->coefficients = LateralCoefficients::FromValues(values.data(), model->coefficients.vx);
}

}  // namespace bstune::identify_internal

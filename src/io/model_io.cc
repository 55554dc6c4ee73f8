#include "bstune/io/model_io.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include "bstune/format.h"
#include "bstune/io/atomic_file.h"
#include "bstune/io/plot.h"
#include "bstune/version.h"
#include "json_config.h"

namespace bstune {

namespace {
using io::JsonNumber;
using nlohmann::json;
std::string Fmt(double v, const char* f = "%.6g") { return FormatNumber(v, f); }

json Numbers(const std::vector<double>& v) {
  json a = json::array();
  for (double x : v) a.push_back(JsonNumber(x));
  return a;
}

// A log's residual tests (residual_test.h) per output.
json ResidualTestsJson(const std::array<ResidualTest, 4>& tests) {
  json j = {{"lags", kResidualLags}, {"ljung_box_limit", kLjungBoxLimit}};
  for (int i = 0; i < 4; ++i) {
    const ResidualTest& t = tests[static_cast<size_t>(i)];
    json o = {{"verdict", t.verdict}, {"white", t.white}, {"samples", t.samples}};
    if (t.tested) {
      o["ljung_box_q"] = JsonNumber(t.ljung_box_q);
      o["auto_bound"] = JsonNumber(t.auto_bound);
      o["autocorrelation"] = Numbers(t.autocorrelation);
      o["auto_outside"] = t.auto_outside;
      json cross = json::object();
      for (int u = 0; u < 3; ++u) {
        const size_t U = static_cast<size_t>(u);
        if (t.cross[U].empty()) {
          cross[ResidualInputName(u)] = nullptr;  // a constant input
          continue;
        }
        cross[ResidualInputName(u)] = {{"bound", JsonNumber(t.cross_bound[U])},
                                       {"correlated", t.cross_correlated[U]},
                                       {"outside", t.cross_outside[U]},
                                       {"values", Numbers(t.cross[U])}};
      }
      o["cross"] = cross;
    }
    j["e" + std::to_string(i + 1)] = o;
  }
  return j;
}
}  // namespace

std::string ModelToJson(const IdentifiedModel& m, const IdentifySummary& summary,
                        const IdentifyOptions& o) {
  json j;
  j["bstune_version"] = kVersion;
  j["mode"] = m.mode == IdentifyMode::kFree ? "free" : "grey-box";
  j["vx"] = m.vx;
  j["brake_lag_s"] = m.inputs.brake_lag_s;
  j["brake_lag"] = {{"estimated", m.brake_lag_estimated},
                    {"std", m.brake_lag_estimated ? JsonNumber(m.brake_lag_std) : json()}};
  if (!m.brake_lag_note.empty()) j["brake_lag"]["note"] = m.brake_lag_note;
  j["inputs"] = {{"follow_speed", m.inputs.follow_speed},
                 {"psi_dot_des", m.inputs.psid_average_s == 0.0        ? "logged"
                                 : std::isinf(m.inputs.psid_average_s) ? "log mean"
                                                                       : "moving average"}};
  json between, tried = json::array();
  for (int i = 0; i < kNumLogInputs; ++i) {
    between[kLogInputNames[i]] = {{"value", ToString(m.inputs.intersample[i])},
                                  {"source", m.intersample_source[i]}};
  }
  for (const IntersampleCandidate& c : m.intersample_candidates) {
    json e;
    for (int i = 0; i < kNumLogInputs; ++i) e[kLogInputNames[i]] = ToString(c.intersample[i]);
    e["aic"] = JsonNumber(c.aic);
    tried.push_back(e);
  }
  if (m.inputs.steering_ratio > 0.0) {
    j["inputs"]["delta"] = {{"from", "steering_wheel"},
                            {"steering_ratio", m.inputs.steering_ratio},
                            {"source", o.steering_ratio > 0.0 ? "option" : "vehicle"}};
  }
  j["inputs"]["intersample"] = between;
  j["inputs"]["intersample_candidates"] = tried;
  json c, s, source;
  for (int i = 0; i < 11; ++i) {
    c[LateralCoefficients::kNames[i]] = JsonNumber(m.Value(i));
    s[LateralCoefficients::kNames[i]] = m.identifiable[i] ? JsonNumber(m.std[i]) : json();
    source[LateralCoefficients::kNames[i]] = ToString(m.source[static_cast<size_t>(i)]);
  }
  j["coefficients"] = c;
  j["std"] = s;
  j["coefficient_source"] = source;
  json sw;
  for (int i = 0; i < 11; ++i) {
    sw[LateralCoefficients::kNames[i]] = m.identifiable[i] ? JsonNumber(m.std_white[i]) : json();
  }
  j["std_white"] = sw;
  j["uncertainty"] = {
      {"method", m.uncertainty_clusters >= 4 ? "cluster-robust sandwich" : "white residuals"},
      {"clusters", m.uncertainty_clusters},
      {"cluster_s", o.cluster_s},
      {"input_noise_replicates", m.input_noise_replicates},
      {"delta_noise_std", m.delta_noise_std},
      {"psi_dot_des_noise_std", m.psid_noise_std},
      {"note",
       "std: the cluster-robust (sandwich, CR3) standard deviation over clusters of "
       "consecutive segments, never below std_white, the white-residual s^2 (J^T J)^-1 one; "
       "with input_noise_replicates > 0 it also holds the spread of the final solve repeated "
       "with a second realisation of the steering sensor's noise"}};
  if (m.mode == IdentifyMode::kGreyBox) {
    const char* names[] = {"Cf", "Cr", "Iz"};
    json p, ps;
    for (int i = 0; i < 3; ++i) {
      p[names[i]] = JsonNumber(m.physical[i]);
      ps[names[i]] = JsonNumber(m.physical_std[i]);
    }
    j["physical"] = p;
    j["physical_std"] = ps;
    json pw;
    for (int i = 0; i < 3; ++i) pw[names[i]] = JsonNumber(m.physical_std_white[i]);
    j["physical_std_white"] = pw;
    json corr = json::array();
    for (int i = 0; i < 3; ++i) {
      json row = json::array();
      for (int k = 0; k < 3; ++k) row.push_back(JsonNumber(m.physical_correlation[i][k]));
      corr.push_back(row);
    }
    j["correlation"] = {{"order", {"Cf", "Cr", "Iz"}}, {"matrix", corr}};
    if (o.vehicle) {
      j["known"] = {{"vehicle", o.vehicle->name},
                    {"m", o.vehicle->m},
                    {"lf", o.vehicle->lf},
                    {"lr", o.vehicle->lr},
                    {"tw", o.vehicle->tw}};
    }
  }
  j["noise_std"] = {m.noise_std[0], m.noise_std[1], m.noise_std[2], m.noise_std[3]};
  j["residual_to_noise"] = {JsonNumber(m.residual_to_noise[0]), JsonNumber(m.residual_to_noise[1]),
                            JsonNumber(m.residual_to_noise[2]), JsonNumber(m.residual_to_noise[3])};
  json fits = json::array();
  for (const LogFit& f : m.fits) {
    json e = {{"log", f.path},
              {"role", f.validation ? "validation" : "estimation"},
              {"mean_speed", f.mean_speed},
              {"e1", JsonNumber(f.fit_percent[0])},
              {"e2", JsonNumber(f.fit_percent[1])},
              {"e3", JsonNumber(f.fit_percent[2])},
              {"e4", JsonNumber(f.fit_percent[3])},
              {"mean", JsonNumber(f.mean_fit_percent)}};
    e["ahead"] = {{"horizon_s", m.ahead_horizon_s},
                  {"e1", JsonNumber(f.ahead_fit_percent[0])},
                  {"e2", JsonNumber(f.ahead_fit_percent[1])},
                  {"e3", JsonNumber(f.ahead_fit_percent[2])},
                  {"e4", JsonNumber(f.ahead_fit_percent[3])}};
    e["offsets"] = {{"e2", f.offsets[0]}, {"e4", f.offsets[1]}};
    e["x0"] = {f.x0[0], f.x0[1], f.x0[2], f.x0[3]};
    e["residuals"] = ResidualTestsJson(f.residual_tests);
    fits.push_back(e);
  }
  j["fit_percent"] = fits;
  j["aic"] = JsonNumber(m.aic);
  const bool determined = m.assumption2_verdict != IdentifiedModel::Verdict::kNotEstablished;
  j["assumption2"] = {{"verdict", ToString(m.assumption2_verdict)},
                      {"holds", m.assumption2_verdict == IdentifiedModel::Verdict::kHolds},
                      {"margin", determined ? JsonNumber(m.assumption2_margin) : json()},
                      {"a24", JsonNumber(m.coefficients.a24)},
                      {"a24_std", JsonNumber(m.std[2])},
                      {"confident", m.assumption2_confident}};
  j["warnings"] = summary.warnings;
  j["ceres"] = {{"report", summary.ceres_report},
                {"final_cost", summary.final_cost},
                {"residuals", summary.residuals},
                {"parameters", summary.parameters},
                {"rank_deficient", summary.covariance_rank_deficient},
                {"time_s", summary.total_time_in_seconds}};
  return j.dump(2) + "\n";
}

std::string IntersampleSummary(const IdentifiedModel& m) {
  std::string out;
  for (int i = 0; i < kNumLogInputs; ++i) {
    out += std::string(i > 0 ? ", " : "") + kLogInputNames[i] + " " +
           ToString(m.inputs.intersample[i]) + " (" + m.intersample_source[i] + ")";
  }
  return out;
}

std::string ModelReportMarkdown(const IdentifiedModel& m, const IdentifySummary& summary,
                                const std::vector<std::string>& plots) {
  std::ostringstream r;
  r << "# Identified lateral error model (eq. (83))\n\n";
  r << "Mode: "
    << (m.mode == IdentifyMode::kFree ? "free (11 coefficients)" : "grey-box (Cf, Cr, Iz)")
    << "; coefficients at v_x = " << Fmt(m.vx, "%.4g") << " m/s (" << Fmt(m.vx * 3.6, "%.4g")
    << " km/h); " << summary.residuals << " residuals, " << summary.parameters << " parameters; "
    << Fmt(summary.total_time_in_seconds, "%.3g") << " s.\n\n";
  if (!summary.warnings.empty()) {
    r << "## Warnings\n\n";
    for (const std::string& w : summary.warnings) r << "- " << w << "\n";
    r << "\n";
  }
  r << "## Coefficients\n\n"
    << (m.uncertainty_clusters >= 4
            ? "std: cluster-robust over " + std::to_string(m.uncertainty_clusters) +
                  " clusters of consecutive segments (holds for correlated residuals and "
                  "mismatch that varies over the logs); white: what white residuals and a "
                  "correct model would give.\n\n"
            : "std: white residuals (too few clusters for the robust one).\n\n")
    << (m.input_noise_replicates > 0
            ? "It includes the spread of " + std::to_string(m.input_noise_replicates) +
                  " re-solves with a second realisation of the steering sensor's noise "
                  "added (δ noise std " +
                  Fmt(m.delta_noise_std, "%.3g") + " rad; errors in variables).\n\n"
            : std::string())
    << "| coefficient | value | std | relative std | std (white) |\n|---|---|---|---|---|\n";
  const auto values = m.coefficients.Values();
  for (int i = 0; i < 11; ++i) {
    const CoefficientSource from = m.source[static_cast<size_t>(i)];
    r << "| " << LateralCoefficients::kNames[i] << " | " << Fmt(m.Value(i)) << " | "
      << (m.identifiable[i]                     ? Fmt(m.std[i], "%.3g")
          : from == CoefficientSource::kVehicle ? std::string("not identifiable: the vehicle's")
                                                : std::string("not identifiable: no value"))
      << " | " << (m.identifiable[i] ? Fmt(100 * m.std[i] / std::abs(values[i]), "%.3g %%") : "—")
      << " | " << (m.identifiable[i] ? Fmt(m.std_white[i], "%.3g") : "—") << " |\n";
  }
  if (m.mode == IdentifyMode::kGreyBox) {
    r << "\n## Physical parameters\n\n| | value | std | std (white) |\n|---|---|---|---|\n";
    const char* names[] = {"Cf [N/rad]", "Cr [N/rad]", "Iz [kg m²]"};
    for (int i = 0; i < 3; ++i) {
      r << "| " << names[i] << " | " << Fmt(m.physical[i]) << " | "
        << Fmt(m.physical_std[i], "%.3g") << " | " << Fmt(m.physical_std_white[i], "%.3g")
        << " |\n";
    }
    r << "\nCorrelation (Cf, Cr, Iz):\n\n";
    for (int i = 0; i < 3; ++i) {
      r << "    ";
      for (int k = 0; k < 3; ++k) r << Fmt(m.physical_correlation[i][k], "%+.3f") << " ";
      r << "\n";
    }
  }
  r << "\n## Brake lag\n\n"
    << Fmt(m.inputs.brake_lag_s * 1e3, "%.4g") << " ms between the logged F_bs and the force: "
    << (m.brake_lag_estimated
            ? "estimated with the coefficients, std " + Fmt(m.brake_lag_std * 1e3, "%.3g") +
                  " ms (the coefficients' std include its uncertainty)."
        : m.brake_lag_note.empty() ? std::string("fixed (not estimated).")
                                   : "the model without lag (" + m.brake_lag_note + ").")
    << "\n";
  r << "\n## Inputs between samples\n\n"
    << IntersampleSummary(m)
    << " (zoh: held for the sample, as a data-acquisition or by-wire system applies a command; "
       "foh: linear; cubic: smooth through four samples. auto: the lowest AIC of the weighting "
       "pass; a log's own `# intersample:` line wins for that log).\n";
  if (!m.intersample_candidates.empty()) {
    double lowest = m.intersample_candidates.front().aic;
    for (const IntersampleCandidate& c : m.intersample_candidates) lowest = std::min(lowest, c.aic);
    r << "\n| delta | psi_dot_des | F_bs | AIC | ΔAIC |\n|---|---|---|---|---|\n";
    for (const IntersampleCandidate& c : m.intersample_candidates) {
      r << "| " << ToString(c.intersample[0]) << " | " << ToString(c.intersample[1]) << " | "
        << ToString(c.intersample[2]) << " | " << Fmt(c.aic, "%.8g") << " | "
        << Fmt(c.aic - lowest, "%.4g") << " |\n";
    }
  }
  using V = IdentifiedModel::Verdict;
  r << "\n## Assumption 2\n\n"
    << (m.assumption2_verdict == V::kHolds   ? "Holds"
        : m.assumption2_verdict == V::kFails ? "**Fails**"
                                             : "**Not established**")
    << ": a24 = " << Fmt(m.coefficients.a24, "%.4g") << " ± " << Fmt(m.std[2], "%.3g")
    << (m.assumption2_verdict == V::kHolds   ? ", more than 3 std above 0"
        : m.assumption2_verdict == V::kFails ? ", more than 3 std below 0"
                                             : ", within 3 std of 0: its sign is not determined")
    << (m.assumption2_verdict != V::kNotEstablished
            ? " (margin a24 s + a23: " + Fmt(m.assumption2_margin, "%.4g") + " 1/s)."
            : std::string("."))
    << "\n\n## Fit (NRMSE, pure simulation from the least-squares initial state; validation logs "
       "also fit their own e2/e4 offsets)\n\n"
    << "| log | role | speed [km/h] | e1 | e2 | e3 | e4 | mean "
       "|\n|---|---|---|---|---|---|---|---|\n";
  for (const LogFit& f : m.fits) {
    r << "| " << f.path << " | " << (f.validation ? "validation" : "estimation") << " | "
      << Fmt(f.mean_speed * 3.6, "%.4g");
    for (double p : f.fit_percent) r << " | " << Fmt(p, "%.1f %%");
    r << " | " << Fmt(f.mean_fit_percent, "%.1f %%") << " |\n";
  }
  r << "\n"
    << Fmt(m.ahead_horizon_s, "%g")
    << " s ahead (from the measured state at every tenth sample, as MATLAB compare's prediction "
       "horizon):\n\n| log | e1 | e2 | e3 | e4 |\n|---|---|---|---|---|\n";
  for (const LogFit& f : m.fits) {
    r << "| " << f.path;
    for (double p : f.ahead_fit_percent) r << " | " << Fmt(p, "%.1f %%");
    r << " |\n";
  }
  r << "\n## Residual tests (as MATLAB's resid)\n\n"
    << "Per output, the residual (measured minus the pure simulation above, its mean removed): "
       "white when its Ljung-Box Q over lags 1 to "
    << kResidualLags << " stays within chi-square(25)'s 1 % limit (" << Fmt(kLjungBoxLimit, "%.3g")
    << ") and no input correlates with it: at most 3 of the lags -25 to 25 beyond the 99 % bound "
       "(a 1 % binomial tail) and none beyond 3.72 / 2.576 times it (1 % over the 51 lags, "
       "Bonferroni). Lags are in samples of the log. Correlated residuals say the model leaves a "
       "dynamic "
       "unexplained (or the noise is coloured, as a camera's held frames make it).\n\n"
    << "| log | output | Ljung-Box Q | verdict |\n|---|---|---|---|\n";
  for (const LogFit& f : m.fits) {
    for (int i = 0; i < 4; ++i) {
      const ResidualTest& t = f.residual_tests[static_cast<size_t>(i)];
      r << "| " << f.path << " | e" << i + 1 << " | "
        << (t.tested ? Fmt(t.ljung_box_q, "%.4g") : std::string("-")) << " | " << t.verdict
        << " |\n";
    }
  }
  r << "\nAIC " << Fmt(m.aic) << ". Ceres: " << summary.ceres_report << "\n";
  if (!plots.empty()) {
    r << "\n## Measured against simulated\n\n";
    for (const std::string& p : plots) r << "![" << p << "](" << p << ")\n";
  }
  return r.str();
}

namespace {

// NAME_resid.csv and the script of NAME_resid.png: per output, the autocorrelation (lags 0 … 25)
// and the cross-correlation with F_bs (δ where F_bs is constant) over τ = −25 … 25, with bounds.
void AddResidualPlot(const std::filesystem::path& dir, const std::string& name,
                     const std::array<ResidualTest, 4>& tests, std::ostringstream* gp,
                     std::vector<std::string>* pngs) {
  const int input = tests[0].cross[2].empty() ? 0 : 2;
  std::string csv = "lag,e1,e2,e3,e4,e1_x,e2_x,e3_x,e4_x\n";
  auto cell = [](const std::vector<double>& v, int k) {
    return k >= 0 && static_cast<size_t>(k) < v.size() ? "," + CsvNumber(v[static_cast<size_t>(k)])
                                                       : std::string(",NaN");
  };
  for (int lag = -kResidualLags; lag <= kResidualLags; ++lag) {
    csv += std::to_string(lag);
    for (const ResidualTest& t : tests) csv += cell(t.autocorrelation, lag);
    for (const ResidualTest& t : tests) {
      csv += cell(t.cross[static_cast<size_t>(input)], lag + kResidualLags);
    }
    csv += '\n';
  }
  WriteFileAtomic(dir / (name + "_resid.csv"), csv);
  std::ostringstream& g = *gp;
  g << GnuplotOutput(pngs->size())
    << "set datafile missing 'NaN'\nunset key\nset multiplot layout 4,2 title "
    << GnuplotQuote(name + ": residual tests (99 % bounds)") << " noenhanced\nset xlabel 'lag'\n";
  for (int i = 0; i < 4; ++i) {
    const ResidualTest& t = tests[static_cast<size_t>(i)];
    const double auto_bound = t.tested ? t.auto_bound : 0.0;
    const double cross_bound = t.tested ? t.cross_bound[static_cast<size_t>(input)] : 0.0;
    g << "set ylabel 'e_" << i + 1 << "'\nset title 'autocorrelation'\nplot [0:" << kResidualLags
      << "] " << GnuplotQuote(name + "_resid.csv") << " every ::1 using 1:" << i + 2
      << " with impulses lw 2 notitle, " << CsvNumber(auto_bound)
      << " with lines dt 2 lc 'red' notitle, " << CsvNumber(-auto_bound)
      << " with lines dt 2 lc 'red' notitle\n"
      << "set title "
      << GnuplotQuote(std::string("cross-correlation with ") + ResidualInputName(input))
      << " noenhanced\nplot [" << -kResidualLags << ":" << kResidualLags << "] "
      << GnuplotQuote(name + "_resid.csv") << " every ::1 using 1:" << i + 6
      << " with impulses lw 2 notitle, " << CsvNumber(cross_bound)
      << " with lines dt 2 lc 'red' notitle, " << CsvNumber(-cross_bound)
      << " with lines dt 2 lc 'red' notitle\n";
  }
  g << "unset multiplot\nunset title\nset key\nset xlabel 'time [s]'\n";
  pngs->push_back(name + "_resid.png");
}

}  // namespace

std::vector<std::string> PlotModelFits(const std::filesystem::path& dir,
                                       const std::vector<ModelFitData>& fits) {
  std::vector<std::string> pngs;
  std::ostringstream gp;
  gp << "set datafile separator ','\nset terminal pngcairo size 900,800 enhanced font 'DejaVu "
        "Sans,10'\n"
        "set grid\nset key top right opaque box\nset xlabel 'time [s]'\n";
  for (const ModelFitData& fit : fits) {
    const VehicleLog& log = *fit.log;
    const std::string& name = fit.name;
    std::string csv = "t,e1,e2,e3,e4,e1_sim,e2_sim,e3_sim,e4_sim\n";
    for (size_t k = 0; k < log.size(); ++k) {
      csv += CsvNumber(log.t[k]);
      for (int i = 0; i < 4; ++i) csv += "," + CsvNumber(log.e[i][k]);
      for (int i = 0; i < 4; ++i) csv += "," + CsvNumber(fit.simulated[i][k]);
      csv += '\n';
    }
    WriteFileAtomic(dir / (name + ".csv"), csv);
    const std::string png = name + ".png";
    gp << GnuplotOutput(pngs.size()) << "set multiplot layout 4,1 title "
       << GnuplotQuote(name + ": measured against simulated") << " noenhanced\n";
    const char* units[] = {"e_1 [m]", "e_2 [m/s]", "e_3 [rad]", "e_4 [rad/s]"};
    for (int i = 0; i < 4; ++i) {
      gp << "set ylabel '" << units[i] << "'\nplot " << GnuplotQuote(name + ".csv")
         << " every ::1 using 1:" << i + 2
         << " with lines lw 1 title 'measured', '' every ::1 using 1:" << i + 6
         << " with lines lw 2 dt 2 title 'simulated'\n";
    }
    gp << "unset multiplot\n";
    pngs.push_back(png);
    if (fit.residuals != nullptr) AddResidualPlot(dir, name, *fit.residuals, &gp, &pngs);
  }
  gp << "unset output\n";
  RunGnuplot(dir, gp.str(), pngs);
  return pngs;
}

LateralCoefficients LoadModelCoefficients(const std::string& path) {
  return LoadModelFile(path).coefficients;
}

ModelFile LoadModelFile(const std::string& path) {
  return ParseModelFile(io::ReadConfigText(path), path);
}

ModelFile ParseModelFile(const std::string& text, const std::string& path) {
  const io::Json j = io::ParseJson(text, path);
  const io::Node root(j, path, "");
  ModelFile f;
  f.path = path;
  const io::Node c = root.Object("coefficients");
  LateralCoefficients& l = f.coefficients;
  double* fields[] = {&l.a22,  &l.a23,  &l.a24,  &l.a42,  &l.a43, &l.a44,
                      &l.b_d2, &l.b_d4, &l.b_w2, &l.b_w4, &l.b_F4};
  for (int i = 0; i < 11; ++i) {
    const char* name = LateralCoefficients::kNames[i];
    if (j.at("coefficients").contains(name) && j.at("coefficients").at(name).is_null()) {
      c.Fail(name,
             "null: not identified from the logs (its input was not excited); identify with "
             "--vehicle to take the vehicle's value, or from logs that excite it");
    }
    *fields[i] = c.Number(name);
  }
  l.vx = root.Number("vx", 0.0);
  f.std.fill(std::numeric_limits<double>::quiet_NaN());
  if (root.Has("std")) {
    const io::Json& s = j.at("std");
    for (int i = 0; i < 11; ++i) {
      const char* name = LateralCoefficients::kNames[i];
      if (s.contains(name) && s.at(name).is_number()) f.std[i] = s.at(name).get<double>();
    }
  }
  f.brake_lag_s = root.Number("brake_lag_s", 0.0);
  if (root.Has("inputs") && j.at("inputs").is_object() && j.at("inputs").contains("intersample")) {
    const io::Node between = root.Object("inputs").Object("intersample");
    for (int i = 0; i < kNumLogInputs; ++i) {
      if (!between.Has(kLogInputNames[i])) continue;
      const std::string v = between.Object(kLogInputNames[i]).String("value");
      if (!IntersampleFromString(v, &f.intersample[i]) || f.intersample[i] == Intersample::kAuto) {
        between.Object(kLogInputNames[i]).Fail("value", "'" + v + "' is not zoh, foh or cubic");
      }
    }
  }
  f.grey_box = root.String("mode", "free") == "grey-box";
  if (f.grey_box) {
    const io::Node known = root.Object("known");
    const io::Node phys = root.Object("physical");
    const io::Node phys_std = root.Object("physical_std");
    f.vehicle.name = known.String("vehicle", "identified");
    f.vehicle.m = known.Number("m");
    f.vehicle.lf = known.Number("lf");
    f.vehicle.lr = known.Number("lr");
    f.vehicle.tw = known.Number("tw");
    const char* names[] = {"Cf", "Cr", "Iz"};
    std::array<double, 3> sd{};
    for (int i = 0; i < 3; ++i) {
      f.physical[i] = phys.Number(names[i]);
      sd[i] = phys_std.Number(names[i], 0.0);
    }
    f.vehicle.Cf = f.physical[0];
    f.vehicle.Cr = f.physical[1];
    f.vehicle.Iz = f.physical[2];
    const io::Node corr = root.Object("correlation");
    for (int i = 0; i < 3; ++i) {
      std::vector<double> row;
      try {
        row = j.at("correlation").at("matrix").at(i).get<std::vector<double>>();
      } catch (const std::exception&) {
        corr.Fail("matrix", "needs 3 rows of 3 numbers");
      }
      if (row.size() != 3) corr.Fail("matrix", "needs 3 rows of 3 numbers");
      for (int k = 0; k < 3; ++k) f.physical_covariance[i][k] = row[k] * sd[i] * sd[k];
    }
    try {
      f.vehicle.Validate();
    } catch (const ConfigError& e) {
      root.Fail("known", e.what());
    }
  }
  return f;
}

LateralCoefficients ModelFile::AtSpeed(double vx) const {
  if (grey_box) return LateralErrorCoefficients(vehicle, vx);
  if (std::abs(vx - coefficients.vx) > 1e-6 * std::max(1.0, coefficients.vx)) {
    throw ConfigError(
        path, "",
        "a free model holds at its own speed only (vx = " + std::to_string(coefficients.vx) +
            " m/s, asked for " + std::to_string(vx) +
            " m/s); identify in grey-box mode to change the speed");
  }
  return coefficients;
}

}  // namespace bstune

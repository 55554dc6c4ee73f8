// The tuner's figures: convergence, before and after, Pareto front (data given; nothing is
// simulated here).
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "bstune/format.h"
#include "bstune/io/atomic_file.h"
#include "bstune/io/plot.h"
#include "bstune/io/tune_io.h"

namespace bstune {

std::vector<std::string> PlotConvergence(const std::filesystem::path& dir, const std::string& stem,
                                         const TuneSummary& s) {
  const std::string csv = stem + "_convergence.csv";
  std::ostringstream data;
  data << "evaluation,cost,best\n";
  double best = std::numeric_limits<double>::infinity();
  for (const TuneHistoryRow& r : s.history) {
    best = std::min(best, r.cost.total);
    data << r.evaluation << "," << r.cost.total << "," << best << "\n";
  }
  WriteFileAtomic(dir / csv, data.str());
  const std::string png = stem + "_convergence.png";
  std::ostringstream gp;
  gp << "set datafile separator ','\n"
        "set terminal pngcairo size 900,500 enhanced font 'DejaVu Sans,10'\n"
        "set grid\nset logscale y\nset key top right opaque box\n"
        "set xlabel 'evaluation'\nset ylabel 'cost J (normalised)'\n"
     << GnuplotOutput(0) << "set title "
     << GnuplotQuote("tuning: cost per evaluation and best so far (" + s.TerminationText() + ")")
     << " noenhanced\n"
     << "plot " << GnuplotQuote(csv)
     << " every ::1 using 1:2 with points pt 7 ps 0.3 lc rgb '#999999' "
     << "title 'evaluation', '' every ::1 using 1:3 with lines lw 2 lc rgb '#0060ad' "
        "title 'best so far'\n";
  RunGnuplot(dir, gp.str(), {png});
  return {csv, png};
}

std::vector<std::string> PlotBeforeAfter(const std::filesystem::path& dir, const std::string& stem,
                                         const std::string& title,
                                         const std::vector<std::pair<std::string, Trace>>& shown) {
  if (shown.empty()) return {};
  std::vector<std::string> names;
  for (const auto& named : shown) names.push_back(named.first);
  const Trace& first = shown.front().second;
  const std::string csv = stem + "_before_after.csv";
  std::ostringstream data;
  data << "t";
  for (const std::string& n : names) data << ",e1_" << n << ",u_" << n << ",z2_" << n;
  data << "\n";
  int rows = first.rows();
  for (const auto& [name, t] : shown) rows = std::min(rows, t.rows());
  for (int k = 0; k < rows; ++k) {
    data << CsvNumber(first(k, first.Column("t")), "%.9g");
    for (const auto& [name, t] : shown) {
      for (const char* col : {"e1", "u", "z2"})
        data << "," << CsvNumber(t(k, t.Column(col)), "%.9g");
    }
    data << "\n";
  }
  WriteFileAtomic(dir / csv, data.str());
  const std::string png = stem + "_before_after.png";
  std::ostringstream gp;
  gp << "set datafile separator ','\n"
        "set terminal pngcairo size 900,800 enhanced font 'DejaVu Sans,10'\n"
        "set grid\nset key top right opaque box\n"
     << GnuplotOutput(0) << "set multiplot layout 3,1 title "
     << GnuplotQuote(title + " — before and after tuning") << " noenhanced\n";
  const char* ylabels[] = {"e_1", "u", "z_2"};
  const char* columns[] = {"e1", "u", "z2"};
  for (int panel = 0; panel < 3; ++panel) {
    if (panel == 2) gp << "set xlabel 'time [s]'\n";
    gp << "set ylabel '" << ylabels[panel] << "'\nplot ";
    // A signal a controller does not have (a baseline's z₂) is left out of its panel.
    bool any = false;
    for (size_t i = 0; i < names.size(); ++i) {
      const Trace& t = shown[i].second;
      const int c = t.Column(columns[panel]);
      bool finite = false;
      for (int k = 0; k < rows && !finite; ++k) finite = std::isfinite(t(k, c));
      if (!finite) continue;
      gp << (any ? ", " : "") << GnuplotQuote(csv) << " every ::1 using 1:" << 2 + 3 * i + panel
         << " with lines lw " << (i + 1 == names.size() ? 2 : 1) << " title "
         << GnuplotQuote(names[i]) << " noenhanced";
      any = true;
    }
    if (!any) gp << "0 title 'none of these controllers has this signal' lc rgb '#bbbbbb'";
    gp << "\n";
  }
  gp << "unset multiplot\n";
  RunGnuplot(dir, gp.str(), {png});
  return {csv, png};
}

std::vector<std::string> WritePareto(const std::filesystem::path& dir, const std::string& stem,
                                     const std::string& between,
                                     const std::vector<ParetoPoint>& points,
                                     const std::vector<TuneHistoryRow>& evaluated,
                                     const std::vector<NamedCost>& marked) {
  auto other = [&](const CostBreakdown& b) { return between == "noise" ? b.noise : b.effort; };
  // Non-dominated completed evaluations in (tracking, other), both normalised.
  std::vector<std::pair<double, double>> all;
  for (const TuneHistoryRow& r : evaluated) {
    if (r.cost.feasible && r.cost.diverged == 0 && std::isfinite(r.cost.tracking) &&
        std::isfinite(other(r.cost))) {
      all.emplace_back(r.cost.tracking, other(r.cost));
    }
  }
  std::sort(all.begin(), all.end());
  std::vector<std::pair<double, double>> front;
  double best_other = std::numeric_limits<double>::infinity();
  for (const auto& p : all) {
    if (p.second < best_other) {
      front.push_back(p);
      best_other = p.second;
    }
  }
  const std::string csv = stem + "_pareto.csv";
  std::ostringstream data;
  data << "kind,weight,tracking," << between << ",cost\n";
  for (const ParetoPoint& p : points) {
    data << "tuned," << p.weight << "," << p.cost.tracking << "," << other(p.cost) << ","
         << p.cost.total << "\n";
  }
  for (const auto& [t, o] : front) data << "front,," << t << "," << o << ",\n";
  for (const auto& [t, o] : all) data << "evaluated,," << t << "," << o << ",\n";
  for (const NamedCost& m : marked) {
    data << "marked:" << m.name << ",," << m.cost.tracking << "," << other(m.cost) << ","
         << m.cost.total << "\n";
  }
  WriteFileAtomic(dir / csv, data.str());
  const std::string png = stem + "_pareto.png";
  std::ostringstream gp;
  gp << "set datafile separator ','\n"
        "set terminal pngcairo size 900,650 enhanced font 'DejaVu Sans,10'\n"
        "set grid\nset logscale xy\nset key top right opaque box\n"
     << "set xlabel 'tracking (normalised by the start)'\n"
     << "set ylabel '" << between << " (normalised by the start)'\n"
     << GnuplotOutput(0) << "set title 'Pareto front: tracking against " << between << "'\n"
     << "plot " << GnuplotQuote(csv)
     << " using (strcol(1) eq 'evaluated' ? $3 : 1/0):4 with points pt 7 "
        "ps 0.3 lc rgb '#bbbbbb' title 'evaluated', '' using (strcol(1) eq 'front' ? $3 : 1/0):4 "
        "with linespoints lw 2 pt 7 ps 0.6 lc rgb '#0060ad' title 'non-dominated', '' using "
        "(strcol(1) eq 'tuned' ? $3 : 1/0):4 with points pt 9 ps 2 lc rgb '#dd181f' title "
        "'tuned per weight'";
  for (size_t i = 0; i < marked.size(); ++i) {
    gp << ", '' using (strcol(1) eq " << GnuplotQuote("marked:" + marked[i].name)
       << " ? $3 : 1/0):4 with points pt " << 5 + 2 * static_cast<int>(i) << " ps 2.5 title "
       << GnuplotQuote(marked[i].name) << " noenhanced";
  }
  gp << "\n";
  RunGnuplot(dir, gp.str(), {png});
  return {csv, png};
}

}  // namespace bstune

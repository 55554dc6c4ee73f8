// The bench's figures (data given; nothing is simulated here).
#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>

#include "bstune/format.h"
#include "bstune/io/atomic_file.h"
#include "bstune/io/bench_io.h"
#include "bstune/io/plot.h"

namespace bstune {

std::vector<std::string> PlotBench(const std::filesystem::path& dir, const BenchJob& job,
                                   const BenchResult& result,
                                   const std::vector<std::pair<std::string, Trace>>& nominal) {
  std::vector<std::string> files;
  // e₁ and F_bs of every controller on the nominal scenario (Fig. 8 style).
  if (!nominal.empty()) {
    std::ostringstream csv;
    csv << "t";
    for (const auto& [name, tr] : nominal) csv << ",e1_" << name << ",u_" << name;
    csv << "\n";
    int rows = nominal.front().second.rows();
    for (const auto& [name, tr] : nominal) rows = std::min(rows, tr.rows());
    const int step = std::max(1, rows / 4000);
    for (int k = 0; k < rows; k += step) {
      csv << CsvNumber(nominal.front().second(k, 0));
      for (const auto& [name, tr] : nominal) {
        csv << "," << CsvNumber(tr(k, tr.Column("e1"))) << "," << CsvNumber(tr(k, tr.Column("u")));
      }
      csv << "\n";
    }
    WriteFileAtomic(dir / "nominal.csv", csv.str());
    files.push_back("nominal.csv");
    std::ostringstream gp;
    gp << "set datafile separator ','\nset terminal pngcairo size 1000,750 enhanced font "
          "'DejaVu Sans,10'\nset grid\nset key outside right top\n"
       << GnuplotOutput(0) << "set multiplot layout 2,1 title "
       << GnuplotQuote(job.name + " — every controller on the nominal scenario") << " noenhanced\n"
       << "set ylabel 'e_1 [m]'\nplot ";
    for (size_t i = 0; i < nominal.size(); ++i) {
      gp << (i ? ", " : "") << "'nominal.csv' every ::1 using 1:" << 2 + 2 * i
         << " with lines lw 2 dt " << 1 + i / 8 << " title " << GnuplotQuote(nominal[i].first)
         << " noenhanced";
    }
    gp << "\nset xlabel 'time [s]'\nset ylabel 'F_{bs} [N]'\nplot ";
    for (size_t i = 0; i < nominal.size(); ++i) {
      gp << (i ? ", " : "") << "'nominal.csv' every ::1 using 1:" << 3 + 2 * i
         << " with lines lw 1 dt " << 1 + i / 8 << " title " << GnuplotQuote(nominal[i].first)
         << " noenhanced";
    }
    gp << "\nunset multiplot\n";
    RunGnuplot(dir, gp.str(), {"nominal.png"});
    files.push_back("nominal.png");
  }
  // The distribution of the headline metrics per controller across the sweep: min, quartiles,
  // median and max.
  const std::vector<std::string> headline = {"e1_max", "F_rms", "noise_amplification",
                                             "speed_lost"};
  std::ostringstream csv;
  csv << "controller_index,controller,metric,min,q1,median,q3,max\n";
  std::map<std::string, int> rows_of_metric;    // panels only for metrics with data
  std::map<std::string, bool> positive_metric;  // log scale only when every value is > 0
  for (size_t ci = 0; ci < result.controllers.size(); ++ci) {
    for (const BenchMetric& m : BenchMetrics()) {
      if (std::find(headline.begin(), headline.end(), m.name) == headline.end()) continue;
      std::vector<double> v;
      for (const BenchRow& r : result.rows) {
        if (r.controller == result.controllers[ci] && std::isfinite(m.get(r))) {
          v.push_back(m.get(r));
        }
      }
      if (v.empty()) continue;
      std::sort(v.begin(), v.end());
      ++rows_of_metric[m.name];
      if (!positive_metric.count(m.name)) positive_metric[m.name] = true;
      if (!(v.front() > 0.0)) positive_metric[m.name] = false;
      auto q = [&](double p) { return v[static_cast<size_t>(std::lround(p * (v.size() - 1)))]; };
      csv << ci << "," << result.controllers[ci] << "," << m.name << "," << CsvNumber(v.front())
          << "," << CsvNumber(q(0.25)) << "," << CsvNumber(q(0.5)) << "," << CsvNumber(q(0.75))
          << "," << CsvNumber(v.back()) << "\n";
    }
  }
  WriteFileAtomic(dir / "distribution.csv", csv.str());
  files.push_back("distribution.csv");
  std::ostringstream gp;
  gp << "set datafile separator ','\nset terminal pngcairo size 1000,900 enhanced font "
        "'DejaVu Sans,10'\nset grid y\n"
     << GnuplotOutput(0)
     << "set boxwidth 0.5\n"
        "set style fill solid 0.3\nunset key\nset xtics rotate by -30 noenhanced (";
  for (size_t ci = 0; ci < result.controllers.size(); ++ci) {
    gp << (ci ? ", " : "") << GnuplotQuote(result.controllers[ci]) << " " << ci;
  }
  gp << ")\nset xrange [-0.5:" << result.controllers.size() - 0.5 << "]\n"
     << "set multiplot layout 2,2 title "
     << GnuplotQuote(job.name + " — spread over the sweep (min, quartiles, median, max)")
     << " noenhanced\n";
  for (const std::string& m : headline) {
    if (!rows_of_metric.count(m)) {
      gp << "set title '" << m << ": no data' noenhanced\nunset logscale y\nplot 0 notitle\n";
      continue;
    }
    const bool log = (m == "noise_amplification" || m == "e1_max") && positive_metric[m];
    gp << (log ? "set logscale y\n" : "unset logscale y\n") << "set title '" << m
       << "' noenhanced\n"
       << "plot 'distribution.csv' every ::1 using (strcol(3) eq '" << m
       << "' ? $1 : 1/0):5:4:8:7 with candlesticks whiskerbars lw 2, '' every ::1 using "
          "(strcol(3) eq '"
       << m << "' ? $1 : 1/0):6:6:6:6 with candlesticks lw 3\n";
  }
  gp << "unset multiplot\n";
  RunGnuplot(dir, gp.str(), {"distribution.png"});
  files.push_back("distribution.png");
  return files;
}

}  // namespace bstune

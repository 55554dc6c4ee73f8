// What bstune writes never follows a link planted beside it (issue 39): the figures gnuplot
// draws go into temporaries bstune opened itself, and no script or temporary is left behind.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "bstune/io/atomic_file.h"
#include "bstune/io/plot.h"
#include "test_support.h"

namespace bstune {
namespace {

using namespace bstune::testing;
namespace fs = std::filesystem;

std::string Cli() { return BSTUNE_CLI; }

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// The names a figure's writer used or could be expected to use beside it: the old NAME.tmp that
// gnuplot wrote by name, the script, and a spread of the atomic writer's NAME.tmp.PID.N.
std::vector<std::string> PlantedNames(const std::vector<std::string>& figures) {
  std::vector<std::string> names = {".plot.gp"};
  for (const std::string& f : figures) {
    names.push_back(f + ".tmp");
    for (int n = 0; n < 4; ++n)
      names.push_back(f + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(n));
  }
  return names;
}

// Plants a link to `victim` at every name, runs `run`, and checks that the victim is untouched,
// every link still stands (nothing renamed a link into place), the figures are PNG files, and no
// file other than the links and the expected outputs is left in the directory.
template <class Run>
void ExpectNoWriteThroughPlantedLinks(const fs::path& dir, const std::vector<std::string>& figures,
                                      Run&& run) {
  const fs::path victim = dir.parent_path() / (dir.filename().string() + "_victim.txt");
  std::ofstream(victim) << "precious\n";
  fs::create_directories(dir);
  const std::vector<std::string> names = PlantedNames(figures);
  for (const std::string& name : names) fs::create_symlink(victim, dir / name);
  run();
  EXPECT_EQ(Slurp(victim), "precious\n");
  for (const std::string& name : names) {
    EXPECT_TRUE(fs::is_symlink(dir / name)) << name;
    EXPECT_EQ(fs::read_symlink(dir / name), victim) << name;
  }
  for (const std::string& f : figures) {
    SCOPED_TRACE(f);
    EXPECT_TRUE(fs::is_regular_file(fs::symlink_status(dir / f)));
    EXPECT_EQ(Slurp(dir / f).substr(0, 4), "\x89PNG");
  }
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (fs::is_symlink(entry.symlink_status())) continue;
    EXPECT_EQ(name.find(".tmp"), std::string::npos) << name;
    EXPECT_NE(name, ".plot.gp");
  }
}

TEST(Integrity, GnuplotNeverWritesThroughALinkPlantedAtATemporaryName) {
  const fs::path dir = TempDir("plot_links") / "out";
  const std::vector<std::string> figures = {"a.png", "b.png"};
  ExpectNoWriteThroughPlantedLinks(dir, figures, [&] {
    std::string script = "set terminal pngcairo size 200,120\n";
    for (size_t i = 0; i < figures.size(); ++i) {
      script += GnuplotOutput(i) + "plot sin(x) title " + GnuplotQuote(figures[i]) + "\n";
    }
    script += "unset output\n";
    RunGnuplot(dir, script, figures);
  });
}

TEST(Integrity, AFailedPlotLeavesNoTemporaryAndNoFigure) {
  const fs::path dir = TempDir("plot_fail");
  EXPECT_THROW(
      RunGnuplot(dir, "set terminal pngcairo\n" + GnuplotOutput(0) + "plot nonsense(\n", {"f.png"}),
      std::runtime_error);
  EXPECT_FALSE(fs::exists(dir / "f.png"));
  EXPECT_TRUE(fs::is_empty(dir));
}

// The same through the command line: simulate's five figures and identify's fit plot.
TEST(Integrity, SimulateAndIdentifyPlotsNeverFollowAPlantedLink) {
  const fs::path root = TempDir("cli_plot_links");
  std::string log;
  const std::vector<std::string> figures = {"fig1_disturbances.png", "fig2_s1_s2.png",
                                            "fig3_tracking.png", "fig4_states.png",
                                            "fig5_input.png"};
  ExpectNoWriteThroughPlantedLinks(root / "sim", figures, [&] {
    ASSERT_EQ(RunCommand(Cli() + " simulate " + Source("tuning/paper_example.json") + " -q --out " +
                             (root / "sim").string(),
                         &log),
              0)
        << log;
  });
  ExpectNoWriteThroughPlantedLinks(root / "id", {"m_ident_80kph.png"}, [&] {
    ASSERT_EQ(RunCommand(
                  Cli() + " identify " + Source("data/ident_80kph.csv") +
                      " --mode grey-box --vehicle " + Source("tuning/vehicles/c_class_sedan.json") +
                      " --input-noise-replicates 0 -q --out " + (root / "id/m.json").string(),
                  &log),
              0)
        << log;
  });
}

// A signal named like another trace column (it would give trace.csv two columns of one name) is
// refused before the run, and nothing is written.
TEST(Integrity, ASignalNamedLikeATraceColumnIsRefusedBeforeTheRun) {
  const fs::path dir = TempDir("signal_name");
  std::string text = Slurp(Source("tuning/lane_keeping_model_80kph.json"));
  const std::string model = "\"../data/c_class_sedan_model.json\"";
  for (size_t at; (at = text.find(model)) != std::string::npos;) {
    text.replace(at, model.size(), "\"" + Source("data/c_class_sedan_model.json") + "\"");
  }
  for (const char* clash : {"e1", "t", "x1", "u_applied"}) {
    SCOPED_TRACE(clash);
    std::string named = text;
    named.replace(named.find("\"delta\""), 7, std::string("\"") + clash + "\"");
    const fs::path scenario = dir / (std::string(clash) + ".json");
    std::ofstream(scenario) << named;
    std::string log;
    EXPECT_EQ(RunCommand(Cli() + " simulate " + scenario.string() + " -q --no-plots --out " +
                             (dir / clash).string(),
                         &log),
              2)
        << log;
    EXPECT_NE(
        log.find("w[0].name: \"" + std::string(clash) + "\" is already a column of trace.csv"),
        std::string::npos)
        << log;
    EXPECT_FALSE(fs::exists(dir / clash / "trace.csv"));
    EXPECT_FALSE(fs::exists(dir / clash / "summary.json"));
  }
}

// `bench --gains` names a controller of the job, once, and a file that exists: a typo was a run
// with the job's own gains and exit 0.
TEST(Integrity, BenchGainsMustNameAControllerOfTheJobAndAFile) {
  const fs::path dir = TempDir("bench_gains");
  const fs::path gains = dir / "g.json";
  std::ofstream(gains) << "{}";
  const std::string bench = Cli() + " bench " + Source("tuning/bench_lane_keeping.json") +
                            " -q --out " + (dir / "out").string() + " --gains ";
  std::string log;
  EXPECT_EQ(RunCommand(bench + "proposed_sigma_4_2.88=" + gains.string(), &log), 2) << log;
  EXPECT_NE(log.find("'proposed_sigma_4_2.88' is not a controller of the job (no_dbc, lqr"),
            std::string::npos)
      << log;
  EXPECT_EQ(RunCommand(bench + "lqr_tuned=" + (dir / "missing.json").string(), &log), 2) << log;
  EXPECT_NE(log.find("missing.json: --gains lqr_tuned="), std::string::npos) << log;
  EXPECT_NE(log.find("no such file"), std::string::npos) << log;
  EXPECT_EQ(
      RunCommand(bench + "lqr_tuned=" + gains.string() + " --gains lqr_tuned=" + gains.string(),
                 &log),
      2)
      << log;
  EXPECT_NE(log.find("the gains of 'lqr_tuned' are already given"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(dir / "out" / "metrics.csv"));
}

}  // namespace
}  // namespace bstune

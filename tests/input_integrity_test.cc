// No contradictory or unreadable input taken silently (issue 39, items 3, 5 and 6): a key written
// twice in a JSON config, a file column mapped to two schema columns, an input's intersample
// declared twice, a name that would break a CSV file, a FIFO with no writer or a device given as
// an input. Each is an error naming the places, before any work.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>

#include "bstune/format.h"
#include "bstune/identify/identify.h"
#include "bstune/io/atomic_file.h"
#include "bstune/io/bench_io.h"
#include "bstune/io/log_io.h"
#include "bstune/io/scenario_io.h"
#include "identify/log_checks.h"
#include "io/json_config.h"
#include "test_support.h"

namespace bstune {
namespace {

using namespace bstune::testing;
namespace fs = std::filesystem;

// The message of the ConfigError `f` throws ("" if it throws none).
template <class F>
std::string ErrorOf(F&& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

bool Has(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

constexpr const char* kLogHeader = "t,vx,delta,psi_dot_des,F_bs,e1,e2,e3,e4\n";
constexpr const char* kLogRows =
    "0,20,0.01,0,0,0,0,0,0\n0.01,20,0.02,0,10,0,0,0,0\n0.02,20,0.03,0,20,0,0,0,0\n";

TEST(DuplicateKeys, AreRefusedInAnyObjectNamingBothPlaces) {
  const std::string e =
      ErrorOf([] { io::ParseJson("{\"a\": 1,\n \"b\": {\"c\": 2,\n \"c\": 3}}", "x.json"); });
  EXPECT_TRUE(Has(e, "x.json:3:2")) << e;
  EXPECT_TRUE(Has(e, "b.c")) << e;
  EXPECT_TRUE(Has(e, "duplicate key \"c\" (first at x.json:2:8)")) << e;
  // The same key in two objects, or as a value, is no duplicate.
  EXPECT_NO_THROW(io::ParseJson(
      "{\"a\": {\"k\": 1}, \"b\": {\"k\": \"k\"}, \"k\": [\"k\", {\"k\": 0}]}", "y.json"));
  // Through a reader: a scenario whose gain is written twice (the later would have won).
  std::string scenario = ReadFile(Source("tuning/paper_example.json"));
  const size_t at = scenario.find("\"k_s1\": 1000");
  ASSERT_NE(at, std::string::npos);
  scenario.insert(at, "\"k_s1\": 5, ");
  const std::string s = ErrorOf([&] { ParseScenario(scenario, "paper.json"); });
  EXPECT_TRUE(Has(s, "controller.gains.k_s1")) << s;
  EXPECT_TRUE(Has(s, "duplicate key \"k_s1\"")) << s;
}

TEST(DuplicateKeys, AreRefusedInALogMap) {
  const fs::path map = TempDir("dup_logmap") / "LOGMAP.json";
  std::ofstream(map) << "{\"delta\": \"steer:deg\",\n \"delta\": \"swa:deg\"}\n";
  const std::string e = ErrorOf([&] { LoadLogColumnMap(map.string()); });
  EXPECT_TRUE(Has(e, "duplicate key \"delta\"")) << e;
  EXPECT_TRUE(Has(e, ":2:2")) << e;
}

TEST(ColumnMap, OneFileColumnCannotFillTwoSchemaColumns) {
  const std::string e =
      ErrorOf([] { ParseLogColumnMap("delta=steer_deg:deg, F_bs=steer_deg:kN", "--columns"); });
  EXPECT_TRUE(Has(e, "entry 2 'F_bs=steer_deg:kN'")) << e;
  EXPECT_TRUE(Has(e, "'steer_deg' is already mapped to delta")) << e;
  const fs::path map = TempDir("two_logmap") / "LOGMAP.json";
  std::ofstream(map) << "{\"delta\": \"steer:deg\", \"F_bs\": {\"column\": \"steer\"}}\n";
  EXPECT_TRUE(
      Has(ErrorOf([&] { LoadLogColumnMap(map.string()); }), "'steer' is already mapped to"));
  // A mapped column that another required column reads by its own name: `delta=F_bs`.
  const LogColumnMap onto = ParseLogColumnMap("delta=F_bs", "--columns");
  const std::string l =
      ErrorOf([&] { ParseVehicleLog(std::string(kLogHeader) + kLogRows, "log.csv", onto); });
  EXPECT_TRUE(Has(l, "log.csv:1")) << l;
  EXPECT_TRUE(Has(l, "column 'F_bs' would fill both delta and F_bs")) << l;
  // Filling an optional column of the same file column stays allowed (e1 from e1_true).
  const LogColumnMap truth = ParseLogColumnMap("e1=e1_true", "--columns");
  const VehicleLog log = ParseVehicleLog(
      "t,vx,delta,psi_dot_des,F_bs,e1_true,e2,e3,e4\n0,20,0,0,0,0.5,0,0,0\n0.01,20,0,0,0,0.6,0,0,"
      "0\n",
      "log.csv", truth);
  ASSERT_EQ(log.e[0].size(), 2u);
  EXPECT_EQ(log.e[0][1], 0.6);
  EXPECT_EQ(log.optional.at("e1_true")[1], 0.6);
}

TEST(Intersample, AnInputDeclaredTwiceIsAnError) {
  IntersampleDeclaration d;
  EXPECT_TRUE(Has(ParseIntersampleDeclaration("delta=zoh, delta=foh", false, &d),
                  "'delta=foh': delta's intersample is declared twice (was zoh)"));
  // Across two --intersample options (the declaration is merged, never overridden).
  IntersampleDeclaration cli;
  EXPECT_EQ(ParseIntersampleDeclaration("delta=zoh", true, &cli), "");
  EXPECT_EQ(ParseIntersampleDeclaration("F_bs=foh", true, &cli), "");
  EXPECT_TRUE(Has(ParseIntersampleDeclaration("delta=cubic", true, &cli), "declared twice"));
  // Across two lines of one log: both named.
  const std::string text = std::string("# intersample: delta=zoh\n# intersample: F_bs=zoh\n") +
                           "# intersample: delta=foh\n" + kLogHeader + kLogRows;
  const std::string e = ErrorOf([&] { ParseVehicleLog(text, "log.csv"); });
  EXPECT_TRUE(Has(e, "log.csv:3")) << e;
  EXPECT_TRUE(Has(e, "(first declared at line 1)")) << e;
  // Two lines that declare different inputs are one declaration.
  const VehicleLog ok = ParseVehicleLog(
      std::string("# intersample: delta=zoh\n# intersample: F_bs=foh\n") + kLogHeader + kLogRows,
      "log.csv");
  EXPECT_EQ(ok.intersample[0], Intersample::kZoh);
  EXPECT_EQ(ok.intersample[2], Intersample::kFoh);
}

TEST(Names, ThatWouldBreakACsvFileAreRefusedWhenRead) {
  EXPECT_EQ(io::NameProblem("steering_wheel"), "");
  EXPECT_TRUE(Has(io::NameProblem("a,b"), "comma"));
  EXPECT_TRUE(Has(io::NameProblem("a\nb"), "control character"));
  EXPECT_TRUE(Has(io::NameProblem("a\"b"), "quote"));
  EXPECT_TRUE(Has(io::NameProblem(std::string(257, 'x')), "257 bytes"));
  EXPECT_EQ(io::NameProblem(std::string(256, 'x')), "");
  EXPECT_TRUE(Has(io::NameProblem(""), "empty"));
  // A signal's name in a scenario.
  std::string scenario = ReadFile(Source("tuning/lane_keeping_80kph.json"));
  const size_t at = scenario.find("\"steering_wheel\"");
  ASSERT_NE(at, std::string::npos);
  scenario.replace(at, 16, "\"steering,wheel\"");
  const std::string s = ErrorOf([&] { ParseScenario(scenario, Source("tuning/x.json")); });
  EXPECT_TRUE(Has(s, "w[0].name")) << s;
  EXPECT_TRUE(Has(s, "comma")) << s;
  // A bench controller's name, and an axis named like a column of metrics.csv.
  const std::string job = R"({"scenario": "paper_example.json",
    "controllers": [{"name": "a\nb"}]})";
  EXPECT_TRUE(
      Has(ErrorOf([&] { ParseBenchJob(job, Source("tuning/b.json")); }), "controllers[0].name"));
  const std::string axis = R"({"scenario": "paper_example.json", "controllers": [{"name": "p"}],
    "sweep": {"axes": [{"name": "status", "set": "timing.duration_s", "values": [1, 2]}]}})";
  const std::string a = ErrorOf([&] { ParseBenchJob(axis, Source("tuning/b.json")); });
  EXPECT_TRUE(Has(a, "sweep.axes[0].name")) << a;
  EXPECT_TRUE(Has(a, "already a column of metrics.csv")) << a;
}

TEST(Names, CsvCellsAreQuotedAsRfc4180Says) {
  EXPECT_EQ(CsvText("plain"), "plain");
  EXPECT_EQ(CsvText("plain", /*quote=*/true), "\"plain\"");
  EXPECT_EQ(CsvText("a,b"), "\"a,b\"");
  EXPECT_EQ(CsvText("say \"hi\""), "\"say \"\"hi\"\"\"");
  EXPECT_EQ(CsvText("two\nlines"), "\"two\nlines\"");
}

TEST(Inputs, AFifoWithNoWriterOrADeviceIsRefusedWithoutBlocking) {
  const fs::path fifo = TempDir("fifo_input") / "log.csv";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  // (Blocking here would hang the test: ReadFile opens without blocking.)
  try {
    ReadVehicleLog(fifo.string());
    ADD_FAILURE() << "a FIFO with no writer was read";
  } catch (const ConfigError& e) {
    EXPECT_TRUE(Has(e.what(), "no writer")) << e.what();
    EXPECT_TRUE(Has(e.what(), fifo.string())) << e.what();
  }
  const std::string map = ErrorOf([&] { LoadLogColumnMap(fifo.string()); });
  EXPECT_TRUE(Has(map, "no writer")) << map;
  const std::string dev = ErrorOf([] { LoadScenario("/dev/zero"); });
  EXPECT_TRUE(Has(dev, "/dev/zero: is a character device")) << dev;
  // A regular file still reads whole.
  const fs::path file = fifo.parent_path() / "x.txt";
  std::ofstream(file) << "abc";
  EXPECT_EQ(ReadFile(file), "abc");
  EXPECT_THROW(ReadFile(fifo.parent_path()), std::runtime_error);  // a directory
}

TEST(SmallOnes, ACrOnlyFileIsNamedSoAndALongCellIsNotEchoedWhole) {
  std::string cr = std::string(kLogHeader) + kLogRows;
  for (char& c : cr) {
    if (c == '\n') c = '\r';
  }
  const std::string e = ErrorOf([&] { ParseVehicleLog(cr, "mac.csv"); });
  EXPECT_TRUE(Has(e, "mac.csv:1")) << e;
  EXPECT_TRUE(Has(e, "lines that end in CR alone")) << e;
  EXPECT_FALSE(Has(e, "longer than")) << e;
  // CRLF stays read.
  std::string crlf;
  for (char c : std::string(kLogHeader) + kLogRows)
    crlf += c == '\n' ? std::string("\r\n") : std::string(1, c);
  EXPECT_EQ(ParseVehicleLog(crlf, "dos.csv").t.size(), 3u);
  // A 60 kB cell: the error shows its first 64 bytes and its size.
  const std::string cell(60000, 'x');
  const std::string l = ErrorOf([&] {
    ParseVehicleLog(std::string(kLogHeader) + "0,20," + cell + ",0,0,0,0,0,0\n", "big.csv");
  });
  EXPECT_TRUE(Has(l, "not a number: '" + std::string(64, 'x') + "… (60000 bytes)'"))
      << l.substr(0, 300);
  EXPECT_LT(l.size(), 400u);
}

// A free-mode fit of a log whose steering angle counts to the right (delta negated): b_d2 and
// b_d4 both come out below 0, which is said.
TEST(SmallOnes, AFlippedSteeringSignIsWarnedAbout) {
  VehicleLog log = TruthVehicleLog("ident_80kph", 3, /*noise=*/false);
  IdentifyOptions o;
  o.input_noise_replicates = 0;
  const Identification right = RunIdentification({log}, {}, o);
  auto flipped_warning = [](const Identification& id) {
    for (const std::string& w : id.summary.warnings) {
      if (Has(w, "the steering's sign looks flipped")) return true;
    }
    return false;
  };
  EXPECT_GT(right.coefficients.b_d2, 0.0);
  EXPECT_FALSE(flipped_warning(right));
  for (double& d : log.delta) d = -d;
  const Identification flipped = RunIdentification({log}, {}, o);
  EXPECT_LT(flipped.coefficients.b_d2, 0.0);
  EXPECT_LT(flipped.coefficients.b_d4, 0.0);
  EXPECT_TRUE(flipped_warning(flipped));
}

// One drive given twice, not as an exact copy (issue 39, item 4): rounded to 6 digits, one cell
// off by 1e-12, or cropped by a few samples, it is found; two drives of one maneuver with their
// own noise are two. Then, through Identify: the copy is warned about and left out, so the stated
// std is one drive's.
TEST(NearDuplicates, OneDriveGivenTwiceIsFoundAndCountedOnce) {
  const VehicleLog one = TruthVehicleLog("ident_80kph", 1);
  auto round6 = [](double v) { return std::stod(FormatNumber(v, "%.6g")); };
  VehicleLog rounded = one, nudged = one, cropped = one.Rows(5, one.size());
  rounded.path = "rounded.csv";
  nudged.path = "nudged.csv";
  cropped.path = "cropped.csv";
  for (auto* v : {&rounded.t, &rounded.vx, &rounded.delta, &rounded.psi_dot_des, &rounded.F_bs,
                  &rounded.e[0], &rounded.e[1], &rounded.e[2], &rounded.e[3]}) {
    for (double& x : *v) x = round6(x);
  }
  nudged.e[0][100] += 1e-12;
  for (const VehicleLog* copy : {&rounded, &nudged, &cropped}) {
    std::vector<std::string> warnings;
    EXPECT_EQ(identify_internal::NearDuplicateLogs({one, *copy}, {}, &warnings),
              std::vector<size_t>{1})
        << copy->path;
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_TRUE(Has(warnings[0], copy->path + " holds the drive of ")) << warnings[0];
  }
  std::vector<std::string> warnings;
  identify_internal::NearDuplicateLogs({one}, {cropped}, &warnings);
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_TRUE(Has(warnings[0], "after a shift of 5 sample(s)): its fit is not a validation"))
      << warnings[0];
  // Two drives of the maneuver, each with its own sensor noise: independent.
  warnings.clear();
  EXPECT_TRUE(
      identify_internal::NearDuplicateLogs({one, TruthVehicleLog("ident_80kph", 2)}, {}, &warnings)
          .empty());
  EXPECT_TRUE(warnings.empty());
  // Through Identify: the std of the drive given twice is the single drive's, bit for bit.
  IdentifyOptions o;
  o.input_noise_replicates = 0;
  const Identification single = RunIdentification({one}, {}, o);
  const Identification both = RunIdentification({one, rounded}, {}, o);
  bool said = false;
  for (const std::string& w : both.summary.warnings) said = said || Has(w, "one drive given twice");
  EXPECT_TRUE(said);
  for (int i = 0; i < LateralCoefficients::kCount; ++i) {
    // (NaN: a coefficient these logs do not identify, in both.)
    EXPECT_TRUE(both.std[i] == single.std[i] ||
                (std::isnan(both.std[i]) && std::isnan(single.std[i])))
        << LateralCoefficients::kNames[i] << ": " << both.std[i] << " vs " << single.std[i];
  }
}

}  // namespace
}  // namespace bstune

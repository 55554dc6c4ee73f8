// Reading logs: every defect is an error naming the file, the line and the column.
#include "bstune/io/log_io.h"
#include "bstune/io/vehicle_io.h"

#include <gtest/gtest.h>

#include "bstune/common.h"
#include "bstune/io/trace_io.h"
#include "test_support.h"

namespace bstune {
namespace {

const char* kHeader = "t,vx,delta,psi_dot_des,F_bs,e1,e2,e3,e4,yaw_rate,extra_text";

std::string ErrorOf(const std::string& text) {
  try {
    ParseVehicleLog(text, "run.csv");
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "no error";
}

TEST(Log, ReadsRequiredAndOptionalColumns) {
  const std::string text = std::string("# vehicle: sedan\n") + kHeader +
                           "\n0,22,0.01,0,0,0.1,0.2,0.3,0.4,0.5,1\n"
                           "0.01,22.1,0.02,0,10,0.11,0.21,0.31,0.41,0.51,2\n";
  const VehicleLog log = ParseVehicleLog(text, "run.csv");
  ASSERT_EQ(log.size(), 2u);
  EXPECT_EQ(log.comments[0], " vehicle: sedan");
  EXPECT_EQ(log.e[3][1], 0.41);
  EXPECT_EQ(log.F_bs[1], 10.0);
  EXPECT_EQ(log.optional.at("yaw_rate")[0], 0.5);
  EXPECT_NEAR(log.MeanSpeed(), 22.05, 1e-12);
}

// What other tools write: a byte-order mark, quoted header names, CRLF line ends, blanks around
// the fields and the columns in another order.
TEST(Log, ReadsSpreadsheetStyleCsv) {
  const std::string text =
      "\xEF\xBB\xBF\"e4\",\"e3\",\"e2\",\"e1\",\"F_bs\",\"psi_dot_des\",\"delta\",\"vx\",\"t\"\r\n"
      "0.4, 0.3, 0.2, 0.1, 0, 0, 0.01, 22, 0\r\n"
      "0.41, 0.31, 0.21, 0.11, 10, 0, 0.02, 22.1, 0.01\r\n";
  const VehicleLog log = ParseVehicleLog(text, "export.csv");
  ASSERT_EQ(log.size(), 2u);
  EXPECT_EQ(log.t[1], 0.01);
  EXPECT_EQ(log.e[0][0], 0.1);
  EXPECT_EQ(log.e[3][1], 0.41);
  EXPECT_EQ(log.F_bs[1], 10.0);
  EXPECT_EQ(log.vx[1], 22.1);
}

TEST(Log, DefectsNameFileLineAndColumn) {
  const std::string ok_row = "0,22,0,0,0,0,0,0,0,0,x\n";
  struct Case {
    std::string text;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {"", "run.csv: empty file"},
      {"# only a comment\n", "run.csv: no header row"},
      {std::string(kHeader) + "\n", "run.csv: no data rows"},
      {"t,vx,delta,psi_dot_des,e1,e2,e3,e4\n0,1,0,0,0,0,0,0\n",
       "run.csv:1: missing required column 'F_bs'"},
      {std::string(kHeader) + "\n" + ok_row + "0.01,22,0,0,0,abc,0,0,0,0,x\n",
       "run.csv:3: column 'e1' (field 6): not a number: 'abc'"},
      {std::string(kHeader) + "\n" + ok_row + "0.01,22,0,0,0,0,nan,0,0,0,x\n",
       "run.csv:3: column 'e2' (field 7): NaN"},
      {std::string(kHeader) + "\n" + ok_row + "0.01,22,0,0,0,0,0,inf,0,0,x\n",
       "run.csv:3: column 'e3' (field 8): not finite"},
      {std::string(kHeader) + "\n" + "0.02,22,0,0,0,0,0,0,0,0,x\n" + ok_row,
       "run.csv:3: column 't': time does not increase"},
      {std::string(kHeader) + "\n" + "0,22,0,0,0,0,0,0,0,0,x\n" + "0,22,0,0,0,0,0,0,0,0,x\n",
       "run.csv:3: column 't': time does not increase"},
      {std::string(kHeader) + "\n" + ok_row + "0.01,22,0,0,0,0,0,0,0\n",
       "run.csv:3: 9 fields, but the header has 11"},
      {std::string(kHeader) + "\n" + "0,22,0,0,,0,0,0,0,0,x\n",
       "run.csv:2: column 'F_bs' (field 5): empty"},
      {"t,t,vx,delta,psi_dot_des,F_bs,e1,e2,e3,e4\n", "run.csv:1: column 't' appears twice"},
  };
  for (const Case& c : cases) {
    const std::string error = ErrorOf(c.text);
    EXPECT_EQ(error.rfind(c.expected, 0), 0u) << "expected: " << c.expected << "\n got: " << error;
  }
  // An unknown column is ignored, whatever it holds.
  EXPECT_EQ(ErrorOf(std::string(kHeader) + "\n" + ok_row), "no error");
}

TEST(Log, ReadsWhatBstuneLogWrites) {
  const Maneuver m = LoadManeuver(testing::Source("tuning/maneuvers/paper_lane_change_80kph.json"));
  const Simulator sim(m.scenario);
  auto ws = sim.MakeWorkspace();
  sim.Run(&ws, {});
  const VehicleLog log = ParseVehicleLog(ManeuverLogCsv(m, ws.trace), "paper.csv");
  EXPECT_NEAR(static_cast<double>(log.size()), 1496, 2);
  EXPECT_NEAR(log.MeanSpeed(), 80 / 3.6, 0.05);
  EXPECT_TRUE(log.optional.count("e1_true"));
  EXPECT_TRUE(log.optional.count("c0"));
}

TEST(Log, MissingFileIsNamed) {
  try {
    ReadVehicleLog("/nonexistent/run.csv");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/run.csv"), std::string::npos);
  }
}

}  // namespace
}  // namespace bstune

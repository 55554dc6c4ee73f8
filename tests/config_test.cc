// Invalid configs give errors that name the file and the field.
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <csignal>
#include <stdexcept>
#include <thread>

#include "bstune/io/atomic_file.h"
#include "test_support.h"

namespace bstune {
namespace {

using namespace bstune::testing;
using nlohmann::json;

std::string ErrorOf(const std::string& text) {
  try {
    Simulator sim(ParseScenario(text, "bad.json"));
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "no error";
}

std::string ErrorOf(const json& j) { return ErrorOf(j.dump(2)); }

struct Case {
  const char* what;
  std::function<void(json&)> mutate;
  const char* expected;  // must appear in the message
};

TEST(ConfigErrors, NameTheFileAndTheField) {
  const std::vector<Case> cases = {
      {"negative k_s1", [](json& j) { j["controller"]["gains"]["k_s1"] = -1; },
       "bad.json: controller.gains.k_s1: must be finite and > 0"},
      {"sigma not Hurwitz",
       [](json& j) {
         j["controller"]["gains"]["sigma"] = {-1, 20};
       },
       "bad.json: controller.gains.sigma: the polynomial"},
      {"sigma wrong size", [](json& j) { j["controller"]["gains"]["sigma"] = {1}; },
       "controller.gains.sigma: needs r = 2"},
      {"eps1 zero", [](json& j) { j["controller"]["gains"]["eps1"] = 0; }, "controller.gains.eps1"},
      {"missing k_z1", [](json& j) { j["controller"]["gains"].erase("k_z1"); },
       "bad.json: controller.gains.k_z1: missing"},
      {"typo in a gain", [](json& j) { j["controller"]["gains"]["k_s2"] = 3; },
       "bad.json: controller.gains.k_s2: unknown field"},
      {"gain not a number", [](json& j) { j["controller"]["gains"]["k_z2"] = "ten"; },
       "controller.gains.k_z2: must be a number"},
      {"unknown s2d source", [](json& j) { j["controller"]["gains"]["s2d"]["source"] = "magic"; },
       "bad.json: controller.gains.s2d.source: unknown s2d source 'magic'"},
      {"levant L",
       [](json& j) {
         j["controller"]["gains"]["s2d"] = {{"source", "levant"}, {"L", -2}};
       },
       "controller.gains.s2d.L"},
      {"Assumption 2", [](json& j) { j["plant"]["a3"] = -20; }, "model.a: Assumption 2 fails"},
      {"a_n zero", [](json& j) { j["plant"]["a4"] = 0; },
       "bad.json: plant.a: a_n = a_4 must be nonzero"},
      {"unknown plant", [](json& j) { j["plant"]["type"] = "segway"; },
       "bad.json: plant.type: unknown plant type"},
      {"noise size",
       [](json& j) {
         j["sensors"] = {{"noise_std", {0.1, 0.1}}};
       },
       "sensors.noise_std: needs n = 4"},
      {"negative noise",
       [](json& j) {
         j["sensors"] = {{"noise_std", {0.1, -0.1, 0, 0}}};
       },
       "sensors.noise_std[1]"},
      {"mode", [](json& j) { j["timing"]["mode"] = "fast"; }, "bad.json: timing.mode: must be"},
      {"period", [](json& j) { j["timing"]["controller_period_s"] = -1e-3; },
       "timing.controller_period_s"},
      {"substeps", [](json& j) { j["timing"]["plant_substeps"] = 0; }, "timing.plant_substeps"},
      {"substeps word", [](json& j) { j["timing"]["plant_substeps"] = "fast"; },
       "bad.json: timing.plant_substeps: expected a number of sub-steps or \"auto\""},
      {"substeps tolerance without auto",
       [](json& j) { j["timing"]["plant_substeps_tolerance"] = 1e-4; },
       "bad.json: timing.plant_substeps_tolerance: only with \"plant_substeps\": \"auto\""},
      {"substeps tolerance",
       [](json& j) {
         j["timing"]["plant_substeps"] = "auto";
         j["timing"]["plant_substeps_tolerance"] = 2.0;
       },
       "timing.plant_substeps_tolerance: must be in (0, 1)"},
      {"initial state",
       [](json& j) {
         j["initial_state"] = {0, 0};
       },
       "bad.json: initial_state: needs n = 4"},
      {"disturbance state",
       [](json& j) {
         j["disturbances"]["d2"] = {{{"type", "cos"}, {"omega", 1}, {"of", "x9"}}};
       },
       "disturbances.d2: refers to x9"},
      {"disturbance arg",
       [](json& j) {
         j["disturbances"]["d1"] = {{{"type", "sin"}, {"omega", 1}, {"of", "y"}}};
       },
       "disturbances.d1[0].of"},
      {"reference of state",
       [](json& j) {
         j["reference"] = {{{"type", "sin"}, {"omega", 1}, {"of", "x1"}}};
       },
       "reference[0].of: must be \"t\""},
      {"term type",
       [](json& j) {
         j["reference"] = {{{"type", "square"}}};
       },
       "reference[0].type: unknown term type"},
      {"unknown top-level", [](json& j) { j["gains"] = json::object(); },
       "bad.json: gains: unknown field"},
      {"actuator limits",
       [](json& j) {
         j["actuator"] = {{"u_min", 5}, {"u_max", 1}};
       },
       "actuator"},
      {"continuous with noise",
       [](json& j) {
         j["timing"]["mode"] = "continuous";
         j["sensors"] = {{"noise_std", {0.1, 0, 0, 0}}};
       },
       "sensors.noise_std: not available in continuous mode"},
      {"continuous difference without tau",
       [](json& j) {
         j["timing"]["mode"] = "continuous";
         j["controller"]["gains"]["s2d"] = {{"source", "difference"}};
       },
       "controller.gains.s2d.tau"},
      {"missing controller", [](json& j) { j.erase("controller"); },
       "bad.json: controller: missing"},
      {"sensor period beyond the run",
       [](json& j) {
         j["sensors"] = {{"period_s", 1e9}};
       },
       "bad.json: sensors.period_s: must be in [0, timing.duration_s]"},
      {"metrics window inverted",
       [](json& j) {
         j["metrics"] = {{"window_start_s", 5}, {"window_end_s", 2}};
       },
       "bad.json: metrics.window_end_s: must be after window_start_s"},
      {"metrics window past the end",
       [](json& j) {
         j["metrics"] = {{"window_start_s", 50}};
       },
       "bad.json: metrics.window_start_s: must be in [0, timing.duration_s)"},
  };
  for (const Case& c : cases) {
    json j = ShippedJson("paper_example.json");
    c.mutate(j);
    const std::string error = ErrorOf(j);
    EXPECT_NE(error.find(c.expected), std::string::npos)
        << c.what << "\n  expected: " << c.expected << "\n  got:      " << error;
  }
}

TEST(ConfigErrors, SyntaxErrorNamesLineAndColumn) {
  const std::string text = "{\n  \"name\": \"x\",\n  \"plant\": {\"type\": \"paper_81\",,}\n}\n";
  const std::string error = ErrorOf(text);
  EXPECT_EQ(error.rfind("bad.json:3:", 0), 0u) << error;
  EXPECT_NE(error.find("invalid JSON"), std::string::npos) << error;
}

TEST(ConfigErrors, NumbersBeyondADoubleNameLineAndField) {
  json j = ShippedJson("paper_example.json");
  std::string text = j.dump(2);
  const std::string key = "\"k_s1\": ";
  const size_t at = text.find(key);
  ASSERT_NE(at, std::string::npos);
  const size_t end = text.find_first_of(",\n}", at + key.size());
  text.replace(at + key.size(), end - at - key.size(), "1e400");
  const size_t line = 1 + std::count(text.begin(), text.begin() + at, '\n');
  const std::string error = ErrorOf(text);
  EXPECT_EQ(error.rfind("bad.json:" + std::to_string(line) + ":", 0), 0u) << error;
  EXPECT_NE(error.find("controller.gains.k_s1: 1e400 is beyond the range of a double"),
            std::string::npos)
      << error;
  // As an integer of 400 digits, in an array.
  json k = ShippedJson("paper_example.json");
  k["initial_state"] = {0, 0, 12345, 0};
  std::string arr = k.dump();
  arr.replace(arr.find("12345"), 5, std::string(400, '9'));
  EXPECT_NE(ErrorOf(arr).find("initial_state[2]: 9999"), std::string::npos) << ErrorOf(arr);
}

TEST(ConfigErrors, NestingDepthIsBounded) {
  const std::string deep =
      "{\"name\": " + std::string(100000, '[') + std::string(100000, ']') + "}";
  const std::string error = ErrorOf(deep);
  EXPECT_NE(error.find("nested deeper than 64 levels"), std::string::npos) << error;
  EXPECT_EQ(error.rfind("bad.json:1:", 0), 0u) << error;
}

TEST(ConfigErrors, ADeviceIsRefusedAndAnEndlessPipeIsReadOnlyToItsLimit) {
  // /dev/zero is a character device: refused at once (issue 39: no input is a device).
  try {
    LoadScenario("/dev/zero");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("/dev/zero: is a character device"), std::string::npos)
        << e.what();
  }
  // A pipe that never ends (`<(yes)`): the read stops at the limit with a clear error.
  int fds[2];
  ASSERT_EQ(::pipe(fds), 0);
  std::signal(SIGPIPE, SIG_IGN);
  std::thread writer([w = fds[1]] {
    const std::string block(4096, 'x');
    while (::write(w, block.data(), block.size()) > 0) {
    }
    ::close(w);
  });
  const std::string path = "/proc/self/fd/" + std::to_string(fds[0]);
  try {
    ReadFile(path, size_t{1} << 20);
    ADD_FAILURE() << "an endless pipe was read";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("longer than the limit of 1 MiB"), std::string::npos)
        << e.what();
  }
  ::close(fds[0]);  // the writer's next write fails (EPIPE) and it ends
  writer.join();
}

TEST(ConfigErrors, MissingFileIsNamed) {
  try {
    LoadScenario("/nonexistent/scenario.json");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/scenario.json"), std::string::npos);
  }
}

TEST(Gains, RoundTripThroughJson) {
  Gains g = PaperExampleGains();
  g.s2d.kind = S2dSourceKind::kLevant;
  g.s2d.L = 1234.5;
  g.s2d.substeps = 7;
  const Gains back = ParseGains(GainsToJson(g), "gains.json");
  EXPECT_EQ(back.sigma, g.sigma);
  EXPECT_EQ(back.k_s1, g.k_s1);
  EXPECT_EQ(back.eps2, g.eps2);
  EXPECT_EQ(back.s2d.kind, S2dSourceKind::kLevant);
  EXPECT_EQ(back.s2d.L, 1234.5);
  EXPECT_EQ(back.s2d.substeps, 7);
  // Also accepted under "gains", as `bstune tune` writes it.
  const Gains nested = ParseGains("{\"gains\": " + GainsToJson(g) + ", \"seed\": 3}", "g.json");
  EXPECT_EQ(nested.k_z1, g.k_z1);
}

TEST(ShippedScenarios, AllLoadAndMatchThePaper) {
  for (const char* name : {"paper_example.json", "paper_example_difference.json",
                           "paper_example_levant.json", "paper_example_noise.json"}) {
    const Scenario sc = Shipped(name);
    EXPECT_EQ(sc.model->n(), 4) << name;
    EXPECT_EQ(sc.model->a(3), 20.0);
    EXPECT_EQ(sc.model->a(4), 4.0);
    EXPECT_EQ(sc.controller.gains.k_s1, 1000.0);
    EXPECT_EQ(sc.controller.gains.k_z1, 20.0);
    EXPECT_EQ(sc.controller.gains.k_z2, 10.0);
    EXPECT_EQ(sc.controller.gains.sigma, (std::vector<double>{100.0, 20.0}));
    EXPECT_EQ(sc.controller.gains.eps1, 0.1);
    EXPECT_EQ(sc.controller.gains.eps2, 0.05);
    EXPECT_EQ(sc.timing.controller_period_s, 1e-3);
    EXPECT_EQ(sc.timing.plant_substeps, 10);
    EXPECT_EQ(sc.timing.duration_s, 20.0);
    for (double x : sc.x0) EXPECT_EQ(x, 0.0);
  }
  EXPECT_EQ(Shipped("paper_example.json").controller.gains.s2d.kind, S2dSourceKind::kModel);
  EXPECT_EQ(Shipped("paper_example_difference.json").controller.gains.s2d.kind,
            S2dSourceKind::kDifference);
  EXPECT_EQ(Shipped("paper_example_levant.json").controller.gains.s2d.kind, S2dSourceKind::kLevant);
  EXPECT_TRUE(Shipped("paper_example_noise.json").HasNoise());
}

}  // namespace
}  // namespace bstune

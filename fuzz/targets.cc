// The parsers under libFuzzer: each target hands its input, as text, to one parser of the file
// formats (and, where cheap, the validation behind it). A ConfigError is the answer expected for
// bad input; anything else that escapes — another exception, a crash, a sanitizer report, a
// timeout, memory beyond libFuzzer's limit — is a finding.
#include "targets.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "bstune/common.h"
#include "bstune/io/bench_io.h"
#include "bstune/io/log_io.h"
#include "bstune/io/model_io.h"
#include "bstune/io/scenario_io.h"
#include "bstune/io/scenario_set_io.h"
#include "bstune/io/tune_io.h"
#include "bstune/io/vehicle_io.h"
#include "fmi/model_description.h"
#include "io/journal_csv.h"
#include "io/json_config.h"
#include "io/set_spec.h"
#include "io/signals_io.h"

namespace bstune::fuzz {

namespace {

// A file name in the shipped tuning/ directory, so that the relative paths of a job or a
// scenario (vehicles/…, paper_example.json) resolve as they do for the shipped files.
std::string InTuning(const char* name) {
  return std::string(BSTUNE_SOURCE_DIR) + "/tuning/" + name;
}

// A job whose scenario sets have more than a few cases, with every axis cut to its first two
// values (so single executions stay short: each case is a Simulator; the sets' own bound of
// 100 000 cases is tested in tune_test); the text itself when its sets are small.
constexpr size_t kMaxFuzzCases = 16;

// The cases of a set's axes (capped just above the bound).
size_t CasesOf(const nlohmann::json& axes) {
  size_t cases = 1;
  for (const nlohmann::json& axis : axes) {
    const bool listed = axis.is_object() && axis.contains("values") && axis["values"].is_array();
    cases *= listed ? std::max<size_t>(1, axis["values"].size()) : 8;  // model: up to 7 plants
    cases = std::min(cases, kMaxFuzzCases + 1);
  }
  return cases;
}

std::string WithSmallSets(const std::string& text, std::initializer_list<const char*> keys) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, false, true);
  if (j.is_discarded() || !j.is_object()) return text;  // the parser reports it
  bool cut = false;
  for (const char* key : keys) {
    if (!j.contains(key) || !j[key].is_object() || !j[key].contains("axes") ||
        !j[key]["axes"].is_array() || CasesOf(j[key]["axes"]) <= kMaxFuzzCases) {
      continue;
    }
    cut = true;
    nlohmann::json& axes = j[key]["axes"];
    for (nlohmann::json& axis : axes) {
      if (axis.is_object() && axis.contains("values") && axis["values"].is_array() &&
          axis["values"].size() > 2) {
        axis["values"].erase(axis["values"].begin() + 2, axis["values"].end());
      }
    }
    if (CasesOf(axes) > kMaxFuzzCases) j[key].erase("axes");
  }
  return cut ? j.dump() : text;
}

void Log(const std::string& text) { ParseVehicleLog(text, "fuzz.csv"); }

// A user's own CSV: the first line is a column map (--columns), the rest the log it reads.
void MappedLog(const std::string& text) {
  const size_t end = text.find('\n');
  const LogColumnMap map = ParseLogColumnMap(text.substr(0, end), "--columns");
  ParseVehicleLog(end == std::string::npos ? std::string() : text.substr(end + 1), "fuzz.csv", map);
}

// A user's declarations together with a log: the first line a column map (--columns), the second
// an intersample declaration (--intersample, given once and then again: the second must merge
// or be refused, never override), the rest the log with its own `# intersample:` lines.
void LogDeclarations(const std::string& text) {
  const size_t first = text.find('\n');
  if (first == std::string::npos) return;
  const size_t second = text.find('\n', first + 1);
  const LogColumnMap map = ParseLogColumnMap(text.substr(0, first), "--columns");
  const std::string declaration = text.substr(first + 1, second - first - 1);
  IntersampleDeclaration cli;
  if (ParseIntersampleDeclaration(declaration, true, &cli).empty()) {
    const IntersampleDeclaration once = cli;
    if (ParseIntersampleDeclaration(declaration, true, &cli).empty()) std::abort();  // overrode
    if (cli != once) std::abort();  // a refused declaration changed what was declared
  }
  ParseVehicleLog(second == std::string::npos ? std::string() : text.substr(second + 1), "fuzz.csv",
                  map);
}

void ScenarioFile(const std::string& text) { ParseScenario(text, InTuning("fuzz_scenario.json")); }

// A job whose every run is cut to 0.2 s: building its sets simulates each case (the
// plant_substeps "auto" search) and samples its signals (the signal tables), so a 6 s scenario
// would make each valid execution seconds long under the sanitizers.
std::string WithShortRuns(const std::string& text) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, false, true);
  if (j.is_discarded() || !j.is_object()) return text;
  if (j.contains("patch") && !j["patch"].is_object()) return text;  // the parser reports it
  nlohmann::json& timing = j["patch"]["timing"];
  if (timing.is_null()) timing = nlohmann::json::object();
  if (!timing.is_object()) return text;
  if (!timing.contains("duration_s") || !timing["duration_s"].is_number() ||
      timing["duration_s"].get<double>() > 0.2) {
    timing["duration_s"] = 0.2;
  }
  return j.dump();
}

void TuneJobFile(const std::string& text) {
  ParseTuneJob(WithShortRuns(WithSmallSets(text, {"set", "validation"})),
               InTuning("fuzz_job.json"));
}

void BenchJobFile(const std::string& text) {
  const BenchJob job = ParseBenchJob(text, InTuning("fuzz_bench.json"));
  for (const BenchController& c : job.controllers) {
    const std::optional<BenchControllerRun> run = ResolveBenchController(job, c, "");
    if (run) ParseScenario(run->scenario_text, job.scenario_path);
  }
}

void ModelFileText(const std::string& text) {
  const ModelFile m = ParseModelFile(text, "fuzz_model.json");
  if (m.grey_box) m.AtSpeed(20.0);
}

void VehicleFile(const std::string& text) { ParseVehicle(text, "fuzz_vehicle.json"); }

void ManeuverFile(const std::string& text) { ParseManeuver(text, InTuning("fuzz_maneuver.json")); }

void GainsFile(const std::string& text) { ParseGains(text, "fuzz_gains.json"); }

// {"signal": TERMS, "input": TERMS, "disturbance": TERMS}: the term language, each parsed
// signal evaluated with two derivatives at a few times (and the disturbance at a state).
void Signals(const std::string& text) {
  const io::Json j = io::ParseJson(text, "fuzz_signals.json");
  const io::Node root(j, "fuzz_signals.json", "");
  const TimeSignal reference = io::ParseTimeSignal(root, "signal");
  const TimeSignal input = io::ParseTimeSignal(root, "input", /*input=*/true);
  const Disturbance d = io::ParseDisturbance(root, "disturbance", 4);
  const double x[4] = {0.1, -0.2, 0.3, 1e3};
  for (double t : {0.0, 0.5, 7.25, 1e4}) {
    double out[3];
    reference.Evaluate(t, 2, out);
    input.Evaluate(t, 2, out);
    (void)d.Value(t, x);
  }
}

// A scenario set ("set" of a job): the axes' merge patches applied to the paper example.
void SetSpec(const std::string& text) {
  const io::Json j = io::ParseJson(text, "fuzz_set.json");
  const io::Node root(j, "fuzz_set.json", "");
  const ScenarioSetSpec spec = ParseSetSpec(root, InTuning("fuzz_set.json"));
  if (spec.cases() > kMaxFuzzCases) return;
  static const std::string scenario = io::ReadConfigText(InTuning("paper_example.json"));
  BuildScenarioSet(scenario, InTuning("paper_example.json"), "fuzz_set.json", spec);
}

// The rows of a journal's text after its header lines, each with its check made right for `salt`
// (what a forger could do): the parsers behind the check are reached too.
std::string Resigned(const std::string& text, uint64_t salt) {
  std::string out;
  size_t pos = 0;
  bool header = true;
  while (pos < text.size()) {
    const size_t end = std::min(text.find('\n', pos), text.size());
    std::string line = text.substr(pos, end - pos);
    pos = end + 1;
    if (header && (line.empty() || line[0] == '#' || line.rfind("evaluation,", 0) == 0 ||
                   line.rfind("index,", 0) == 0)) {
      continue;
    }
    header = false;
    const size_t comma = line.rfind(',');
    out += comma == std::string::npos ? line + "\n" : io::WithRowCheck(line.substr(0, comma), salt);
  }
  return out;
}

// The journals `--resume` reads, each as it is and re-signed: a tuning history (of the variables
// k_s1, k_z2) and a bench journal (of the sweep its own first line names).
void Journals(const std::string& text) {
  const std::vector<std::string> names = {"k_s1", "k_z2"};
  const TuneFingerprint fingerprint;  // this bstune's, of no job
  for (const std::string& history :
       {text, TuneHistoryHeader(names, fingerprint) + Resigned(text, fingerprint.salt())}) {
    try {
      ParseTuneHistory(history, "fuzz_history.csv", names, fingerprint);
    } catch (const ConfigError&) {
    }
  }
  unsigned long long sweep = 0;
  size_t runs = 64;
  if (std::sscanf(text.c_str(), "# bstune bench journal: sweep %16llx, %zu runs", &sweep, &runs) !=
          2 ||
      runs > 100000) {
    runs = 64;
  }
  for (const std::string& journal :
       {text, BenchJournalHeader(sweep, runs) + Resigned(text, sweep)}) {
    try {
      ParseBenchJournal(journal, "fuzz_journal.csv", sweep, runs);
    } catch (const ConfigError&) {
    }
  }
}

// An FMU's modelDescription.xml (expat under the reader's own bounds).
void ModelDescriptionXml(const std::string& text) {
  fmi::ParseModelDescription(text, "fuzz_modelDescription.xml");
}

}  // namespace

const std::vector<Target>& Targets() {
  static const std::vector<Target> targets = {
      {"log_csv", Log},
      {"scenario", ScenarioFile},
      {"tune_job", TuneJobFile},
      {"bench_job", BenchJobFile},
      {"model", ModelFileText},
      {"vehicle", VehicleFile},
      {"maneuver", ManeuverFile},
      {"gains", GainsFile},
      {"signals", Signals},
      {"set_spec", SetSpec},
      {"journals", Journals},
      {"log_csv_mapped", MappedLog},
      {"log_declarations", LogDeclarations},
      {"model_description", ModelDescriptionXml},
  };
  return targets;
}

int RunOne(std::string_view name, const uint8_t* data, size_t size) {
  static const Target* target = [&] {
    for (const Target& t : Targets()) {
      if (t.name == name) return &t;
    }
    std::abort();  // a target name the build does not know
  }();
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    target->parse(text);
  } catch (const ConfigError&) {
    // The expected answer to invalid input.
  }
  return 0;
}

}  // namespace bstune::fuzz

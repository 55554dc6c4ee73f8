// Helpers of the tests that run the command line (cli_test, pipeline_test): the binary, mpirun,
// and the comparison of two runs' output trees but for their own timing.
#pragma once

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bstune/io/atomic_file.h"
#include "test_support.h"

#ifndef BSTUNE_MPIEXEC
#error "define BSTUNE_MPIEXEC (empty without MPI), as tests/CMakeLists.txt does"
#endif

namespace bstune::testing {

inline std::string Cli() { return BSTUNE_CLI; }

// `mpirun -np N` as root in a container: Open MPI asks for its consent to root, for
// --oversubscribe beyond the cores, and for no single-copy mechanism (CMA needs ptrace rights a
// container may not grant).
inline std::string MpiRun(int ranks) {
  return std::string(
             "env OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 "
             "OMPI_MCA_btl_vader_single_copy_mechanism=none ") +
         BSTUNE_MPIEXEC + " --oversubscribe -np " + std::to_string(ranks) + " ";
}

#define BSTUNE_SKIP_WITHOUT_MPI()                                                \
  if (std::string(BSTUNE_MPIEXEC).empty()) {                                     \
    GTEST_SKIP() << "this build has no MPI (configure with Open MPI installed)"; \
  }

// An output without the run's own timing: JSON without "time_s" (nor the ranks and threads it ran
// on), a tuning history without its elapsed_s column, a report with every "N s" written "… s".
inline std::string WithoutTiming(const std::string& text, const std::string& name) {
  auto ends_with = [&](const std::string& suffix) {
    return name.size() >= suffix.size() &&
           name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0;
  };
  if (ends_with(".json")) {
    nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
    if (j.is_object()) j.erase("time_s");
    // How it ran: an MPI job's ranks, and its threads (per rank).
    for (const char* key : {"ranks", "threads"}) {
      if (j.is_object()) j.erase(key);
    }
    if (j.is_object() && j.contains("ceres")) j["ceres"].erase("time_s");
    return j.dump(1);
  }
  if (ends_with("_history.csv")) {
    std::string out;
    std::istringstream in(text);
    for (std::string line; std::getline(in, line);) {
      if (line.rfind("#", 0) == 0) {
        out += line + "\n";
        continue;
      }
      // Without elapsed_s, and without the row's check (of elapsed_s too).
      const size_t a = line.find(',', line.find(',') + 1);
      const size_t b = line.find(',', a + 1);
      out += line.substr(0, a) + line.substr(b, line.rfind(',') - b) + "\n";
    }
    return out;
  }
  if (ends_with(".md")) {
    static const std::regex seconds("\\b[0-9][0-9.e+-]* s\\b");
    static const std::regex total("\nTotal [^\n]*");  // the pipeline's stage times
    return std::regex_replace(std::regex_replace(text, total, "\nTotal …"), seconds, "… s");
  }
  return text;
}

// `text` with every `from` written `to`.
inline std::string ReplaceAll(std::string text, const std::string& from, const std::string& to) {
  for (size_t at = text.find(from); at != std::string::npos; at = text.find(from, at + to.size())) {
    text.replace(at, from.size(), to);
  }
  return text;
}

// Every file of `ref` (a directory tree) is in `dir` with the same content but for the run's
// own timing and the name of its directory (outputs name the files they read); `dir` has no
// other files. PNGs are compared by name only.
inline void ExpectSameOutputs(const std::filesystem::path& ref, const std::filesystem::path& dir,
                              const std::string& context) {
  size_t files = 0;
  for (const auto& e : std::filesystem::recursive_directory_iterator(ref)) {
    if (!e.is_regular_file()) continue;
    const std::filesystem::path rel = std::filesystem::relative(e.path(), ref);
    ++files;
    ASSERT_TRUE(std::filesystem::exists(dir / rel)) << rel << " missing; " << context;
    if (rel.extension() == ".png") continue;
    EXPECT_EQ(
        WithoutTiming(ReplaceAll(ReadFile(dir / rel), dir.string(), ref.string()), rel.string()),
        WithoutTiming(ReadFile(e.path()), rel.string()))
        << rel << "; " << context;
  }
  EXPECT_GT(files, 0u) << "no files in " << ref << "; " << context;
  size_t now = 0;
  for (const auto& e : std::filesystem::recursive_directory_iterator(dir))
    now += e.is_regular_file();
  EXPECT_EQ(now, files) << "other files in " << dir << "; " << context;
}

// Runs `command`, expects exit 0, returns its wall-clock seconds.
inline double Seconds(const std::string& command, std::string* log) {
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(RunCommand(command, log), 0) << command << "\n" << *log;
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// A CSV log's rows, the header first, as cells: without its `#` comments and empty lines.
inline std::vector<std::vector<std::string>> CsvRows(const std::string& text) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string>& cells = rows.emplace_back();
    std::stringstream row(line);
    for (std::string c; std::getline(row, c, ',');) cells.push_back(c);
  }
  return rows;
}

}  // namespace bstune::testing

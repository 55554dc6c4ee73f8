// Internal to the `bstune` binary: what its subcommands share. Each subcommand (one file each,
// as git's builtins) parses its options into the app layer's Options, calls the workflow and
// prints its Summary; the work itself is in the library (app/).
#pragma once

#include <CLI/CLI.hpp>

#include <memory>
#include <string>

#include "bstune/sim/team.h"

namespace bstune::cli {

/// The exit codes of `bstune`.
enum class ExitCode : int {
  kSuccess = 0,
  kFailure = 1,          ///< any other error (a failed write, a maneuver that left the road)
  kInvalidInput = 2,     ///< invalid input: the message names file, line or field
  kDiverged = 3,         ///< simulate: the run diverged (its outputs are written)
  kNotIdentifiable = 4,  ///< identify: no input was excited, nothing was estimated
  kInterrupted = 130,    ///< Ctrl-C: tune stopped cleanly (the best gains so far written), or
                         ///< another command ended at once (its journal kept for --resume)
};

/// A subcommand: its options, registered on the app, and what it does when chosen.
class Command {
 public:
  virtual ~Command() = default;
  /// Adds the subcommand with its options and help to `app`.
  virtual CLI::App* Register(CLI::App& app) = 0;
  /// Runs it; throws ConfigError for invalid input, std::exception for other failures.
  virtual ExitCode Run() = 0;
  /// Whether it runs over the ranks of an MPI job (tune, bench, pipeline). The others run on
  /// the leader alone; the other ranks wait for it.
  virtual bool OnEveryRank() const { return false; }
};

/// The team of this process (StartTeam in main: the MPI job's ranks, or this process alone).
Team& CurrentTeam();

std::unique_ptr<Command> MakeSimulateCommand();
std::unique_ptr<Command> MakeLogCommand();
std::unique_ptr<Command> MakeIdentifyCommand();
std::unique_ptr<Command> MakeTuneCommand();
std::unique_ptr<Command> MakeBenchCommand();
std::unique_ptr<Command> MakePipelineCommand();
std::unique_ptr<Command> MakeExportFmuCommand();

/// --threads: 0 (all cores) … kMaxThreads, the same bound in every command.
CLI::Option* AddThreadsOption(CLI::App* command, int* threads, const std::string& what);

/// --no-limit: run beyond kMaxPlantSteps (`what` is the unit of work: "a run", "an evaluation").
CLI::Option* AddNoLimitFlag(CLI::App* command, bool* no_limit, const std::string& what);

/// A finite number > 0 (Positive) or >= 0 (NonNegative): CLI11's own checks print the bound as
/// 309 digits ("not in range 0.000000 to 1797693…").
CLI::Validator Positive();
CLI::Validator NonNegative();

/// A number for the console (4 significant digits; "—" when it does not exist).
std::string Fmt(double v);
/// A duration for progress lines: "42 s", "3.5 min".
std::string Duration(double seconds);
/// "bstune: warning: MESSAGE" on stderr.
void Warn(const std::string& message);

/// From now on, Ctrl-C (SIGINT) or SIGTERM ends the command at once with exit code 130 (EndAtOnce
/// with "bstune: interrupted; MESSAGE": what was kept, how to go on). Every command but tune, which
/// stops cleanly at the first Ctrl-C. Called once per command, before its work.
void InterruptAtOnce(const std::string& message);
/// For a signal handler: kills the gnuplot drawing (StopLivePlots), removes the live temporaries
/// (the outputs are the old files or the new ones, whole), prints `message` and exits with
/// `exit_code`. Async-signal-safe.
[[noreturn]] void EndAtOnce(const char* message, int exit_code) noexcept;

}  // namespace bstune::cli

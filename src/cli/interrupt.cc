// Ctrl-C (SIGINT) and a scheduler's SIGTERM in the commands that have no clean stop of their own
// (all but tune's first): every temporary a writer holds is removed, a message says what was kept
// and how to go on, and the process ends with exit code 130.
#include <unistd.h>

#include <algorithm>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <string>

#include "bstune/io/atomic_file.h"
#include "bstune/io/plot.h"
#include "cli.h"

namespace bstune::cli {

namespace {

// The message, written once before the handler that reads it is installed.
char g_message[2048] = "\nbstune: interrupted\n";

extern "C" void OnInterruptAtOnce(int) {
  EndAtOnce(g_message, static_cast<int>(ExitCode::kInterrupted));
}

}  // namespace

void InterruptAtOnce(const std::string& message) {
  const std::string text = "\nbstune: interrupted; " + message + "\n";
  const size_t n = std::min(text.size(), sizeof g_message - 1);
  std::memcpy(g_message, text.data(), n);
  g_message[n] = '\0';
  std::signal(SIGINT, OnInterruptAtOnce);
  std::signal(SIGTERM, OnInterruptAtOnce);
}

void EndAtOnce(const char* message, int exit_code) noexcept {
  StopLivePlots();
  RemoveLiveTemporaries();
  ssize_t ignored = ::write(STDERR_FILENO, message, std::strlen(message));
  (void)ignored;
  std::_Exit(exit_code);
}

}  // namespace bstune::cli

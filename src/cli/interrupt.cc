// Ctrl-C (SIGINT) and a scheduler's SIGTERM in the commands that have no clean stop of their own
// (all but tune's first): every temporary a writer holds is removed, a message says what was kept
// and how to go on, and the process ends with exit code 130.
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <string>

#include "bstune/io/atomic_file.h"
#include "cli.h"

namespace bstune::cli {

namespace {

// The message, in a buffer a handler may read (written before the handler can see it: the
// pointer is published after the bytes).
char g_message_buffer[2][2048];
std::atomic<int> g_message{-1};
std::atomic<int> g_next{0};

extern "C" void OnInterruptAtOnce(int) {
  RemoveLiveTemporaries();
  const int m = g_message.load();
  const char* text = m >= 0 ? g_message_buffer[m] : "\nbstune: interrupted\n";
  ssize_t ignored = ::write(STDERR_FILENO, text, std::strlen(text));
  (void)ignored;
  std::_Exit(static_cast<int>(ExitCode::kInterrupted));
}

}  // namespace

void SetInterruptMessage(const std::string& message) {
  const int slot = g_next.fetch_add(1) % 2;
  const std::string text = "\nbstune: interrupted; " + message + "\n";
  const size_t n = std::min(text.size(), sizeof g_message_buffer[slot] - 1);
  std::memcpy(g_message_buffer[slot], text.data(), n);
  g_message_buffer[slot][n] = '\0';
  g_message.store(slot);
}

void InterruptAtOnce(const std::string& message) {
  SetInterruptMessage(message);
  std::signal(SIGINT, OnInterruptAtOnce);
  std::signal(SIGTERM, OnInterruptAtOnce);
}

void EndAtOnceWith(const char* message) noexcept {
  RemoveLiveTemporaries();
  ssize_t ignored = ::write(STDERR_FILENO, message, std::strlen(message));
  (void)ignored;
  std::_Exit(static_cast<int>(ExitCode::kFailure));
}

}  // namespace bstune::cli

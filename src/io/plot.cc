#include <fcntl.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <sstream>
#include <stdexcept>

#include "bstune/io/atomic_file.h"
#include "bstune/io/plot.h"

namespace bstune {

namespace {

// The gnuplot processes drawing now, for StopLivePlots (0: a free slot). Lock-free atomics only,
// so a signal handler can read them. More plots at once than slots are not killed by
// StopLivePlots; the parent-death signal still ends them when bstune ends.
constexpr int kMaxLivePlots = 16;
std::atomic<pid_t> g_live_plots[kMaxLivePlots];

int AddLivePlot(pid_t pid) {
  for (int i = 0; i < kMaxLivePlots; ++i) {
    pid_t expected = 0;
    if (g_live_plots[i].compare_exchange_strong(expected, pid)) return i;
  }
  return -1;
}

}  // namespace

void StopLivePlots() noexcept {
  for (std::atomic<pid_t>& p : g_live_plots) {
    const pid_t pid = p.load();
    if (pid > 0) ::kill(pid, SIGKILL);
  }
}

void RunGnuplot(const std::filesystem::path& dir, const std::string& script,
                const std::vector<std::string>& outputs) {
  // Every figure is a temporary that bstune opened itself (AtomicFileWriter: O_EXCL |
  // O_NOFOLLOW beside the figure, or beside a link's target), handed to gnuplot as descriptor
  // 3 + i (the script's GnuplotOutput(i)); the script reaches gnuplot as its standard input from
  // an anonymous file. gnuplot opens no name in the directory for writing, so no link planted
  // there can redirect a write.
  std::vector<std::unique_ptr<AtomicFileWriter>> figures;
  for (const std::string& o : outputs) {
    figures.push_back(std::make_unique<AtomicFileWriter>(dir / o));
  }
  const int script_fd = ::memfd_create("bstune-plot", MFD_CLOEXEC);
  if (script_fd < 0) throw std::runtime_error("gnuplot: cannot hold the script in memory");
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{script_fd};
  for (size_t done = 0; done < script.size();) {
    const ssize_t n = ::write(script_fd, script.data() + done, script.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) throw std::runtime_error("gnuplot: cannot hold the script in memory");
    done += static_cast<size_t>(n);
  }
  if (::lseek(script_fd, 0, SEEK_SET) != 0) throw std::runtime_error("gnuplot: lseek failed");
  std::vector<int> fds;
  for (const auto& f : figures) fds.push_back(f->descriptor());
  const int first_free = 3 + static_cast<int>(fds.size());
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("gnuplot: fork failed");
  if (pid == 0) {
    // Only async-signal-safe calls here. gnuplot gets a process group of its own: a Ctrl-C (sent
    // to the terminal's foreground group) or a group's SIGTERM never reaches it. gnuplot's own
    // SIGINT handler jumps out of whatever it was doing, a lock held in malloc included, and can
    // hang for ever holding bstune's stdout and stderr. bstune kills it instead (StopLivePlots),
    // and the kernel does when bstune ends in any other way (the parent-death signal).
    ::setpgid(0, 0);
    if (::prctl(PR_SET_PDEATHSIG, SIGKILL) != 0 || ::getppid() != parent) ::_exit(126);
    // Outside the terminal's foreground group, a write to the terminal under `stty tostop` would
    // stop gnuplot (SIGTTOU) and bstune with it: ignored (kept across exec), the write goes on.
    struct sigaction ignore {};
    ignore.sa_handler = SIG_IGN;
    ::sigaction(SIGTTOU, &ignore, nullptr);
    // Each figure's descriptor is first moved above the numbers 3 … 3 + n − 1, so that no dup2
    // below closes one still to be placed; the moved copies close at exec.
    if (::dup2(script_fd, 0) != 0) ::_exit(126);
    for (int& fd : fds) {
      fd = ::fcntl(fd, F_DUPFD_CLOEXEC, first_free);
      if (fd < 0) ::_exit(126);
    }
    for (size_t i = 0; i < fds.size(); ++i) {
      if (::dup2(fds[i], 3 + static_cast<int>(i)) < 0) ::_exit(126);
    }
    if (::chdir(dir.c_str()) != 0) ::_exit(126);
    const char* argv[] = {"gnuplot", "/dev/fd/0", nullptr};  // a file: its errors name the line
    ::execvp("gnuplot", const_cast<char* const*>(argv));
    ::_exit(127);
  }
  ::setpgid(pid, pid);  // as the child does: whichever runs first, the group is there
  const int slot = AddLivePlot(pid);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (slot >= 0) g_live_plots[slot].store(0);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    if (WIFEXITED(status) && WEXITSTATUS(status) == 127) {
      throw std::runtime_error("gnuplot not found (install the Debian package gnuplot-nox)");
    }
    throw std::runtime_error("gnuplot failed while drawing into " + dir.string());
  }
  for (size_t i = 0; i < figures.size(); ++i) {
    struct stat st;
    if (::fstat(figures[i]->descriptor(), &st) != 0 || st.st_size == 0) {
      throw std::runtime_error((dir / outputs[i]).string() + ": gnuplot did not write it");
    }
  }
  for (const auto& f : figures) f->Commit();
}

std::string GnuplotOutput(size_t index) {
  return "set output '/dev/fd/" + std::to_string(3 + index) + "'\n";
}

std::string GnuplotQuote(const std::string& s) {
  // gnuplot substitutes `command` even inside double-quoted strings, and a single quote ends a
  // single-quoted one: every byte outside a small safe set is written as an octal escape, which
  // gnuplot turns back into the byte after that substitution. No name can run anything.
  std::string q = "\"";
  for (const char c : s) {
    const auto u = static_cast<unsigned char>(c);
    const bool safe = (u >= 'a' && u <= 'z') || (u >= 'A' && u <= 'Z') || (u >= '0' && u <= '9') ||
                      u == ' ' || u == '.' || u == '_' || u == '-' || u == '+' || u == '/' ||
                      u == ',' || u == ':' || u == '=' || u == '(' || u == ')' || u == '[' ||
                      u == ']';
    if (safe) {
      q += c;
    } else {
      char octal[5];
      std::snprintf(octal, sizeof octal, "\\%03o", u);
      q += octal;
    }
  }
  return q + "\"";
}

namespace {

// A gnuplot script of multi-panel PNG figures over trace.csv: the common prelude, and one
// `Begin` per figure (gnuplot draws it into descriptor GnuplotOutput(i); RunGnuplot renames it).
struct FigureScript {
  explicit FigureScript(const std::string& title) : title(title) {
    gp << "set datafile separator ','\n"
          "set terminal pngcairo size 900,650 enhanced font 'DejaVu Sans,10'\n"
          "set grid\nset key top right opaque box\nset xlabel 'time [s]'\n"
          "f = 'trace.csv'\n";
  }
  void Begin(const std::string& file, int panels, const std::string& caption) {
    gp << GnuplotOutput(files.size()) << "set multiplot layout " << panels << ",1 title "
       << GnuplotQuote(title + " — " + caption) << " noenhanced\n";
    files.push_back(file);
  }
  std::string title;
  std::ostringstream gp;
  std::vector<std::string> files;
};

}  // namespace

std::vector<std::string> PlotPaperFigures(const std::filesystem::path& dir, const Trace& trace,
                                          int n, int r, const std::string& title) {
  auto col = [&](const std::string& name) { return std::to_string(trace.Column(name) + 1); };
  FigureScript script(title);
  std::ostringstream& gp = script.gp;
  auto begin = [&](const std::string& file, int panels, const std::string& caption) {
    script.Begin(file, panels, caption);
  };
  auto line = [&](const std::string& y, const std::string& label, const std::string& style) {
    return "f every ::1 using " + col("t") + ":" + col(y) + " with lines " + style + " title " +
           GnuplotQuote(label);
  };
  // Figure 1: disturbances and their estimates.
  begin("fig1_disturbances.png", 2, "Fig. 1: estimated disturbances");
  gp << "set ylabel 'd_1'\nplot " << line("d1", "d_1", "lw 2") << ", "
     << line("d1_hat", "DOB estimate of d_1", "dt 2 lw 2") << "\n";
  gp << "set ylabel 'd_2'\nplot " << line("d2", "d_2", "lw 2") << ", "
     << line("d2_hat", "DOB estimate of d_2", "dt 2 lw 2") << "\nunset multiplot\n";
  // Figure 2: s1, and s2 against s2d.
  begin("fig2_s1_s2.png", 2, "Fig. 2: s1, and s2 against s2d");
  gp << "set ylabel 's_1'\nplot " << line("s1", "s_1", "lw 2") << "\n";
  gp << "set ylabel 's_2'\nplot " << line("s2", "s_2", "lw 2") << ", "
     << line("s2d", "s_{2d}", "dt 2 lw 2") << "\nunset multiplot\n";
  // Figure 3: x1 against y_d, with e1 and e2.
  begin("fig3_tracking.png", 2, "Fig. 3: x1 tracking and errors");
  gp << "set ylabel 'x_1'\nplot " << line("x1", "x_1", "lw 2") << ", "
     << line("y_d", "y_d", "dt 2 lw 2") << "\n";
  gp << "set ylabel 'error'\nplot " << line("e1", "e_1", "lw 2");
  if (r >= 2) gp << ", " << line("e2", "e_2", "lw 2");
  gp << "\nunset multiplot\n";
  // Figure 4: the second subsystem's states.
  begin("fig4_states.png", n - r, "Fig. 4: states of the second subsystem");
  for (int i = r + 1; i <= n; ++i) {
    const std::string x = "x" + std::to_string(i);
    gp << "set ylabel 'x_" << i << "'\nplot " << line(x, "x_" + std::to_string(i), "lw 2") << "\n";
  }
  gp << "unset multiplot\n";
  // Figure 5: the input.
  begin("fig5_input.png", 1, "Fig. 5: control input");
  gp << "set ylabel 'u'\nplot " << line("u", "u", "lw 2");
  if (trace.HasColumn("u_applied")) gp << ", " << line("u_applied", "u applied", "dt 2 lw 1");
  gp << "\nunset multiplot\nunset output\n";
  RunGnuplot(dir, gp.str(), script.files);
  return script.files;
}

std::vector<std::string> PlotVehicleFigures(const std::filesystem::path& dir, const Trace& trace,
                                            bool with_no_dbc, const std::string& title) {
  auto col = [&](const std::string& name) { return std::to_string(trace.Column(name) + 1); };
  FigureScript script(title);
  std::ostringstream& gp = script.gp;
  gp << "g = 'trace_no_dbc.csv'\n";
  auto begin = [&](const std::string& file, int panels, const std::string& caption) {
    script.Begin(file, panels, caption);
  };
  auto line = [&](const std::string& file, const std::string& x, const std::string& y,
                  const std::string& scale, const std::string& label, const std::string& style) {
    return file + " every ::1 using " + x + ":($" + y + scale + ") with lines " + style +
           " title " + GnuplotQuote(label);
  };
  const std::string t = col("t");
  const bool has_sw = trace.HasColumn("steering_wheel");
  begin("fig7_steering.png", 1, "Fig. 7: steering-wheel angle");
  gp << "set ylabel 'steering-wheel angle [deg]'\nplot ";
  if (has_sw) {
    gp << line("f", t, col("steering_wheel"), "*180/pi", "steering wheel (driver)", "lw 2");
  } else {
    gp << "0 title 'no steering input'";
  }
  gp << "\nunset multiplot\n";
  begin("fig8_offset_and_input.png", 2, "Fig. 8: lateral offset and differential braking force");
  gp << "set ylabel 'e_1 [m]'\nplot " << line("f", t, col("e1"), "", "with DBC", "lw 2");
  if (with_no_dbc) gp << ", " << line("g", t, col("e1"), "", "without DBC", "dt 2 lw 2");
  gp << "\nset ylabel 'F_{bs} [N]'\nplot " << line("f", t, col("u"), "", "F_{bs} command", "lw 2")
     << "\nunset multiplot\n";
  begin("fig9_disturbances.png", 2, "Fig. 9: estimated disturbances");
  gp << "set ylabel 'd_1 estimate'\nplot "
     << line("f", t, col("d1_hat"), "", "DOB estimate of d_1", "lw 2")
     << "\nset ylabel 'd_2 estimate'\nplot "
     << line("f", t, col("d2_hat"), "", "DOB estimate of d_2", "lw 2")
     << "\nunset multiplot\nunset output\n";
  RunGnuplot(dir, gp.str(), script.files);
  return script.files;
}

}  // namespace bstune

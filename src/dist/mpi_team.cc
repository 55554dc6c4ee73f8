#include "bstune/dist/mpi_team.h"

#include <fcntl.h>
#include <sched.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <thread>

#include "bstune/sim/parallel.h"

#if BSTUNE_HAVE_MPI
#include <mpi.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <cstring>
#include <deque>
#include <exception>
#include <limits>
#include <memory>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>
#endif

namespace bstune {

namespace {

bool HasEnv(const char* name) {
  const char* v = std::getenv(name);
  return v != nullptr && *v != '\0';
}

int g_error_fd = STDERR_FILENO;
int g_rank = 0;
int g_size = 1;

}  // namespace

void MuteFollower() {
  g_error_fd = ::dup(STDERR_FILENO);
  const int null = ::open("/dev/null", O_WRONLY);
  if (null >= 0) {
    ::dup2(null, STDOUT_FILENO);
    ::dup2(null, STDERR_FILENO);
    ::close(null);
  }
}

void FailTeam(const std::string& message, int code, bool leader_first) {
  if (leader_first && g_rank != 0) std::this_thread::sleep_for(std::chrono::seconds(5));
  const std::string m =
      "bstune: error: " + (g_size > 1 ? "(rank " + std::to_string(g_rank) + ") " : std::string()) +
      message + "\n";
  if (::write(g_error_fd, m.data(), m.size()) < 0) {
    // nothing more to do: the job ends anyway
  }
  AbortTeam(code);
}

bool LaunchedByMpi() {
  return HasEnv("OMPI_COMM_WORLD_SIZE") || HasEnv("PMIX_RANK") || HasEnv("PMI_RANK") ||
         HasEnv("PMI_SIZE");
}

#if !BSTUNE_HAVE_MPI

bool BuiltWithMpi() { return false; }

Team& StartTeam(int*, char***) {
  if (LaunchedByMpi() && !HasEnv("BSTUNE_IGNORE_MPI")) {
    throw std::runtime_error(
        "started by an MPI launcher, but this bstune was built without MPI (configure with "
        "-DBSTUNE_MPI=ON and Open MPI installed); every rank would do the whole work");
  }
  return SoloTeam();
}

void FinishTeam() {}

void AbortTeam(int code) { std::exit(code); }

#else  // BSTUNE_HAVE_MPI

bool BuiltWithMpi() { return true; }

namespace {

using Clock = std::chrono::steady_clock;

bool g_started = false;

// Messages of Map, worker → leader on kToLeader, leader → worker on kToWorker, each plus the
// parity of the step (a follower that has finished one Map can ask for the next one's chunks
// before the leader has finished the first: on the other tag, they wait for it). A worker's
// message is a header of int64 {epoch, type, chunk, chunks} and, for a result, its bytes; the
// leader's answer is {epoch, chunk}, chunk −1 when there is none left. Messages from one rank
// arrive in the order it sent them (MPI's non-overtaking rule: one tag, one communicator).
constexpr int kToLeader = 7101;
constexpr int kToWorker = 7102;
enum Type : int64_t { kRequest = 0, kResult = 1, kResultLast = 2, kDone = 3 };
constexpr int kHeader = 4;
constexpr int kExchange = 7201;  // Send / Receive
// Map's threads that talk MPI poll at most every millisecond once idle: a thread that woke more
// often would take measurable time from a compute thread bound to the same core (every 50 us
// cost a run on one bound core 13 %), and a rank asks one chunk ahead, which hides the wait.
constexpr int kMapPollMaxUs = 1000;

// Polling instead of a blocking call: Open MPI's blocking calls spin a core while they wait,
// which on a node whose cores all compute would take a core from the runs. Short sleeps that
// grow while nothing arrives cost a few microseconds of latency and almost no CPU.
class Backoff {
 public:
  explicit Backoff(int max_us) : max_us_(max_us) {}
  void Reset() { us_ = 1; }
  void Wait() {
    std::this_thread::sleep_for(std::chrono::microseconds(us_));
    us_ = std::min(max_us_, us_ * 2);
  }
  /// After one turn of a polling loop: at once again if it did something, else a longer sleep.
  void After(bool busy) {
    if (busy) {
      Reset();
    } else {
      Wait();
    }
  }

 private:
  int max_us_;
  int us_ = 1;
};

void Check(int rc, const char* what) {
  if (rc != MPI_SUCCESS) {
    char text[MPI_MAX_ERROR_STRING];
    int len = 0;
    MPI_Error_string(rc, text, &len);
    throw std::runtime_error(std::string("MPI: ") + what + ": " + std::string(text, len));
  }
}

// A collective call's wait: first a spin that yields (for up to 2 ms: the other ranks are usually
// about to arrive, and every rank must call into MPI for a non-blocking collective to progress,
// so a rank asleep would hold up every round), then short sleeps growing to max_us.
void WaitFor(MPI_Request* request, int max_us) {
  const Clock::time_point t0 = Clock::now();
  Backoff backoff(max_us);
  for (;;) {
    int done = 0;
    Check(MPI_Test(request, &done, MPI_STATUS_IGNORE), "MPI_Test");
    if (done) return;
    if (Clock::now() - t0 < std::chrono::milliseconds(2)) {
      sched_yield();
    } else {
      backoff.Wait();
    }
  }
}

// A collective call's body: an error inside it ends the job (FailTeam), so that no caller can
// catch it and leave the other ranks waiting.
template <typename F>
auto Collective(F&& body) -> decltype(body()) {
  try {
    return body();
  } catch (const std::exception& e) {
    FailTeam(e.what(), 1);
  } catch (...) {
    FailTeam("an unknown exception", 1);
  }
}

// Runs `f` when it goes out of scope: a Map's threads are joined on every way out of it.
template <typename F>
class AtScopeExit {
 public:
  explicit AtScopeExit(F f) : f_(std::move(f)) {}
  ~AtScopeExit() { f_(); }
  AtScopeExit(const AtScopeExit&) = delete;
  AtScopeExit& operator=(const AtScopeExit&) = delete;

 private:
  F f_;
};

constexpr int kCollectiveWaitUs = 200;  // the longest sleep of a collective call's wait

class MpiTeam final : public Team {
 public:
  explicit MpiTeam(MPI_Comm comm) : comm_(comm) {
    MPI_Comm_rank(comm_, &rank_);
    MPI_Comm_size(comm_, &size_);
  }
  ~MpiTeam() override {
    if (comm_ != MPI_COMM_WORLD && g_started) MPI_Comm_free(&comm_);
  }

  // Pieces of at most 2 KiB go by MPI's eager protocol (Open MPI's shared-memory and network
  // transports send that much at once, without waiting for the receiver): a sender that then
  // computes for milliseconds without calling MPI does not hold them up.
  static constexpr size_t kPiece = 2048;

  void Send(int to, std::string bytes) override {
    Collective([&] {
      pending_.push_back(std::make_unique<std::string>(std::move(bytes)));
      const std::string& b = *pending_.back();
      sizes_.push_back(std::make_unique<uint64_t>(b.size()));
      MPI_Request r;
      Check(MPI_Isend(sizes_.back().get(), 1, MPI_UINT64_T, to, kExchange, comm_, &r), "MPI_Isend");
      sends_.push_back(r);
      for (size_t off = 0; off < b.size(); off += kPiece) {
        Check(MPI_Isend(b.data() + off, static_cast<int>(std::min(kPiece, b.size() - off)),
                        MPI_BYTE, to, kExchange, comm_, &r),
              "MPI_Isend");
        sends_.push_back(r);
      }
    });
  }

  std::string Receive(int from) override {
    return Collective([&] {
      uint64_t n = 0;
      MPI_Request r;
      Check(MPI_Irecv(&n, 1, MPI_UINT64_T, from, kExchange, comm_, &r), "MPI_Irecv");
      WaitFor(&r, kCollectiveWaitUs);
      std::string b(n, '\0');
      for (size_t off = 0; off < b.size(); off += kPiece) {
        Check(MPI_Irecv(b.data() + off, static_cast<int>(std::min(kPiece, b.size() - off)),
                        MPI_BYTE, from, kExchange, comm_, &r),
              "MPI_Irecv");
        WaitFor(&r, kCollectiveWaitUs);
      }
      return b;
    });
  }

  void FinishSends() override {
    Collective([&] {
      for (MPI_Request& r : sends_) WaitFor(&r, kCollectiveWaitUs);
    });
    sends_.clear();
    pending_.clear();
    sizes_.clear();
  }

  std::string AllGather(const std::string& mine) override {
    if (Injected()) FailTeam(InjectedFailure(), 1);
    return Collective([&] {
      int64_t n = static_cast<int64_t>(mine.size());
      std::vector<int64_t> sizes(static_cast<size_t>(size_));
      MPI_Request r;
      Check(MPI_Iallgather(&n, 1, MPI_INT64_T, sizes.data(), 1, MPI_INT64_T, comm_, &r),
            "MPI_Iallgather");
      WaitFor(&r, kCollectiveWaitUs);
      std::vector<int> counts, offsets;
      int64_t total = 0;
      for (int64_t k : sizes) {
        offsets.push_back(static_cast<int>(total));
        counts.push_back(static_cast<int>(k));
        total += k;
      }
      if (total > std::numeric_limits<int>::max()) {
        throw std::runtime_error("MPI: the gathered results exceed 2 GiB");
      }
      std::string all(static_cast<size_t>(total), '\0');
      Check(MPI_Iallgatherv(mine.data(), static_cast<int>(n), MPI_BYTE, all.data(), counts.data(),
                            offsets.data(), MPI_BYTE, comm_, &r),
            "MPI_Iallgatherv");
      WaitFor(&r, kCollectiveWaitUs);
      return all;
    });
  }

  std::unique_ptr<Team> Split(int color) override {
    return Collective([&] {
      MPI_Comm sub;
      Check(MPI_Comm_split(comm_, color, rank_, &sub), "MPI_Comm_split");
      return std::unique_ptr<Team>(std::make_unique<MpiTeam>(sub));
    });
  }

  int rank() const override { return rank_; }
  int size() const override { return size_; }

  void Broadcast(std::string* bytes) override {
    Collective([&] {
      uint64_t n = rank_ == 0 ? bytes->size() : 0;
      MPI_Request r;
      Check(MPI_Ibcast(&n, 1, MPI_UINT64_T, 0, comm_, &r), "MPI_Ibcast");
      WaitFor(&r, kCollectiveWaitUs);
      if (rank_ != 0) bytes->assign(n, '\0');
      constexpr uint64_t kBroadcastPiece = uint64_t{1} << 30;
      for (uint64_t off = 0; off < n; off += kBroadcastPiece) {
        const int len = static_cast<int>(std::min(kBroadcastPiece, n - off));
        Check(MPI_Ibcast(bytes->data() + off, len, MPI_BYTE, 0, comm_, &r), "MPI_Ibcast");
        WaitFor(&r, kCollectiveWaitUs);
      }
    });
  }

  void Barrier() override {
    Collective([&] {
      MPI_Request r;
      Check(MPI_Ibarrier(comm_, &r), "MPI_Ibarrier");
      WaitFor(&r, 5000);
    });
  }

  void Map(int chunks, int threads, const ComputeFn& compute, const DeliverFn& deliver) override {
    if (size_ == 1) {
      Team::Map(chunks, threads, compute, deliver);
      return;
    }
    ++epoch_;
    to_leader_ = kToLeader + 2 * static_cast<int>(epoch_ & 1);
    to_worker_ = kToWorker + 2 * static_cast<int>(epoch_ & 1);
    const ComputeFn failing = [this](int, int, std::string*) {
      throw std::runtime_error(InjectedFailure());
    };
    const ComputeFn& run = Injected() ? failing : compute;
    Collective([&] {
      if (rank_ == 0) {
        Lead(chunks, threads, run, deliver);
      } else {
        Follow(chunks, threads, run);
      }
    });
  }

 private:
  struct Done {
    int chunk;
    std::string bytes;
  };

  // The chunks this rank's threads finished since the last call; their first error instead.
  static std::deque<Done> TakeDone(std::mutex* mutex, std::deque<Done>* done,
                                   const std::exception_ptr& error) {
    const std::lock_guard<std::mutex> lock(*mutex);
    if (error) std::rethrow_exception(error);
    std::deque<Done> ready;
    ready.swap(*done);
    return ready;
  }

  // The leader: its own threads take chunks from the shared counter; this thread answers the
  // workers' requests from the same counter and delivers every result.
  void Lead(int chunks, int threads, const ComputeFn& compute, const DeliverFn& deliver) {
    std::atomic<int> next{0};
    std::mutex mutex;
    std::deque<Done> done;
    std::exception_ptr error;
    std::vector<std::thread> pool;
    const AtScopeExit join([&] {
      next.store(chunks);
      for (std::thread& t : pool) t.join();
    });
    for (int w = 0; w < std::max(1, threads); ++w) {
      pool.emplace_back([&, w] {
        ComputeChunks(&next, chunks, w, compute, &mutex, &error, [&](int c, std::string&& bytes) {
          done.push_back({c, std::move(bytes)});
        });
      });
    }
    int delivered = 0, workers_done = 0;
    Backoff backoff(kMapPollMaxUs);
    std::vector<int64_t> header(kHeader);
    std::string payload;
    while (delivered < chunks || workers_done < size_ - 1) {
      bool busy = false;
      std::deque<Done> ready = TakeDone(&mutex, &done, error);
      for (Done& d : ready) {
        deliver(d.chunk, d.bytes);
        ++delivered;
        busy = true;
      }
      int flag = 0;
      MPI_Status status;
      Check(MPI_Iprobe(MPI_ANY_SOURCE, to_leader_, comm_, &flag, &status), "Iprobe");
      if (flag) {
        busy = true;
        int count = 0;
        MPI_Get_count(&status, MPI_BYTE, &count);
        payload.resize(static_cast<size_t>(count));
        Check(MPI_Recv(payload.data(), count, MPI_BYTE, status.MPI_SOURCE, to_leader_, comm_,
                       MPI_STATUS_IGNORE),
              "MPI_Recv");
        if (count < static_cast<int>(kHeader * sizeof(int64_t))) {
          throw std::runtime_error("MPI: a short message from rank " +
                                   std::to_string(status.MPI_SOURCE));
        }
        std::memcpy(header.data(), payload.data(), kHeader * sizeof(int64_t));
        if (header[0] != epoch_ || header[3] != chunks) {
          throw std::runtime_error("MPI: rank " + std::to_string(status.MPI_SOURCE) +
                                   " is at step " + std::to_string(header[0]) + " with " +
                                   std::to_string(header[3]) + " chunks, the leader at step " +
                                   std::to_string(epoch_) + " with " + std::to_string(chunks) +
                                   ": the ranks ran different jobs");
        }
        const int64_t type = header[1];
        if (type == kResult || type == kResultLast) {
          const std::string_view bytes(payload.data() + kHeader * sizeof(int64_t),
                                       payload.size() - kHeader * sizeof(int64_t));
          deliver(static_cast<int>(header[2]), bytes);
          ++delivered;
        }
        if (type == kRequest || type == kResult) {
          const int c = next.fetch_add(1);
          const int64_t answer[2] = {epoch_, c < chunks ? c : -1};
          Check(MPI_Send(answer, 2, MPI_INT64_T, status.MPI_SOURCE, to_worker_, comm_), "MPI_Send");
        }
        if (type == kDone) ++workers_done;
      }
      backoff.After(busy);
    }
  }

  // A worker: this thread keeps its compute threads fed (one chunk asked ahead) and sends each
  // result to the leader as it completes.
  void Follow(int chunks, int threads, const ComputeFn& compute) {
    std::mutex mutex;
    std::condition_variable wake;
    std::deque<int> queue;
    std::deque<Done> done;
    std::exception_ptr error;
    bool quit = false;
    int computing = 0;
    auto work = [&](int worker) {
      std::string out;
      for (;;) {
        int c;
        {
          std::unique_lock<std::mutex> lock(mutex);
          wake.wait(lock, [&] { return quit || !queue.empty(); });
          if (queue.empty()) return;
          c = queue.front();
          queue.pop_front();
          ++computing;
        }
        out.clear();
        try {
          compute(c, worker, &out);
        } catch (...) {
          const std::lock_guard<std::mutex> lock(mutex);
          if (!error) error = std::current_exception();
          --computing;
          return;
        }
        const std::lock_guard<std::mutex> lock(mutex);
        done.push_back({c, std::move(out)});
        out = std::string();
        --computing;
      }
    };
    auto send = [&](Type type, int chunk, const std::string* bytes) {
      std::string m(kHeader * sizeof(int64_t), '\0');
      const int64_t header[kHeader] = {epoch_, type, chunk, chunks};
      std::memcpy(m.data(), header, sizeof(header));
      if (bytes) m += *bytes;
      if (m.size() > static_cast<size_t>(std::numeric_limits<int>::max())) {
        throw std::runtime_error("MPI: a chunk's results exceed 2 GiB");
      }
      Check(MPI_Send(m.data(), static_cast<int>(m.size()), MPI_BYTE, 0, to_leader_, comm_),
            "MPI_Send");
    };
    const int n = std::max(1, threads);
    {
      std::vector<std::thread> pool;
      const AtScopeExit join([&] {
        {
          const std::lock_guard<std::mutex> lock(mutex);
          quit = true;
          queue.clear();
        }
        wake.notify_all();
        for (std::thread& t : pool) t.join();
      });
      for (int w = 0; w < n; ++w) pool.emplace_back(work, w);
      int asked = 0;  // requests not answered yet
      bool no_more = false;
      for (; asked < n + 1; ++asked) send(kRequest, -1, nullptr);
      Backoff backoff(kMapPollMaxUs);
      for (;;) {
        bool busy = false;
        std::deque<Done> ready = TakeDone(&mutex, &done, error);
        for (Done& d : ready) {
          send(no_more ? kResultLast : kResult, d.chunk, &d.bytes);
          if (!no_more) ++asked;
          busy = true;
        }
        int flag = 0;
        Check(MPI_Iprobe(0, to_worker_, comm_, &flag, MPI_STATUS_IGNORE), "Iprobe");
        if (flag) {
          int64_t answer[2];
          Check(MPI_Recv(answer, 2, MPI_INT64_T, 0, to_worker_, comm_, MPI_STATUS_IGNORE),
                "MPI_Recv");
          --asked;
          busy = true;
          if (answer[1] < 0) {
            no_more = true;
          } else {
            {
              const std::lock_guard<std::mutex> lock(mutex);
              queue.push_back(static_cast<int>(answer[1]));
            }
            wake.notify_one();
          }
        }
        if (no_more && asked == 0) {  // nothing more comes: done when the threads are
          const std::lock_guard<std::mutex> lock(mutex);
          if (done.empty() && queue.empty() && computing == 0) break;
        }
        backoff.After(busy);
      }
    }
    send(kDone, -1, nullptr);
  }

  // A test's way to make one rank fail inside a collective call (tests/cli_test.cc): rank R of
  // the job's world fails at its first Map or AllGather.
  std::string InjectedFailure() const {
    return "a failure injected on rank " + std::to_string(rank_) + " (BSTUNE_TEST_FAIL_RANK)";
  }
  bool Injected() const {
    const char* fail = std::getenv("BSTUNE_TEST_FAIL_RANK");
    return fail != nullptr && *fail != '\0' && comm_ == MPI_COMM_WORLD && std::atoi(fail) == rank_;
  }

  // Send's requests and the buffers they read until FinishSends.
  std::vector<MPI_Request> sends_;
  std::vector<std::unique_ptr<std::string>> pending_;
  std::vector<std::unique_ptr<uint64_t>> sizes_;
  MPI_Comm comm_;
  int to_leader_ = kToLeader, to_worker_ = kToWorker;
  int rank_ = 0, size_ = 1;
  int64_t epoch_ = 0;
};

}  // namespace

Team& StartTeam(int* argc, char*** argv) {
  if (!LaunchedByMpi()) return SoloTeam();
  int provided = 0;
  if (MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided) != MPI_SUCCESS) {
    throw std::runtime_error("MPI_Init_thread failed");
  }
  g_started = true;
  // An error ends the job through AbortTeam with its message, not through MPI's own handler.
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
  if (provided < MPI_THREAD_FUNNELED) {
    std::fprintf(stderr, "bstune: error: this MPI provides no MPI_THREAD_FUNNELED\n");
    MPI_Abort(MPI_COMM_WORLD, 1);
  }
  MPI_Comm node;
  MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, 0, MPI_INFO_NULL, &node);
  int on_node = 1;
  MPI_Comm_size(node, &on_node);
  MPI_Comm_free(&node);
  SetProcessesPerNode(on_node);
  static MpiTeam team(MPI_COMM_WORLD);
  g_rank = team.rank();
  g_size = team.size();
  return team;
}

void FinishTeam() {
  if (g_started) {
    MPI_Finalize();
    g_started = false;
  }
}

void AbortTeam(int code) {
  std::fflush(stdout);
  std::fflush(stderr);
  if (g_started) MPI_Abort(MPI_COMM_WORLD, code);
  std::exit(code);
}

#endif  // BSTUNE_HAVE_MPI

}  // namespace bstune

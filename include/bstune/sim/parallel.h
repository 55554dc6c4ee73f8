// A small fixed pool of worker threads for many closed-loop runs (the tuner's cost evaluations,
// the bench's sweep): Run(count, fn) calls
// fn(task, worker) for every task in [0, count) on the pool and the calling thread, and returns
// when all are done. Tasks are handed out dynamically, so which worker runs which task varies;
// callers make the result independent of that by writing each task's result to its own slot
// (the tuner's determinism across thread counts rests on this).
#pragma once

#include <atomic>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace bstune {

/// The most threads any command takes (its --threads and a library option alike).
inline constexpr int kMaxThreads = 1024;

/// A requested thread count: 0 = the cores this process may run on (its CPU affinity), shared
/// with the other ranks of an MPI job on the same node (SetProcessesPerNode), at least 1;
/// 1 … kMaxThreads as given. Throws ConfigError("threads: …") for anything else.
int ResolveThreads(int requested);

/// How many processes of one job share this node (MPI ranks; 1 by default): threads 0 then
/// takes this process's share of the node's cores. Set once by StartTeam, before any thread.
void SetProcessesPerNode(int processes);

class ParallelFor {
 public:
  /// `threads` workers in all, the caller included (ResolveThreads: 0 = the hardware's count).
  explicit ParallelFor(int threads);
  ~ParallelFor();
  ParallelFor(const ParallelFor&) = delete;
  ParallelFor& operator=(const ParallelFor&) = delete;

  int threads() const { return threads_; }

  /// Runs fn(task, worker) for task = 0 … count−1, worker in [0, threads()). fn must not throw
  /// (wrap its body); Run is not reentrant.
  void Run(int count, const std::function<void(int task, int worker)>& fn);

 private:
  void WorkerLoop(int worker);
  void Drain(int worker);

  int threads_ = 1;
  std::vector<std::thread> pool_;
  std::mutex mutex_;
  std::condition_variable start_, done_;
  const std::function<void(int, int)>* fn_ = nullptr;
  int count_ = 0;
  std::atomic<int> next_{0};
  int busy_ = 0;
  long generation_ = 0;
  bool quit_ = false;
};

}  // namespace bstune

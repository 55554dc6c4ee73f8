#include "bstune/sim/parallel.h"

#include <sched.h>

#include <algorithm>
#include <string>

#include "bstune/common.h"

namespace bstune {

namespace {
int g_processes_per_node = 1;

// The cores this process may run on: its affinity mask (a launcher's binding, taskset, a
// cpuset), else the hardware's count.
int AvailableCores() {
  const int hardware = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof(set), &set) == 0) {
    const int n = CPU_COUNT(&set);
    if (n > 0) return std::min(n, hardware);
  }
  return hardware;
}
}  // namespace

void SetProcessesPerNode(int processes) { g_processes_per_node = std::max(1, processes); }

int ResolveThreads(int requested) {
  if (requested < 0 || requested > kMaxThreads) {
    throw ConfigError(
        "", "threads",
        std::to_string(requested) + " is outside 0 (all cores) … " + std::to_string(kMaxThreads));
  }
  if (requested == 0) {
    int cores = AvailableCores();
    if (g_processes_per_node > 1) {
      // Ranks bound to their cores see their share already; unbound ones divide the node.
      const int hardware = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
      cores = std::min(cores, std::max(1, hardware / g_processes_per_node));
    }
    return std::clamp(cores, 1, kMaxThreads);
  }
  return requested;
}

ParallelFor::ParallelFor(int threads) {
  threads_ = ResolveThreads(threads);
  for (int w = 1; w < threads_; ++w) pool_.emplace_back([this, w] { WorkerLoop(w); });
}

ParallelFor::~ParallelFor() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    quit_ = true;
  }
  start_.notify_all();
  for (std::thread& t : pool_) t.join();
}

void ParallelFor::Drain(int worker) {
  for (int task = next_.fetch_add(1); task < count_; task = next_.fetch_add(1)) {
    (*fn_)(task, worker);
  }
}

void ParallelFor::WorkerLoop(int worker) {
  long seen = 0;
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      start_.wait(lock, [&] { return quit_ || generation_ != seen; });
      if (quit_) return;
      seen = generation_;
    }
    Drain(worker);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (--busy_ == 0) done_.notify_one();
    }
  }
}

void ParallelFor::Run(int count, const std::function<void(int task, int worker)>& fn) {
  if (count <= 0) return;
  if (threads_ == 1 || count == 1) {
    for (int task = 0; task < count; ++task) fn(task, 0);
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    fn_ = &fn;
    count_ = count;
    next_.store(0);
    busy_ = threads_ - 1;
    ++generation_;
  }
  start_.notify_all();
  Drain(0);
  std::unique_lock<std::mutex> lock(mutex_);
  done_.wait(lock, [&] { return busy_ == 0; });
  fn_ = nullptr;
}

}  // namespace bstune

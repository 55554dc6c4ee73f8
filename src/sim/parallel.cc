#include "bstune/sim/parallel.h"

#include <algorithm>

namespace bstune {

ParallelFor::ParallelFor(int threads) {
  if (threads <= 0) threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  threads_ = threads;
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

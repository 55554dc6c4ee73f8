#include "bstune/sim/team.h"

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace bstune {

void Team::Map(int chunks, int threads, const ComputeFn& compute, const DeliverFn& deliver) {
  if (chunks <= 0) return;
  const int n = std::clamp(threads, 1, chunks);
  std::atomic<int> next{0};
  std::mutex mutex;
  std::exception_ptr error;
  auto work = [&](int worker) {
    std::string out;
    for (int c = next.fetch_add(1); c < chunks; c = next.fetch_add(1)) {
      out.clear();
      try {
        compute(c, worker, &out);
        const std::lock_guard<std::mutex> lock(mutex);
        if (!error) deliver(c, out);
      } catch (...) {
        const std::lock_guard<std::mutex> lock(mutex);
        if (!error) error = std::current_exception();
        next.store(chunks);
        return;
      }
    }
  };
  std::vector<std::thread> pool;
  for (int w = 1; w < n; ++w) pool.emplace_back(work, w);
  work(0);
  for (std::thread& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

Team& SoloTeam() {
  static Team team;
  return team;
}

}  // namespace bstune

#include "bstune/sim/team.h"

#include <algorithm>
#include <thread>
#include <utility>
#include <vector>

namespace bstune {

void ComputeChunks(std::atomic<int>* next, int chunks, int worker, const Team::ComputeFn& compute,
                   std::mutex* mutex, std::exception_ptr* error,
                   const std::function<void(int chunk, std::string&& bytes)>& done) {
  for (int c = next->fetch_add(1); c < chunks; c = next->fetch_add(1)) {
    std::string out;
    try {
      compute(c, worker, &out);
      const std::lock_guard<std::mutex> lock(*mutex);
      if (!*error) done(c, std::move(out));
    } catch (...) {
      const std::lock_guard<std::mutex> lock(*mutex);
      if (!*error) *error = std::current_exception();
      next->store(chunks);
      return;
    }
  }
}

void Team::Map(int chunks, int threads, const ComputeFn& compute, const DeliverFn& deliver) {
  if (chunks <= 0) return;
  const int n = std::clamp(threads, 1, chunks);
  std::atomic<int> next{0};
  std::mutex mutex;
  std::exception_ptr error;
  auto work = [&](int worker) {
    ComputeChunks(&next, chunks, worker, compute, &mutex, &error,
                  [&](int c, std::string&& bytes) { deliver(c, bytes); });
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

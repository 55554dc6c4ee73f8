// The record of an adaptive continuous run on a second thread (RunOptions::record_beside).
//
// The integrator hands items over (the simulator's: each accepted step that has samples, with
// its dense output) through a ring of slots and steps on; the recorder takes them in order and
// records their samples as the record in line would (the same functions of the same values, so
// the same bits). What one side writes lies on cache lines that the other does not read but at
// the hand-over: a slot is whole lines, the integrator's right-hand-side counts at the hand-overs
// lie apart from the slots, each side publishes its count every kBatch items and reads the
// other's only when it has run out, and each side's own data is apart. A side that has run out
// spins for up to kSpin, then sleeps on the atomic: a futex, for the counts are ints, and every
// store that may have a sleeper is sequentially consistent, so that the waker's check for
// sleepers cannot pass the store (as it may pass a release store on x86) while the sleeper
// misses it. The first item the recorder refuses stops the integrator at its next hand-over;
// Finish() says which one, and the count at its hand-over, so that the run can end as the record
// in line would have ended it.
#pragma once

#include <pthread.h>
#include <sched.h>

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <system_error>
#include <thread>

namespace bstune::internal {

class RecordBeside {
 public:
  static constexpr int kBatch = 4;
  /// The items a run may hand over (the counts' done flag is bit 30).
  static constexpr int kMaxItems = (1 << 30) - 1;

  /// The doubles a ring of `slots` items of at most m doubles takes (with room to align it).
  static size_t RingDoubles(size_t m, int slots) {
    return static_cast<size_t>(slots) * (Stride(m) + 1) + 8;
  }

  /// A ring of `slots` ≥ 2 × kBatch items of at most m doubles in `storage`, which has
  /// RingDoubles(m, slots) doubles. (A ring that the caches hold is faster than a longer one: the
  /// integrator's writes to a slot then find its line near.)
  RecordBeside(size_t m, int slots, double* storage) {
    double* aligned = storage;
    while (reinterpret_cast<uintptr_t>(aligned) % 64 != 0) ++aligned;
    for (Own* own : {&producer_, &consumer_}) {
      own->m = m;
      own->stride = Stride(m);
      own->slots = slots;
      own->ring = aligned;
      own->counts = aligned + static_cast<size_t>(slots) * own->stride;
    }
  }
  RecordBeside(const RecordBeside&) = delete;
  RecordBeside& operator=(const RecordBeside&) = delete;
  ~RecordBeside() {
    if (thread_.joinable()) {
      long unused = 0;
      Finish(&unused);
    }
  }

  /// Starts the recorder, which calls record(k, item) for k = 1, 2, … in order (false: refused;
  /// it records no more). False when no thread can be had.
  template <class Record>
  bool Start(Record record) {
    try {
      thread_ = std::thread([this, record] {
        pthread_setname_np(pthread_self(), "bstune record");  // as top and perf show it
        Consume(record);
      });
      AwayFromThisCpu(thread_.native_handle());
    } catch (const std::system_error&) {
      return false;
    }
    return true;
  }

  /// Hands item k (1 at the first call, then the next), its first n ≤ m doubles, over with the
  /// integrator's count of right-hand sides so far; false once the recorder has refused one.
  bool Push(int k, const double* item, size_t n, long rhs_evaluations) {
    Own& own = producer_;
    if (k - own.known >= own.slots) {
      Publish(k);  // what the recorder waits for
      own.known = SpinThenWait(consumed_.count, [&](int c) { return k - c < own.slots; });
    }
    if (refused_.item.load(std::memory_order_relaxed) >= 0) return false;
    double* to = own.Slot(k);
    size_t i = 0;
    for (; i + 8 <= n; i += 8) std::memcpy(to + i, item + i, 64);  // whole lines, inlined
    for (; i < n; ++i) to[i] = item[i];
    own.counts[k % own.slots] = static_cast<double>(rhs_evaluations);  // exact below 2⁵³
    own.handed = k + 1;
    if (own.handed % kBatch == 0) Publish(own.handed);
    return true;
  }

  /// No more items: waits for the recorder. The item it refused (−1: none) and, for it, the count
  /// handed over with it.
  int Finish(long* rhs_at_refusal) {
    Publish(producer_.handed | kDone);
    thread_.join();
    const int refused = refused_.item.load(std::memory_order_acquire);
    // The integrator stops writing slots below refused + slots, so this one is still its own.
    *rhs_at_refusal =
        refused >= 0 ? static_cast<long>(producer_.counts[refused % producer_.slots]) : 0;
    return refused;
  }

 private:
  static constexpr int kDone = 1 << 30;
  static constexpr std::chrono::microseconds kSpin{2000};
  static size_t Stride(size_t m) { return (m + 7) / 8 * 8; }  // whole cache lines
  struct alignas(64) Count {
    std::atomic<int> count{1};
  };
  // What one side reads and writes alone.
  struct alignas(64) Own {
    size_t m = 0, stride = 0;
    int slots = 0;
    double* ring = nullptr;
    double* counts = nullptr;  // the integrator's: its count at each slot's hand-over
    int handed = 1;            // the integrator's: items handed over
    int known = 1;             // the integrator's: its last look at the items recorded
    double* Slot(int k) const { return ring + static_cast<size_t>(k % slots) * stride; }
  };
  struct alignas(64) Refused {
    std::atomic<int> item{-1};
  };

  // A new thread may wait for this one's time slice on this core, milliseconds in some VMs,
  // before the kernel moves it: it is sent to the others at once (where the process may run on
  // another; a spinning recorder then never shares the integrator's core).
  static void AwayFromThisCpu(pthread_t thread) {
    const int cpu = sched_getcpu();
    cpu_set_t allowed;
    if (cpu < 0 || sched_getaffinity(0, sizeof allowed, &allowed) != 0) return;
    CPU_CLR(cpu, &allowed);
    if (CPU_COUNT(&allowed) > 0) pthread_setaffinity_np(thread, sizeof allowed, &allowed);
  }

  void Publish(int produced) {
    produced_.count.store(produced, std::memory_order_seq_cst);
    produced_.count.notify_one();
  }

  // Until ready(a): spinning for up to kSpin (an item is some µs away, and waking a sleeper takes
  // as long or, in a VM, longer), then asleep on the atomic.
  template <class Ready>
  static int SpinThenWait(const std::atomic<int>& a, const Ready& ready) {
    int v = a.load(std::memory_order_acquire);
    if (ready(v)) return v;
    const auto until = std::chrono::steady_clock::now() + kSpin;
    for (int i = 1;; ++i) {
      v = a.load(std::memory_order_acquire);
      if (ready(v)) return v;
      if (i % 64 == 0 && std::chrono::steady_clock::now() > until) break;
    }
    for (;;) {
      a.wait(v, std::memory_order_acquire);
      v = a.load(std::memory_order_acquire);
      if (ready(v)) return v;
    }
  }

  template <class Record>
  void Consume(const Record& record) {
    const Own& own = consumer_;
    int available = 1;
    bool done = false;
    for (int k = 1;; ++k) {
      if (k >= available) {
        if (done) return;  // every item handed over is recorded
        consumed_.count.store(k, std::memory_order_seq_cst);
        consumed_.count.notify_one();
        const int p = SpinThenWait(produced_.count,
                                   [&](int v) { return (v & ~kDone) > k || (v & kDone) != 0; });
        available = p & ~kDone;
        done = (p & kDone) != 0;
        if (k >= available) return;
      }
      // The lines come from the other core's cache: asked for early.
      if (k + 1 < available) __builtin_prefetch(own.Slot(k + 1));
      if (!record(k, static_cast<const double*>(own.Slot(k)))) {
        refused_.item.store(k, std::memory_order_release);
        consumed_.count.store(kDone, std::memory_order_seq_cst);  // the integrator waits no more
        consumed_.count.notify_one();
        return;
      }
      if ((k + 1) % kBatch == 0) {
        consumed_.count.store(k + 1, std::memory_order_seq_cst);
        consumed_.count.notify_one();  // the integrator may be asleep on a full ring
      }
    }
  }

  Own producer_;
  Own consumer_;
  Count produced_;  // items handed over (k < count), | kDone at the end
  Count consumed_;  // items recorded; kDone once one is refused
  Refused refused_;
  std::thread thread_;
};

}  // namespace bstune::internal

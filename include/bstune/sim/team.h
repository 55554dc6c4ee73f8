// The processes of one job: this process alone (SoloTeam), or the ranks of an MPI job
// (dist/mpi_team.h). Every rank runs the same command on the same files; the runs are spread by
// Map and their results reach every rank through the leader (rank 0), so the driver (NLopt, the
// bench's bookkeeping) sees the same numbers on each. Only the leader writes and prints. Every
// call is collective: each rank makes the same calls in the same order (docs/cluster.md).
#pragma once

#include <atomic>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <string_view>

namespace bstune {

class Team {
 public:
  virtual ~Team() = default;
  virtual int rank() const { return 0; }
  virtual int size() const { return 1; }
  bool leader() const { return rank() == 0; }

  using ComputeFn = std::function<void(int chunk, int worker, std::string* out)>;
  using DeliverFn = std::function<void(int chunk, std::string_view bytes)>;

  /// Computes chunks 0 … chunks−1 over every rank's `threads` compute threads, handed out
  /// dynamically (a rank asks for the next chunk when one of its threads is free).
  /// compute(chunk, worker, out) runs on some rank's thread `worker` ∈ [0, threads) and appends
  /// the chunk's results to *out; deliver(chunk, bytes) runs on the leader alone, on the calling
  /// thread, once per chunk, in the order the chunks complete. Neither may throw past its own
  /// rank's Map: an exception is rethrown from Map on that rank (under MPI, the job then ends
  /// with its message). SoloTeam runs everything here, delivering each chunk as it completes
  /// (under a lock).
  virtual void Map(int chunks, int threads, const ComputeFn& compute, const DeliverFn& deliver);

  /// The leader's bytes to every rank (*bytes is replaced on the others).
  virtual void Broadcast(std::string* bytes) { (void)bytes; }

  /// The leader's flag, on every rank.
  bool Agree(bool leader_value) {
    if (size() == 1) return leader_value;
    std::string b(1, leader_value ? '1' : '0');
    Broadcast(&b);
    return b == "1";
  }

  /// Every rank waits here for every other (without spinning a core while it waits).
  virtual void Barrier() {}

  /// Point to point, within one collective step that both ranks take: Send queues `bytes` for
  /// rank `to` and returns at once; Receive(from) returns the next bytes `from` sent this rank,
  /// in the order it sent them; FinishSends waits until everything sent has left. (Sent in
  /// small pieces, so that they leave while the sender computes.)
  virtual void Send(int to, std::string bytes) {
    (void)to;
    (void)bytes;
    throw std::logic_error("a team of one process has no other rank to send to");
  }
  virtual std::string Receive(int from) {
    (void)from;
    throw std::logic_error("a team of one process has no other rank to receive from");
  }
  virtual void FinishSends() {}

  /// Every rank's bytes, concatenated in rank order, on every rank.
  virtual std::string AllGather(const std::string& mine) { return mine; }

  /// The ranks of each `color` as a team of their own (ranked as here; the lowest is its leader).
  virtual std::unique_ptr<Team> Split(int color) {
    (void)color;
    return std::make_unique<Team>();
  }
};

/// This process alone.
Team& SoloTeam();

/// The loop of one compute thread of a Map: takes chunks from *next until `chunks`, computes
/// each and hands its bytes to done(chunk, bytes) under *mutex. The first exception (of compute
/// or done) is kept in *error and moves *next past the end, which ends every thread's loop.
void ComputeChunks(std::atomic<int>* next, int chunks, int worker, const Team::ComputeFn& compute,
                   std::mutex* mutex, std::exception_ptr* error,
                   const std::function<void(int chunk, std::string&& bytes)>& done);

}  // namespace bstune

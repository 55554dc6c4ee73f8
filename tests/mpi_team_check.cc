// A check of the MPI Team's collective calls, run under `mpirun -np N` by tests/cli_test.cc
// (Mpi.TheTeamsCollectiveCallsHoldUnderMpirun): many Maps back to back (a follower that finishes
// one asks for the next one's chunks before the leader has finished it), chunks of uneven
// duration on several threads, every chunk delivered once with its own bytes; AllGather and
// Broadcast of uneven sizes; Split into groups that Map on their own. Prints "ok" on the
// leader and exits 0, or names the first failure and exits 1.
#include <atomic>
#include <chrono>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "bstune/dist/mpi_team.h"

namespace {

int g_failures = 0;

void Expect(bool ok, const std::string& what) {
  if (!ok && g_failures++ == 0) std::fprintf(stderr, "mpi_team_check: %s\n", what.c_str());
}

std::string Payload(int chunk) {
  return std::string(static_cast<size_t>(chunk % 97), 'a' + chunk % 26);
}

void CheckMap(bstune::Team& team, int round) {
  const int chunks = 1 + (round * 37) % 200;
  std::vector<int> seen(static_cast<size_t>(chunks), 0);
  team.Map(
      chunks, 1 + round % 3,
      [&](int chunk, int worker, std::string* out) {
        if (chunk % 7 == team.rank() % 7) {
          std::this_thread::sleep_for(std::chrono::microseconds(50 * (chunk % 5)));
        }
        *out = Payload(chunk) + "|" + std::to_string(worker < 3);
      },
      [&](int chunk, std::string_view bytes) {
        Expect(team.leader(), "deliver on a follower");
        Expect(chunk >= 0 && chunk < chunks, "a chunk out of range");
        if (chunk < 0 || chunk >= chunks) return;
        ++seen[static_cast<size_t>(chunk)];
        Expect(bytes == Payload(chunk) + "|1", "chunk " + std::to_string(chunk) + " of round " +
                                                   std::to_string(round) + ": its bytes");
      });
  if (team.leader()) {
    for (int c = 0; c < chunks; ++c) {
      Expect(seen[static_cast<size_t>(c)] == 1,
             "round " + std::to_string(round) + ": chunk " + std::to_string(c) + " delivered " +
                 std::to_string(seen[static_cast<size_t>(c)]) + " times");
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  bstune::Team& team = bstune::StartTeam(&argc, &argv);
  for (int round = 0; round < 200; ++round) CheckMap(team, round);
  // AllGather of uneven sizes, in rank order.
  std::string expected;
  for (int r = 0; r < team.size(); ++r)
    expected += std::string(static_cast<size_t>(r) * 3 + 1, 'A' + r);
  const std::string mine(static_cast<size_t>(team.rank()) * 3 + 1, 'A' + team.rank());
  for (int k = 0; k < 50; ++k) Expect(team.AllGather(mine) == expected, "AllGather");
  std::string b = team.leader() ? std::string(100000, 'z') : std::string("other");
  team.Broadcast(&b);
  Expect(b == std::string(100000, 'z'), "Broadcast");
  Expect(team.Agree(team.leader()), "Agree: the leader's value");
  // Groups of two ranks, each mapping on its own, then the world again.
  std::unique_ptr<bstune::Team> group = team.Split(team.rank() / 2);
  Expect(group->size() == std::min(2, team.size() - team.rank() / 2 * 2), "Split: group size");
  Expect(group->rank() == team.rank() % 2, "Split: rank in group");
  for (int round = 0; round < 20; ++round) CheckMap(*group, round);
  group.reset();
  team.Barrier();
  CheckMap(team, 7);
  // Every rank's failures to the leader.
  const std::string failed = team.AllGather(std::string(1, g_failures > 0 ? '1' : '0'));
  const bool ok = failed.find('1') == std::string::npos;
  if (team.leader()) std::printf(ok ? "ok\n" : "failed\n");
  bstune::FinishTeam();
  return ok ? 0 : 1;
}

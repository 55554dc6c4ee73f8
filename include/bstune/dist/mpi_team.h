// The team of an MPI job (Open MPI or MPICH; mpirun, mpiexec or Slurm's srun): one binary serves
// both ways. Started by a launcher (its environment names a rank) in a build with MPI
// (BSTUNE_MPI), the process joins the job's ranks; started alone, it is SoloTeam and MPI is
// never initialised.
#pragma once

#include <string>

#include "bstune/sim/team.h"

namespace bstune {

/// Whether this build has MPI (BSTUNE_MPI).
bool BuiltWithMpi();
/// Whether an MPI launcher started this process (OMPI_COMM_WORLD_SIZE, PMIX_RANK, PMI_RANK or
/// PMI_SIZE in the environment).
bool LaunchedByMpi();

/// The team this process belongs to. Call once from main, before any thread starts: under a
/// launcher in an MPI build it initialises MPI (MPI_THREAD_FUNNELED: only the calling thread
/// talks MPI) and tells ResolveThreads how many ranks share this node; otherwise SoloTeam. A
/// launcher in a build without MPI is an error (a job of N copies that would each do the whole
/// work): std::runtime_error.
Team& StartTeam(int* argc, char*** argv);

/// Ends MPI if StartTeam began it (every rank, after its last collective call).
void FinishTeam();

/// Ends every rank of the job at once with this exit code (MPI_Abort); without MPI, exits.
[[noreturn]] void AbortTeam(int code);

/// Silences this rank's stdout and stderr (a follower: the leader speaks for the job), keeping
/// its stderr for FailTeam.
void MuteFollower();

/// "bstune: error: (rank R) MESSAGE" on this rank's stderr (muted or not), then AbortTeam. A
/// failure inside a collective call (Map, Broadcast) ends the job this way at once, so that no
/// caller can catch it and leave the other ranks waiting. With `leader_first`, a follower waits
/// five seconds before it speaks: an error that every rank meets (an invalid file) is then
/// reported once, by the leader, whose abort ends the followers (on a loaded machine Open MPI
/// took more than the two seconds this was once).
[[noreturn]] void FailTeam(const std::string& message, int code, bool leader_first = false);

}  // namespace bstune

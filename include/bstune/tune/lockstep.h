// Lock-step runs: up to kLockstepLanes runs of a scenario set side by side, one SIMD lane each,
// for the linear and braked lateral plants behind plain sensors or the vehicle's sensors and
// either estimator, under the proposed controller or a baseline. Each law is its one body
// instantiated on the lanes, so a lane's result equals Simulator::Run's bit for bit, on every
// instruction set (docs/equations.md#lock-step-runs, docs/architecture.md).
#pragma once

#include <cstdint>
#include <span>
#include <string>

#include "bstune/control/controller_spec.h"
#include "bstune/sim/simulator.h"

namespace bstune {

/// Runs a batch holds (8 doubles: one AVX-512 register, two AVX2 or four SSE2 registers).
inline constexpr int kLockstepLanes = 8;

/// One run of a lock-step batch.
struct LockstepLane {
  const Simulator* simulator = nullptr;
  /// The scenario's measurement noise (a run of the cost), or none (the clean run of a case).
  bool noise = true;
  uint64_t seed = 0;  ///< overrides the scenario's noise seed when nonzero (RunOptions::seed)
  /// A noisy run's clean run: the index of a lane of the same batch (the same case without
  /// noise) whose input its noise amplification compares with; −1: none.
  int clean_lane = -1;
  /// A noisy run's noise drawn ahead (DrawnNormals of its seed, which it replays, bit for bit);
  /// null: drawn as the run goes.
  const DrawnNormals* normals = nullptr;
};

/// Why this simulator's runs cannot be lanes (empty when they can): its plant, controller model,
/// sensors, actuator or timing is outside what the lock-step kernel does.
std::string LockstepUnsupported(const Simulator& simulator);
/// Why this controller cannot run in lock-step (empty when it can).
std::string LockstepUnsupported(const ControllerSpec& spec);
/// Whether runs of `a` and `b` can share a batch: the same shape, timing, controller start,
/// metrics window and signal table.
bool LockstepCompatible(const Simulator& a, const Simulator& b);

/// The instruction sets the kernel is built for and this CPU has, widest last ("sse2", "avx2",
/// "avx512f"; "scalar" off x86-64). RunLockstep uses avx512f where there is one, else the first
/// (AVX2 measured no faster than SSE2 here: docs/performance.md).
std::span<const char* const> LockstepInstructionSets();
/// The one RunLockstep uses unless told.
const char* LockstepDefaultInstructionSet();

/// Runs 1 … kLockstepLanes lanes in lock-step with the controller `spec` (MakeController of each
/// lane's simulator must accept it; the lanes pairwise LockstepCompatible, none unsupported).
/// results[i] gets lane i's status, t_end, samples, reason and the cost's metrics: e1_max_abs,
/// e1_rms, u_integral_sq, u_rms, u_total_variation(_per_s), u_saturated_fraction, samples and,
/// for a noisy lane, noise_rms and (with a clean lane) du_rms and noise_amplification as
/// SetNoiseAmplification forms them; the other metrics are NaN. `isa` names one of
/// LockstepInstructionSets() (null: the widest). An LQR's design comes from `lqr_designs` when it
/// has it. Throws std::invalid_argument on lanes it cannot run.
void RunLockstep(std::span<const LockstepLane> lanes, const ControllerSpec& spec,
                 std::span<RunResult> results, const char* isa = nullptr,
                 LqrDesignStore* lqr_designs = nullptr);

}  // namespace bstune

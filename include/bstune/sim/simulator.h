// The closed-loop simulator: plant, sensors, controller with DOB, actuator; the cost evaluator of
// the tuner. A Simulator is a const description built once from a Scenario; all mutable data
// lives in a Workspace (MakeWorkspace allocates it, once) and Run() allocates nothing, so many
// threads run one Simulator with a Workspace each. The sampled-data loop's steps:
// docs/equations.md#the-sampled-data-loop.
#pragma once

#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "bstune/control/control_law.h"
#include "bstune/control/controller_spec.h"
#include "bstune/sim/metrics.h"
#include "bstune/sim/rng.h"
#include "bstune/sim/scenario.h"
#include "bstune/sim/trace.h"

namespace bstune {

class PrefixShare;

namespace sim_internal {
struct ContinuousScratch;
class ContinuousRun;
class SampledRun;
/// Owns a workspace's continuous-mode scratch (the integrators' and the record's, internal):
/// copied deep, null in the sampled mode.
class ContinuousScratchPtr {
 public:
  ContinuousScratchPtr();
  ~ContinuousScratchPtr();
  ContinuousScratchPtr(const ContinuousScratchPtr& other);
  ContinuousScratchPtr& operator=(const ContinuousScratchPtr& other);
  ContinuousScratchPtr(ContinuousScratchPtr&& other) noexcept;
  ContinuousScratchPtr& operator=(ContinuousScratchPtr&& other) noexcept;
  ContinuousScratch* get() const { return p_.get(); }
  ContinuousScratch& operator*() const { return *p_; }
  ContinuousScratch* operator->() const { return p_.get(); }
  void Reset(std::unique_ptr<ContinuousScratch> p);

 private:
  std::unique_ptr<ContinuousScratch> p_;
};
}  // namespace sim_internal

enum class RunStatus {
  kCompleted,
  kDiverged,  ///< state non-finite or beyond the limit, or the controller output non-finite
};
const char* ToString(RunStatus status);

struct RunOptions {
  bool record_trace = true;
  /// Measurement noise on (the scenario's) or off (a clean run for noise amplification).
  bool noise = true;
  /// Overrides the scenario's noise seed when nonzero.
  uint64_t seed = 0;
  /// If not empty: u of a clean run of the same scenario, sample by sample; the run then
  /// accumulates RMS(u − u_clean) and RMS(noise) for the noise amplification.
  std::span<const double> u_clean;
  /// If true, the run stores its u samples in Workspace::u_samples (for a later noisy run).
  bool store_u = false;
  /// Runs this controller instead of the scenario's (from MakeController(), e.g. the tuner's
  /// candidate gains); null = the scenario's. Must have been made by this simulator.
  const ControlLaw* controller = nullptr;
  /// The run's estimator scales (the candidate's, ControllerSpec::estimator); NaN: those of the
  /// scenario's controller spec, and where that has none the estimator's own.
  EstimatorScales estimator;
  /// Start at the sample where the controller switches on, from the state a run of this
  /// workspace left there (Workspace::Prefix), when that run had the same seed, noise, scales
  /// and recording; otherwise run from t = 0 and keep that state for the next run. Before its
  /// start no controller is stepped, so the prefix depends on none: the results are the same
  /// bits. Sampled mode without a trace only (ignored otherwise).
  bool reuse_prefix = false;
  /// With record_trace: the rows recorded so far, published after each and marked done when the
  /// run ends (null: none). The caller resets it before the run.
  TraceProgress* trace_progress = nullptr;
  /// Continuous mode with an adaptive integrator (dopri5, radau5): the record (the controller's
  /// outputs at each sample, the trace row, the metrics) on a second thread, which the run
  /// starts, beside the integration, which hands it each step's dense output with the samples
  /// in it. The same results, bit for bit. This run then allocates (its thread); where no thread
  /// can be had it records in line. Ignored otherwise, for runs of fewer than
  /// kMinSamplesRecordedBeside samples, and in a workspace made without a trace (which has no room
  /// for the hand-over).
  bool record_beside = false;
};

/// The shortest run whose record RunOptions::record_beside takes to a second thread.
inline constexpr int kMinSamplesRecordedBeside = 1000;
/// The steps with samples that the integration may run ahead of the record beside it.
inline constexpr int kRecordBesideSteps = 1024;

struct RunResult {
  RunStatus status = RunStatus::kCompleted;
  /// Time reached: the duration, or the last finite sample before divergence [s].
  double t_end = 0.0;
  int samples = 0;  ///< controller samples taken
  /// Why the run stopped early (a static string; empty if completed). The run diverged between
  /// t_end and t_end + T.
  const char* reason = "";
  /// The plant's own account of why it failed (Plant::RunSession::Failure: an FMU's status and
  /// log), empty otherwise.
  std::string plant_failure;
  Metrics metrics;
  /// The continuous mode's closed-loop right-hand sides evaluated (the integrator's and the
  /// record's); 0 in the sampled mode.
  long rhs_evaluations = 0;
  /// Whether it started at its controller's start from the workspace's prefix
  /// (RunOptions::reuse_prefix).
  bool resumed = false;
};

/// The most plant RK4 steps (controller samples × sub-steps, summed over runs) that one unit of
/// a command's work may take — a `simulate` run, one tuning evaluation, a `bench` sweep — unless
/// the user gives --no-limit. 1e8 steps take about 25 s of one core of the test machine on the
/// paper's plant and 3 minutes on the truth vehicle; the pipeline's bench sweep is 5.3e7.
inline constexpr double kMaxPlantSteps = 1e8;

/// Throws ConfigError(field `what`) naming the work and the limit when `plant_steps` exceeds
/// kMaxPlantSteps.
void CheckPlantSteps(double plant_steps, const std::string& what);

/// The time-only signals of a sampled run at every time the run asks for them: the exogenous
/// signals w (with ẇ) and the reference's derivatives at each controller sample, and w at each
/// RK4 stage. They depend on neither the gains nor the plant, so the cases of a scenario set
/// that have the same signals and timing share one table (BuildScenarioSet), and a cost
/// evaluation reads them instead of evaluating the signals again: the same values, read.
struct SignalTable {
  int samples = 0, substeps = 0, num_w = 0, num_reference = 0;
  bool per_substep = false;       ///< one RK4 segment per sub-step (sensor latency)
  std::vector<double> w_sample;   ///< per sample: w (num_w), then ẇ (num_w)
  std::vector<double> reference;  ///< per sample: y_d and its derivatives (num_reference)
  std::vector<double> w_stage;    ///< per sample and sub-step: w at its 3 stage times
  size_t bytes() const {
    return (w_sample.size() + reference.size() + w_stage.size()) * sizeof(double);
  }
  bool operator==(const SignalTable& o) const = default;
};

/// The most bytes one SignalTable takes (a longer run evaluates its signals as it goes).
inline constexpr size_t kMaxSignalTableBytes = size_t{64} << 20;

/// What a scenario tells its controller (period, known limits, model speed and family, d̂(0));
/// the observer flag is the controller kind's (MakeControlLaw sets it).
ControllerOptions ControllerOptionsOf(const Scenario& scenario);

class Simulator {
 public:
  // Cache-line aligned, so workspaces side by side in a vector (one per thread or run) do not
  // share a line that their runs write (the RNG state lives in the struct).
  struct alignas(64) Workspace {
    // Layout of `state`: plant states [0, N), then in continuous mode the controller's states.
    std::vector<double> state;
    /// The continuous mode's integrator and record (internal).
    sim_internal::ContinuousScratchPtr continuous;
    std::vector<double> y_true, y_meas, y_sampled, noise;
    std::vector<double> latency_ring;  // (latency_steps + 1) × n model outputs
    std::vector<double> w, w_dot;      // the plant's exogenous signals (and derivatives)
    std::vector<double> cw, cw_dot;    // the controller's measured w (sensor model)
    std::vector<double> meas_state, meas_columns;  // sensor model state and trace values
    std::vector<double> u_samples;
    /// Per controller column of the trace (Simulator::DiagnosticColumns), the run's index into
    /// ControlOutput::diagnostics, or −1 when its law has no such signal (set at each run's start).
    std::vector<int> diagnostics;
    Rk4Scratch rk4;
    Trace trace;
    Rng rng;
    ControlLawState control;
    /// What the sampled loop carries from one sample to the next besides the vectors above and
    /// the random generator.
    struct Carried {
      double u_act = 0.0;    ///< the actuator's output (the plant's input)
      double u_given = 0.0;  ///< the actuator's (clamped) input over the last period
      double du_sq = 0.0;    ///< Σ (u − u_clean)², for the noise amplification
      long substep_index = 0;
      MeasurementModel::NoiseTally tally;
      MetricsAccumulator metrics;
    };
    /// A sampled run's state at the sample where its controller starts
    /// (RunOptions::reuse_prefix). Its vectors are sized by MakeWorkspace.
    struct Prefix {
      /// What the prefix depends on besides the simulator.
      struct Key {
        uint64_t seed = 0;
        bool noisy = false, amplification = false, store_u = false;
        uint64_t q_scale_bits = 0, r_scale_bits = 0;  ///< the estimator's scales, bit for bit
        bool operator==(const Key&) const = default;
      };
      bool valid = false;
      Key key;
      int k = 0;  ///< the controller's first sample
      std::vector<double> state, latency_ring, y_sampled, meas_state;
      Rng rng;
      Carried carried;
    } prefix;
  };

  /// Validates the scenario and builds the controller; throws ConfigError naming the field.
  explicit Simulator(Scenario scenario);

  /// This scenario's SignalTable (sampled mode; null in continuous mode or beyond
  /// kMaxSignalTableBytes).
  std::shared_ptr<const SignalTable> MakeSignalTable() const;
  /// Reads the signals from `table` (one MakeSignalTable gave for a scenario with the same
  /// signals and timing; null: evaluate them). Throws std::invalid_argument when its shape does
  /// not fit this simulator.
  void SetSignalTable(std::shared_ptr<const SignalTable> table);
  const SignalTable* signal_table() const { return signals_.get(); }
  /// Everything MakeSignalTable reads (the time signals' terms bit for bit, the timing, the
  /// reference's order, whether the sensors lag), as bytes: two simulators with the same key make
  /// the same table, so a set builds one per key (BuildScenarioSet).
  std::string SignalTableKey() const;

  const Scenario& scenario() const { return scenario_; }
  /// The scenario's controller; null when it has none (kind kNone).
  const ControlLaw* controller() const { return controller_.get(); }
  int num_samples() const { return num_samples_; }
  /// The plant's RK4 steps of one run: controller samples × sub-steps (the work bound's unit).
  double plant_steps() const {
    return static_cast<double>(num_samples_) * scenario_.timing.plant_substeps;
  }

  /// The noise seed of a run given `seed` (RunOptions::seed, LockstepLane::seed): it, or the
  /// scenario's when it is 0.
  uint64_t NoiseSeed(uint64_t seed) const { return seed != 0 ? seed : scenario_.sensors.seed; }

  /// The normals a noisy run draws, at most (MeasurementModel::NormalsPerRun, or the built-in
  /// sensors' n per sensor sample): a hint for drawing them ahead (DrawnNormals).
  size_t NormalsPerRun() const;

  /// A controller for this scenario (model, period, limits, d̂(0)) with other gains. Throws
  /// ConfigError naming the field ("controller.gains.k_s1: …") when they are invalid. Pass it to
  /// Run/Evaluate through RunOptions::controller; the Simulator is not modified.
  std::unique_ptr<ControlLaw> MakeController(const Gains& gains) const;
  /// Any controller (the proposed one or a baseline) for this scenario; null for kNone. An LQR
  /// takes its design from `lqr_designs` when it has it, and leaves it there.
  std::unique_ptr<ControlLaw> MakeController(const ControllerSpec& spec,
                                             LqrDesignStore* lqr_designs = nullptr) const;
  /// What this scenario tells its controller: ControllerOptionsOf(scenario()).
  ControllerOptions ControllerOptionsFor() const;
  /// Controller samples between two sensor samples (sample-and-hold), and the sensors' latency
  /// in plant sub-steps.
  int sensor_every() const { return sensor_every_; }
  int latency_steps() const { return latency_steps_; }

  /// Allocates a workspace for this simulator (the only allocation). Without `with_trace` no
  /// room is made for a trace (a cost evaluation), and runs then record no rows. Throws
  /// ConfigError if the trace would need more than 4 GiB.
  Workspace MakeWorkspace(bool with_trace = true) const;

  /// One closed-loop run. Allocation-free and exception-free given a workspace from
  /// MakeWorkspace() (but for RunOptions::record_beside's thread).
  RunResult Run(Workspace* ws, const RunOptions& options = {}) const;

  /// The scenario's full evaluation: a run with the scenario's noise and, when the scenario has
  /// noise, a clean run first for the noise amplification (common random numbers). With `share`
  /// (the runs of simulators whose scenarios differ only in their controller), each run starts at
  /// its controller's start from the prefix another run left in `share`, or leaves its own there.
  /// `record_beside`: the recorded run's RunOptions::record_beside.
  RunResult Evaluate(Workspace* ws, bool record_trace, uint64_t seed = 0,
                     const ControlLaw* controller = nullptr, const EstimatorScales& estimator = {},
                     PrefixShare* share = nullptr, TraceProgress* trace_progress = nullptr,
                     bool record_beside = false) const;

  /// Trace column names for this scenario (DESIGN "trace.csv", then extra columns).
  std::vector<std::string> TraceColumns() const;
  /// The trace's controller columns, asked of the controller's diagnostics by name: d1_hat,
  /// d2_hat, s1, s2, s2d, z2, e0, e2 … e_r, s2d_dot, phi1, phi2, then the scenario controller's
  /// other diagnostics (e.g. the SMC's surface s), which follow at the end of the trace.
  const std::vector<std::string>& DiagnosticColumns() const { return diagnostic_columns_; }

 private:
  friend class sim_internal::ContinuousRun;
  friend class sim_internal::SampledRun;
  struct Sample;
  RunResult RunSampled(Workspace* ws, const RunOptions& options) const;
  RunResult RunContinuous(Workspace* ws, const RunOptions& options) const;
  /// The time-only signals at sample k (time t): w and ẇ into `ws`, the reference and its
  /// derivatives into y_d — read from the signal table when there is one, else evaluated.
  void SampleSignals(int k, double t, Workspace* ws, double* y_d) const;
  void EvaluateW(double t, Workspace* ws) const;
  void EvaluateW(double t, double* w, double* w_dot) const;
  void EvaluateReference(double t, double* y) const;
  /// Maps the trace's controller columns to the run's law (Workspace::diagnostics).
  void BindDiagnostics(const ControlLaw* law, Workspace* ws) const;
  /// One controller sample into the trace (when recorded) and the metrics; both loops use it.
  void Record(const Sample& sample, bool record_trace, Workspace* ws, MetricsAccumulator* metrics,
              TraceProgress* progress) const;

  Scenario scenario_;
  std::unique_ptr<ControlLaw> controller_;  // null for a scenario without controller
  int n_ = 0;                               // model dimension
  int r_ = 0;
  int num_states_ = 0;   // plant states
  int num_samples_ = 0;  // controller samples including t = 0 and t = duration
  int latency_steps_ = 0;
  std::shared_ptr<const SignalTable> signals_;  // null: the signals are evaluated
  int sensor_every_ = 1;
  bool has_noise_ = false;
  bool has_measured_columns_ = false;  // x1_meas … in the trace
  int num_plant_columns_ = 0;          // plant state columns in the trace
  int num_extra_columns_ = 0;          // sensor-model columns in the trace
  std::vector<std::string> diagnostic_columns_;
  int num_fixed_diagnostics_ = 0;  // the DESIGN columns among them (the rest go last)
};

/// What Simulator::Evaluate's clean and noisy runs carry into their controller's start
/// (Workspace::Prefix), shared by the simulators of scenarios that differ only in their
/// controller: before the start no controller is stepped, so one's prefix is the others', bit for
/// bit (the bench's controllers on one case and seed). The caller vouches for the scenarios; a
/// run still checks the seed, noise, scales and sizes (RunOptions::reuse_prefix). Thread-safe.
class PrefixShare {
 public:
  /// Copies the kept prefix of the clean (noisy false) or noisy run into `into` when there is one
  /// of its sizes.
  bool Get(bool noisy, Simulator::Workspace::Prefix* into) const;
  /// Keeps `prefix` unless one is kept.
  void Put(bool noisy, const Simulator::Workspace::Prefix& prefix);
  /// The runs that started from a kept prefix, and all the runs Evaluate made with this share.
  long resumed() const;
  long runs() const;

 private:
  friend class Simulator;
  /// Counts a run Evaluate made with this share.
  void Count(bool resumed);
  mutable std::mutex mutex_;
  std::optional<Simulator::Workspace::Prefix> kept_[2];
  long resumed_ = 0, runs_ = 0;
};

}  // namespace bstune

// The shipped jobs as `bstune pipeline` runs them: the tuning jobs pointed at the model it
// identified, and the bench; `quick` shortens both (for tests and a first look).
#pragma once

#include <filesystem>

#include "bstune/io/bench_io.h"
#include "bstune/io/tune_io.h"

namespace bstune {

/// A shipped tuning job (tuning_dir/NAME.json) with its scenario, the plant, the controller's
/// model and every model-uncertainty axis on `model_path`. `quick`: 61 evaluations (40 global,
/// 20 local) on 4 s runs, the `model` ṡ₂d source only, without tau.
TuneJob LoadPipelineTuneJob(const std::filesystem::path& job_path,
                            const std::filesystem::path& tuning_dir,
                            const std::filesystem::path& model_path, bool quick);

/// The shipped bench job. `quick`: 9 s runs on a two-case sweep (60 and 120 km/h).
/// `behind_filter`: every controller behind the Kalman filter (`"estimator": {"type":
/// "kalman"}` in the patch) instead of the camera's kinematic observer.
BenchJob LoadPipelineBenchJob(const std::filesystem::path& bench_path, bool quick,
                              bool behind_filter = false);

}  // namespace bstune

#include "bstune/io/pipeline_io.h"

#include "json_config.h"

namespace bstune {

using io::Json;

TuneJob LoadPipelineTuneJob(const std::filesystem::path& job_path,
                            const std::filesystem::path& tuning_dir,
                            const std::filesystem::path& model_path, bool quick) {
  Json job = io::LoadJsonFile(job_path.string());
  job["scenario"] = (tuning_dir / job["scenario"].get<std::string>()).string();
  job["patch"]["plant"]["file"] = model_path.string();
  job["patch"]["model"]["file"] = model_path.string();
  for (const char* set : {"set", "validation"}) {
    for (Json& axis : job[set]["axes"]) {
      if (axis.contains("model_uncertainty")) {
        axis["model_uncertainty"]["file"] = model_path.string();
      }
    }
  }
  if (quick) {
    job["algorithm"]["global_evaluations"] = 40;
    job["algorithm"]["local_evaluations"] = 20;
    job["algorithm"]["max_time_s"] = 0;
    job["s2d_sources"] = {"model"};
    Json vars = Json::array();
    for (const Json& v : job["variables"]) {
      if (v["name"] != "tau") vars.push_back(v);
    }
    job["variables"] = vars;
    job["patch"]["timing"]["duration_s"] = 4.0;
  }
  return ParseTuneJob(job.dump(), job_path.string());
}

BenchJob LoadPipelineBenchJob(const std::filesystem::path& bench_path, bool quick,
                              bool behind_filter) {
  Json bench = io::LoadJsonFile(bench_path.string());
  if (behind_filter) bench["patch"]["estimator"] = {{"type", "kalman"}};
  if (quick) {
    bench["patch"]["timing"]["duration_s"] = 9.0;
    Json axes = Json::array();
    axes.push_back({{"name", "speed_kmh"},
                    {"set", {"plant.speed_kmh", "model.speed_kmh"}},
                    {"values", {60, 120}}});
    bench["sweep"]["axes"] = axes;
  }
  return ParseBenchJob(bench.dump(), bench_path.string());
}

}  // namespace bstune

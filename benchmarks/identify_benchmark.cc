// Identification speed against log length: noise-free logs of the linear lateral model at 100 Hz
// (δ sines, F_bs pulses), free mode, one thread; BM_IdentifyFreeBrakeLag also estimates the
// brake lag (`bstune identify`'s default) on logs whose brakes lag by 80 ms;
// BM_IdentifyFreeNoisy adds white sensor noise (δ 2e-4 rad, e₁ … e₄ 0.01 m, 0.005 m/s, 0.5 mrad,
// 1 mrad/s), so the 16 input-noise replicates run too; BM_IdentifyFreeDeclared declares δ cubic
// (no intersample choice). The log is built outside the timed loop.
#include <benchmark/benchmark.h>

#include <cmath>
#include <optional>
#include <string>

#include "bstune/identify/identify.h"
#include "bstune/io/vehicle_io.h"
#include "bstune/sim/rng.h"
#include "bstune/vehicle/vehicle.h"

namespace {

using namespace bstune;

VehicleLog SyntheticLog(double duration_s, double brake_lag_s = 0.0) {
  const VehicleParams v =
      LoadVehicle(std::string(BSTUNE_SOURCE_DIR) + "/tuning/vehicles/c_class_sedan.json");
  const double V = 80 / 3.6, h = 0.01;
  const auto c = LateralErrorCoefficients(v, V).Values();
  VehicleLog log;
  log.path = "synthetic";
  double x[4] = {0, 0, 0, 0}, applied = 0.0;
  const int n = static_cast<int>(duration_s / h) + 1;
  for (int k = 0; k < n; ++k) {
    const double t = k * h;
    log.t.push_back(t);
    log.vx.push_back(V);
    log.delta.push_back(0.01 * std::sin(2.1 * t) + 0.005 * std::sin(7.3 * t + 1));
    log.psi_dot_des.push_back(0.0);
    log.F_bs.push_back(std::sin(0.9 * t) > 0 ? 300.0 : -300.0);
    for (int i = 0; i < 4; ++i) log.e[i].push_back(x[i]);
    // Euler at 10 sub-steps is enough for a benchmark input (the estimate is not checked here).
    for (int j = 0; j < 10; ++j) {
      const double d = log.delta.back(), dt = h / 10;
      applied += brake_lag_s > 0.0 ? dt / brake_lag_s * (log.F_bs.back() - applied)
                                   : log.F_bs.back() - applied;
      const double F = applied;
      const double dx1 = c[0] * x[1] + c[1] * x[2] + c[2] * x[3] + c[6] * d;
      const double dx3 = c[3] * x[1] + c[4] * x[2] + c[5] * x[3] + c[7] * d + c[10] * F;
      x[0] += dt * x[1];
      x[1] += dt * dx1;
      x[2] += dt * x[3];
      x[3] += dt * dx3;
    }
  }
  return log;
}

// The timed loop: one free-mode identification of `log` (no offsets) per iteration.
void TimeIdentify(benchmark::State& state, const VehicleLog& log, bool estimate_brake_lag,
                  std::optional<Intersample> delta = std::nullopt) {
  IdentifyOptions o;
  o.estimate_offsets = false;
  o.estimate_brake_lag = estimate_brake_lag;
  o.intersample[0] = delta;
  for (auto _ : state) {
    IdentifiedModel m;
    IdentifySummary summary;
    Identify(o, {log}, {}, &m, &summary);
    benchmark::DoNotOptimize(m.coefficients.a22);
    state.counters["replicates"] = m.input_noise_replicates;
    state.counters["candidates"] = static_cast<double>(m.intersample_candidates.size());
  }
  state.counters["samples"] = static_cast<double>(log.size());
}

void BM_IdentifyFree(benchmark::State& state) {
  TimeIdentify(state, SyntheticLog(static_cast<double>(state.range(0))), false);
}
BENCHMARK(BM_IdentifyFree)
    ->Arg(60)
    ->Arg(150)
    ->Arg(300)
    ->Arg(600)
    ->Unit(benchmark::kSecond)
    ->Iterations(1);

// The same with δ declared (cubic): what the intersample choice of BM_IdentifyFree costs.
void BM_IdentifyFreeDeclared(benchmark::State& state) {
  TimeIdentify(state, SyntheticLog(static_cast<double>(state.range(0))), false,
               Intersample::kCubic);
}
BENCHMARK(BM_IdentifyFreeDeclared)->Arg(60)->Arg(600)->Unit(benchmark::kSecond)->Iterations(3);

void BM_IdentifyFreeBrakeLag(benchmark::State& state) {
  TimeIdentify(state, SyntheticLog(static_cast<double>(state.range(0)), 0.08), true);
}
BENCHMARK(BM_IdentifyFreeBrakeLag)->Arg(60)->Arg(600)->Unit(benchmark::kSecond)->Iterations(1);

void BM_IdentifyFreeNoisy(benchmark::State& state) {
  VehicleLog log = SyntheticLog(static_cast<double>(state.range(0)), 0.08);
  Rng rng(7);
  for (double& d : log.delta) d += 2e-4 * rng.Normal();
  const double sd[4] = {0.01, 0.005, 5e-4, 1e-3};
  for (int i = 0; i < 4; ++i) {
    for (double& e : log.e[i]) e += sd[i] * rng.Normal();
  }
  TimeIdentify(state, log, true);
}
BENCHMARK(BM_IdentifyFreeNoisy)->Arg(60)->Arg(600)->Unit(benchmark::kSecond)->Iterations(1);

}  // namespace

// Runs the paper example's controller for five seconds against its plant; exits 0 if it tracks.
#include <bstune/control/backstepping_controller.h>
#include <bstune/model/plants.h>
#include <bstune/sim/plant.h>

#include <cmath>
#include <cstdio>

int main() {
  std::shared_ptr<const bstune::CoupledModel> model = bstune::MakePaperExample81(20, 4);
  const bstune::BacksteppingController controller(*model, bstune::PaperExampleGains(), {});
  bstune::BacksteppingController::State state;
  controller.Reset(&state);
  const auto plant = bstune::MakeCoupledTruthPlant(model, {}, {});
  bstune::Rk4Scratch scratch;
  scratch.Resize(4, 0);
  double x[4] = {0.1, 0, 0, 0};
  const double y[4] = {0, 0, 0, 0};
  bstune::BacksteppingController::Output out;
  for (int k = 0; k < 5000; ++k) {
    controller.Step({k * 1e-3, x, nullptr, nullptr, y}, &state, &out);
    bstune::Rk4Segment seg;
    seg.t0 = k * 1e-3;
    seg.h = 1e-4;
    seg.steps = 10;
    seg.input.u_target = out.u;
    plant->Integrate(seg, x, &scratch);
  }
  std::printf("x1(5 s) = %g\n", x[0]);
  return std::abs(x[0]) < 1e-3 ? 0 : 1;
}

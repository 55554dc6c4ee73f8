// The README's "Using the controller in your own code": the paper example's controller in a
// 1 kHz loop against its own plant (eq. (81) with d₂ = 2, integrated here by RK4); exits 0 if it
// tracks.
#include <bstune/control/backstepping_controller.h>
#include <bstune/model/plants.h>

#include <cmath>
#include <cstdio>

int main() {
  auto model = bstune::MakePaperExample81(/*a3=*/20, /*a4=*/4);  // or your own CoupledModelT<F>
  bstune::BacksteppingController controller(*model, bstune::PaperExampleGains(),
                                            {.period_s = 1e-3, .u_min = -200, .u_max = 200});
  bstune::BacksteppingController::State state;  // all mutable data, plain and copyable
  controller.Reset(&state);
  double x[4] = {0.1, 0, 0, 0};
  const double y_d[4] = {0, 0, 0, 0};  // y_d and its derivatives up to order r + 1
  // The plant: the model with a constant disturbance on the last row.
  auto rhs = [&](const double* s, double u, double* ds) {
    double f_r, f_n, g;
    model->Evaluate(s, nullptr, 0.0, &f_r, &f_n, &g);
    ds[0] = s[1];
    ds[1] = f_r + model->VirtualInput(s);
    ds[2] = s[3];
    ds[3] = f_n + g * u + 2.0;
  };
  bstune::BacksteppingController::Output out;
  for (int k = 0; k < 5000; ++k) {
    // Every 1 ms, in the real-time task: no allocation, no exception.
    controller.Step({k * 1e-3, x, nullptr, nullptr, y_d}, &state, &out);
    const double h = 1e-4;
    for (int j = 0; j < 10; ++j) {  // the plant over the period, u held
      double k1[4], k2[4], k3[4], k4[4], t[4];
      rhs(x, out.u, k1);
      for (int i = 0; i < 4; ++i) t[i] = x[i] + 0.5 * h * k1[i];
      rhs(t, out.u, k2);
      for (int i = 0; i < 4; ++i) t[i] = x[i] + 0.5 * h * k2[i];
      rhs(t, out.u, k3);
      for (int i = 0; i < 4; ++i) t[i] = x[i] + h * k3[i];
      rhs(t, out.u, k4);
      for (int i = 0; i < 4; ++i) x[i] += h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    }
  }
  std::printf("x1(5 s) = %g, d2_hat = %g (d2 = 2)\n", x[0], out.d2_hat);
  return std::abs(x[0]) < 1e-3 && std::abs(out.d2_hat - 2.0) < 0.1 ? 0 : 1;
}

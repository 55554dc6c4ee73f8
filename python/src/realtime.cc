// The real-time objects from Python: the controller's models and BacksteppingController, with
// its plain state held beside it, stepped as a real-time task steps it.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <array>
#include <cmath>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "bindings.h"
#include "bstune/control/backstepping_controller.h"
#include "bstune/control/gains.h"
#include "bstune/control/lateral_kalman.h"
#include "bstune/io/model_io.h"
#include "bstune/io/scenario_io.h"
#include "bstune/model/plants.h"
#include "bstune/vehicle/vehicle.h"

namespace py = pybind11;

namespace bstune::python {

namespace {

// A 1-D float64 view of `a`, checked to hold `n` values (ValueError naming `what`).
py::array_t<double, py::array::c_style | py::array::forcecast> Values(const py::handle& a, size_t n,
                                                                      const char* what) {
  auto v = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  if (!v || v.ndim() != 1 || static_cast<size_t>(v.shape(0)) != n) {
    throw py::value_error(std::string(what) + ": expected " + std::to_string(n) + " numbers");
  }
  return v;
}

class PyController {
 public:
  PyController(std::shared_ptr<const CoupledModel> model, const Gains& gains, double period_s,
               double u_min, double u_max, double rate_max)
      : model_(std::move(model)), controller_(*model_, gains, [&] {
          ControllerOptions o;
          o.period_s = period_s;
          o.u_min = u_min;
          o.u_max = u_max;
          o.rate_max = rate_max;
          return o;
        }()) {
    controller_.Reset(&state_);
  }

  void Reset() { controller_.Reset(&state_); }

  py::dict Step(double t, const py::handle& x, const py::handle& w, const py::handle& w_dot,
                const py::handle& y_d) {
    const int n = model_->n(), r = model_->r(), nw = model_->num_w();
    const auto xv = Values(x, static_cast<size_t>(n), "x");
    std::vector<double> zeros_w(static_cast<size_t>(nw), 0.0), zeros_y(r + 2, 0.0);
    std::optional<py::array_t<double, py::array::c_style | py::array::forcecast>> wv, wdv, yv;
    if (!w.is_none()) wv = Values(w, static_cast<size_t>(nw), "w");
    if (!w_dot.is_none()) wdv = Values(w_dot, static_cast<size_t>(nw), "w_dot");
    if (!y_d.is_none()) yv = Values(y_d, static_cast<size_t>(r + 2), "y_d");
    ControlInput in;
    in.t = t;
    in.x = xv.data();
    in.w = wv ? wv->data() : zeros_w.data();
    in.w_dot = wdv ? wdv->data() : zeros_w.data();
    in.y_d = yv ? yv->data() : zeros_y.data();
    BacksteppingController::Output out;
    controller_.Step(in, &state_, &out);
    py::dict d;
    d["u"] = out.u;
    d["finite"] = out.finite;
    d["s1"] = out.s1;
    d["s2"] = out.s2;
    d["s2d"] = out.s2d;
    d["s2d_dot"] = out.s2d_dot;
    d["z2"] = out.z2;
    d["phi1"] = out.phi1;
    d["phi2"] = out.phi2;
    d["d1_hat"] = out.d1_hat;
    d["d2_hat"] = out.d2_hat;
    d["e"] = std::vector<double>(out.e.begin(), out.e.begin() + r + 1);
    return d;
  }

  const CoupledModel& model() const { return *model_; }

 private:
  std::shared_ptr<const CoupledModel> model_;
  BacksteppingController controller_;
  BacksteppingController::State state_;
};

LateralCoefficients CoefficientsFrom(const py::dict& c, double vx) {
  LateralCoefficients l;
  std::array<double, LateralCoefficients::kCount> v{};
  for (int i = 0; i < LateralCoefficients::kCount; ++i) {
    const char* name = LateralCoefficients::kNames[static_cast<size_t>(i)];
    if (!c.contains(name)) throw py::value_error(std::string("coefficients: no '") + name + "'");
    v[static_cast<size_t>(i)] = c[name].cast<double>();
  }
  l = LateralCoefficients::FromValues(v.data(), vx);
  return l;
}

// The filter with its plain state beside it.
class PyKalman {
 public:
  explicit PyKalman(const LateralKalmanConfig& c) : filter_(c) { filter_.Reset(&state_); }
  void Reset() { filter_.Reset(&state_); }
  py::dict Step(const py::dict& in) {
    LateralKalman::Sample s;
    for (const auto& [key, value] : in) {
      const std::string k = py::str(key);
      if (k == "speed")
        s.speed = value.cast<double>();
      else if (k == "delta")
        s.delta = value.cast<double>();
      else if (k == "psi_dot_des")
        s.psi_dot_des = value.cast<double>();
      else if (k == "yaw_rate")
        s.yaw_rate = value.cast<double>();
      else if (k == "ay")
        s.ay = value.cast<double>();
      else if (k == "kappa_rate")
        s.kappa_rate = value.cast<double>();
      else if (k == "force_cmd_prev")
        s.force_cmd_prev = value.cast<double>();
      else if (k == "e1_frame")
        s.e1_frame = value.cast<double>();
      else if (k == "e3_frame")
        s.e3_frame = value.cast<double>();
      else if (k == "capture")
        s.capture = value.cast<bool>();
      else if (k == "deliver")
        s.deliver = value.cast<bool>();
      else if (k == "frame_valid")
        s.frame_valid = value.cast<bool>();
      else
        throw py::value_error("LateralKalman.step: no input '" + k + "'");
    }
    LateralKalman::Estimate e;
    filter_.Step(s, &state_, &e);
    py::dict d;
    d["x"] = std::vector<double>(e.x.begin(), e.x.end());
    d["delta"] = e.delta;
    d["delta_dot"] = e.delta_dot;
    d["psi_ddot_des"] = e.psi_ddot_des;
    return d;
  }

 private:
  LateralKalman filter_;
  LateralKalman::State state_;
};

LateralKalmanConfig KalmanConfig(const LateralCoefficients& c, const py::dict& options) {
  LateralKalmanConfig k;
  k.model = c;
  // The "estimator" block's numbers by name (the int and bool ones below).
  const std::pair<const char*, double*> numbers[] = {{"brake_lag_s", &k.brake_lag_s},
                                                     {"period_s", &k.period_s},
                                                     {"yaw_rate_std", &k.yaw_rate_std},
                                                     {"ay_std", &k.ay_std},
                                                     {"e1_frame_std", &k.e1_frame_std},
                                                     {"e3_frame_std", &k.e3_frame_std},
                                                     {"steering_std", &k.steering_std},
                                                     {"d1_std", &k.d1_std},
                                                     {"d2_std", &k.d2_std},
                                                     {"force_std", &k.force_std},
                                                     {"steering_accel_std", &k.steering_accel_std},
                                                     {"q_scale", &k.q_scale},
                                                     {"r_scale", &k.r_scale},
                                                     {"speed_filter_s", &k.speed_filter_s}};
  for (const auto& [key, value] : options) {
    const std::string n = py::str(key);
    bool known = false;
    for (const auto& [name, field] : numbers) {
      if (n == name) *field = value.cast<double>(), known = true;
    }
    if (n == "frame_every") k.frame_every = value.cast<int>(), known = true;
    if (n == "frame_latency") k.frame_latency = value.cast<int>(), known = true;
    if (n == "follow_speed") k.follow_speed = value.cast<bool>(), known = true;
    if (!known) throw py::value_error("LateralKalman: no option '" + n + "'");
  }
  k.Validate();
  return k;
}

}  // namespace

void RegisterRealtime(py::module_& m) {
  py::class_<CoupledModel, std::shared_ptr<CoupledModel>>(m, "Model",
                                                          "A controller's model in the paper's "
                                                          "coupled normal form (n, r, num_w).")
      .def_property_readonly("n", &CoupledModel::n)
      .def_property_readonly("r", &CoupledModel::r)
      .def_property_readonly("num_w", &CoupledModel::num_w)
      .def("describe", &CoupledModel::Describe)
      .def("__repr__", [](const CoupledModel& c) { return "<bstune.Model " + c.Describe() + ">"; })
      .def(
          "evaluate",
          [](const CoupledModel& c, const py::handle& x, const py::handle& w, double t) {
            const auto xv = Values(x, static_cast<size_t>(c.n()), "x");
            std::vector<double> wz(static_cast<size_t>(c.num_w()), 0.0);
            std::optional<py::array_t<double, py::array::c_style | py::array::forcecast>> wv;
            if (!w.is_none()) wv = Values(w, static_cast<size_t>(c.num_w()), "w");
            double f_r = 0, f_n = 0, g = 0;
            c.Evaluate(xv.data(), wv ? wv->data() : wz.data(), t, &f_r, &f_n, &g);
            return py::make_tuple(f_r, f_n, g);
          },
          py::arg("x"), py::arg("w") = py::none(), py::arg("t") = 0.0,
          "(f_r, f_n, g) at (x, w, t).");
  m.def(
      "_paper_example_81",
      [](double a3, double a4) {
        return std::shared_ptr<CoupledModel>(MakePaperExample81(a3, a4));
      },
      py::arg("a3") = 20.0, py::arg("a4") = 4.0);
  m.def(
      "_lateral_model",
      [](const py::dict& c, double vx) {
        return std::shared_ptr<CoupledModel>(MakeLateralErrorModel(CoefficientsFrom(c, vx)));
      },
      py::arg("coefficients"), py::arg("vx"));
  m.def(
      "_lateral_model_file",
      [](const std::string& path, double vx) {
        const ModelFile f = LoadModelFile(path);
        return std::shared_ptr<CoupledModel>(
            MakeLateralErrorModel(std::isfinite(vx) ? f.AtSpeed(vx) : f.coefficients));
      },
      py::arg("path"), py::arg("vx"));
  m.def(
      "_gains",
      [](const std::string& text, const std::string& origin) {
        return GainsToJson(text.empty() ? PaperExampleGains() : ParseGains(text, origin));
      },
      "GAINS.json's gains block as checked JSON text (empty text: the paper's gains).");
  py::class_<PyKalman>(m, "_LateralKalman")
      .def(py::init([](const py::dict& c, double vx, const std::string& path, const py::dict& o) {
             LateralCoefficients coefficients;
             if (!path.empty()) {
               const ModelFile f = LoadModelFile(path);
               coefficients = std::isfinite(vx) ? f.AtSpeed(vx) : f.coefficients;
             } else {
               coefficients = CoefficientsFrom(c, vx);
             }
             return std::make_unique<PyKalman>(KalmanConfig(coefficients, o));
           }),
           py::arg("coefficients"), py::arg("vx"), py::arg("path"), py::arg("options"))
      .def("reset", &PyKalman::Reset)
      .def("step", &PyKalman::Step, py::arg("sample"));
  py::class_<PyController>(m, "_Controller")
      .def(py::init([](std::shared_ptr<CoupledModel> model, const std::string& gains_text,
                       double period_s, double u_min, double u_max, double rate_max) {
             const Gains g =
                 gains_text.empty() ? PaperExampleGains() : ParseGains(gains_text, "gains");
             return std::make_unique<PyController>(std::move(model), g, period_s, u_min, u_max,
                                                   rate_max);
           }),
           py::arg("model"), py::arg("gains_text"), py::arg("period_s"), py::arg("u_min"),
           py::arg("u_max"), py::arg("rate_max"))
      .def("reset", &PyController::Reset)
      .def("step", &PyController::Step, py::arg("t"), py::arg("x"), py::arg("w") = py::none(),
           py::arg("w_dot") = py::none(), py::arg("y_d") = py::none());
}

}  // namespace bstune::python

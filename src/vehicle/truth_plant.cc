#include "bstune/vehicle/truth_plant.h"

#include <cmath>
#include <limits>

namespace bstune {

namespace {
constexpr double kGravity = 9.81;  // [m/s²]
}  // namespace

VehicleTruthPlant::VehicleTruthPlant(VehicleParams vehicle, RoadConfig road, DriverConfig driver)
    : vehicle_(std::move(vehicle)), road_(std::move(road)), driver_(driver) {
  if (!std::isfinite(driver_.k_e1) || !std::isfinite(driver_.k_e3) ||
      !std::isfinite(driver_.target_speed_mps) || driver_.target_speed_mps < 0.0 ||
      !std::isfinite(driver_.speed_gain) || driver_.speed_gain < 0.0) {
    throw ConfigError("", "driver", "gains and target speed must be finite and >= 0");
  }
  vehicle_.Validate();
  if (!std::isfinite(road_.mu_scale) || road_.mu_scale <= 0.0) {
    throw ConfigError("", "road.mu_scale", "must be finite and > 0");
  }
  for (double* side : {&road_.mu_scale_left, &road_.mu_scale_right}) {
    if (std::isnan(*side)) *side = road_.mu_scale;
    if (!std::isfinite(*side) || *side <= 0.0) {
      throw ConfigError("",
                        side == &road_.mu_scale_left ? "road.mu_scale_left" : "road.mu_scale_right",
                        "must be finite and > 0");
    }
  }
  if (std::isnan(driver_.steering_fails_s)) {
    throw ConfigError("", "driver.steering_fails_s", "must be a time [s] (absent: never)");
  }
  const VehicleParams& v = vehicle_;
  drive_axle_ = v.drive == "front" ? 0 : v.drive == "rear" ? 1 : -1;
  static_fz_[0] = v.m * kGravity * v.lr / v.L() / 2.0;
  static_fz_[1] = v.m * kGravity * v.lf / v.L() / 2.0;
  // Per-axle cornering stiffness C = Σ B_y C_y D = B_y C_y μ F_z,axle at the static load; a road
  // with μ scaled keeps the stiffness (B ∝ 1/μ) and lowers the peak (each side its own μ).
  const double C_axle[2] = {v.Cf, v.Cr};
  for (int i = 0; i < 4; ++i) {
    const int a = i / 2;
    const double mu = v.tyre.mu * (i % 2 == 0 ? road_.mu_scale_left : road_.mu_scale_right);
    MagicFormulaTyre& t = tyres_[i];
    t.mu = mu;
    t.C_y = v.tyre.C_y;
    t.E_y = v.tyre.E_y;
    t.C_x = v.tyre.C_x;
    t.E_x = v.tyre.E_x;
    t.B_y = C_axle[a] / (t.C_y * mu * 2.0 * static_fz_[a]);
    t.B_x = v.tyre.slip_stiffness_per_load / (t.C_x * mu);
  }
}

void VehicleTruthPlant::InitialState(double vx, double* x) const {
  for (int i = 0; i < kNumStates; ++i) x[i] = 0.0;
  x[kVx] = vx;
  for (int i = 0; i < 4; ++i) x[kOmega0 + i] = vx / vehicle_.wheel_radius;
}

template <bool kWithForces>
void VehicleTruthPlant::Rhs(double t, const double* x, double u, const double* w, double* x_dot,
                            Forces* f) const {
  const VehicleParams& v = vehicle_;
  const double vx = x[kVx], vy = x[kVy], r = x[kR];
  const double delta = x[kDelta];
  const double bank = road_.bank.empty() ? 0.0 : road_.bank.Value(t);
  const double crosswind = road_.crosswind.empty() ? 0.0 : road_.crosswind.Value(t);
  const double kappa_road = road_.curvature.empty() ? 0.0 : road_.curvature.Value(x[kS]);
  const double R = v.wheel_radius;

  // Loads: static (on a banked road, cos φ) plus longitudinal and lateral transfer from the
  // lagged accelerations.
  const double L = v.L();
  const double ax = x[kAx], ay = x[kAy];
  // Without a bank, cos 0 = 1 and sin 0 = 0 exactly: the same values without the calls.
  const bool banked = !road_.bank.empty();
  const double weight = banked ? v.m * kGravity * std::cos(bank) : v.m * kGravity;
  const double axle_fz[2] = {weight * v.lr / L - v.m * ax * v.h_cg / L,
                             weight * v.lf / L + v.m * ax * v.h_cg / L};
  const double shift[2] = {v.roll_stiffness_front * v.m * ay * v.h_cg / v.tw,
                           (1.0 - v.roll_stiffness_front) * v.m * ay * v.h_cg / v.tw};
  const double px[4] = {v.lf, v.lf, -v.lr, -v.lr};
  const double py[4] = {0.5 * v.tw, -0.5 * v.tw, 0.5 * v.tw, -0.5 * v.tw};

  // Drive torque compensating drag and rolling resistance; differential brake commands.
  const double drag = 0.5 * v.rho_air * v.CdA * vx * std::abs(vx);
  double drive_total = R * (drag + v.rolling_resistance * weight);
  if (driver_.target_speed_mps > 0.0) {
    drive_total += R * v.m * driver_.speed_gain * (driver_.target_speed_mps - vx);
  }
  double drive[4] = {0, 0, 0, 0};
  if (drive_axle_ >= 0) drive[2 * drive_axle_] = drive[2 * drive_axle_ + 1] = 0.5 * drive_total;
  double brake_cmd[4] = {0, 0, 0, 0};
  const double side_torque = std::abs(u) * R;
  const int side = u > 0.0 ? 0 : 1;  // 0 left, 1 right
  brake_cmd[side] = v.brake_front_share * side_torque;
  brake_cmd[2 + side] = (1.0 - v.brake_front_share) * side_torque;
  if (!driver_.brake_decel.empty()) {  // the driver's braking, equal left and right
    const double total = v.m * std::max(0.0, driver_.brake_decel.Value(t)) * R;
    for (int i = 0; i < 4; ++i) {
      brake_cmd[i] += 0.5 * (i < 2 ? v.brake_front_share : 1.0 - v.brake_front_share) * total;
    }
  }
  for (double& b : brake_cmd) b = std::min(v.brake_torque_max, b);

  double sum_fx = -drag, sum_fy = banked ? -v.m * kGravity * std::sin(bank) + crosswind : crosswind;
  double mz = crosswind * road_.crosswind_arm_m;
  const double cd = std::cos(delta), sd = std::sin(delta);
  for (int i = 0; i < 4; ++i) {
    const int axle = i / 2;
    const double fz =
        std::max(0.0, 0.5 * axle_fz[axle] + (i % 2 == 0 ? -shift[axle] : shift[axle]));
    const double c = axle == 0 ? cd : 1.0, s = axle == 0 ? sd : 0.0;
    const double vwx = vx - r * py[i];
    const double vwy = vy + r * px[i];
    const double v_long = vwx * c + vwy * s;
    const double v_lat = -vwx * s + vwy * c;
    const double abs_long = std::abs(v_long);
    const double tan_alpha = MagicFormulaTyre::TanSlipAngle(v_lat, abs_long);
    const double omega = x[kOmega0 + i];
    const double kappa = (omega * R - v_long) / std::max(abs_long, 0.5);
    double fx, fy;
    tyres_[i].ForcesFromTan(kappa, tan_alpha, fz, &fx, &fy);
    const double fxb = fx * c - fy * s;
    const double fyb = fx * s + fy * c;
    sum_fx += fxb;
    sum_fy += fyb;
    mz += px[i] * fyb - py[i] * fxb;
    // Wheel spin: drive, brake and rolling-resistance torques against the tyre's force.
    // tanh is ±1 exactly from |ω| = 22 on (glibc's own branch): the call only below.
    const double spin = std::abs(omega) >= 22.0 ? std::copysign(1.0, omega) : std::tanh(omega);
    const double resist = (x[kBrake0 + i] + v.rolling_resistance * fz * R) * spin;
    x_dot[kOmega0 + i] = (drive[i] - resist - R * fx) / v.wheel_inertia;
    x_dot[kBrake0 + i] = (brake_cmd[i] - x[kBrake0 + i]) / v.brake_lag_s;
    if constexpr (kWithForces) {
      f->Fz[i] = fz;
      f->Fx[i] = fx;
      f->Fy[i] = fy;
      f->kappa[i] = kappa;
      f->alpha[i] = -std::atan2(v_lat, abs_long);
    }
  }
  if constexpr (kWithForces) {
    f->sum_Fx = sum_fx;
    f->sum_Fy = sum_fy;
    f->Mz = mz;
  }
  const double psi = x[kPsi];
  x_dot[kX] = vx * std::cos(psi) - vy * std::sin(psi);
  x_dot[kY] = vx * std::sin(psi) + vy * std::cos(psi);
  x_dot[kPsi] = r;
  x_dot[kVx] = sum_fx / v.m + r * vy;
  x_dot[kVy] = sum_fy / v.m - r * vx;
  x_dot[kR] = mz / v.Iz;
  const double steering_wheel = SteeringWheelAngle(w[0], x[kEy], x[kEpsi]);
  x_dot[kDelta] = t >= driver_.steering_fails_s
                      ? 0.0  // the failed steering holds its angle
                      : (steering_wheel / v.steering_ratio - delta) / v.steering_lag_s;
  x_dot[kAx] = (sum_fx / v.m - ax) / v.load_transfer_lag_s;
  x_dot[kAy] = (sum_fy / v.m - ay) / v.load_transfer_lag_s;
  // Lane (Frenet) coordinates.
  const double ey = x[kEy], epsi = x[kEpsi];
  const double s_dot = (vx * std::cos(epsi) - vy * std::sin(epsi)) / (1.0 - kappa_road * ey);
  x_dot[kS] = s_dot;
  x_dot[kEy] = vx * std::sin(epsi) + vy * std::cos(epsi);
  x_dot[kEpsi] = r - kappa_road * s_dot;
}

void VehicleTruthPlant::Derivative(double t, const double* x, double u, const double* w,
                                   double* x_dot) const {
  Rhs<false>(t, x, u, w, x_dot, nullptr);
}

void VehicleTruthPlant::Integrate(const Rk4Segment& segment, double* x, Rk4Scratch* scratch) const {
  Rk4Integrate(segment, kNumStates, x, scratch,
               [this](double t, const double* xs, double u, const double* w, double* x_dot) {
                 Rhs<false>(t, xs, u, w, x_dot, nullptr);
               });
}

void VehicleTruthPlant::EvaluateForces(double t, const double* x, Forces* f) const {
  double x_dot[kNumStates];
  const double w = x[kDelta] * vehicle_.steering_ratio;
  Rhs<true>(t, x, 0.0, &w, x_dot, f);
}

void VehicleTruthPlant::Output(double /*t*/, const double* x, double* y) const {
  const double kappa_road = road_.curvature.empty() ? 0.0 : road_.curvature.Value(x[kS]);
  const double vx = x[kVx], vy = x[kVy], ey = x[kEy], epsi = x[kEpsi];
  const double s_dot = (vx * std::cos(epsi) - vy * std::sin(epsi)) / (1.0 - kappa_road * ey);
  y[0] = ey;
  y[1] = vx * std::sin(epsi) + vy * std::cos(epsi);
  y[2] = epsi;
  y[3] = x[kR] - kappa_road * s_dot;
}

std::vector<std::string> VehicleTruthPlant::StateNames() const {
  return {"X",        "Y",        "psi",      "vx",    "vy",    "r",     "omega_fl",
          "omega_fr", "omega_rl", "omega_rr", "Tb_fl", "Tb_fr", "Tb_rl", "Tb_rr",
          "delta",    "ax_f",     "ay_f",     "s",     "e_y",   "e_psi"};
}

void VehicleTruthPlant::Disturbances(double, const double*, double* d1, double* d2) const {
  // The truth plant has no d₁, d₂ of its own: they are whatever eq. (83) leaves unexplained.
  *d1 = std::numeric_limits<double>::quiet_NaN();
  *d2 = std::numeric_limits<double>::quiet_NaN();
}

}  // namespace bstune

#include "bstune/vehicle/vehicle.h"

#include <cmath>
#include <sstream>

#include "bstune/model/plants.h"

namespace bstune {

namespace {
void RequirePositive(double v, const char* field) {
  if (!std::isfinite(v) || v <= 0.0) {
    std::ostringstream out;
    out << "must be finite and > 0 (got " << v << ")";
    throw ConfigError("", field, out.str());
  }
}
void RequireFraction(double v, const char* field) {
  if (!std::isfinite(v) || v < 0.0 || v > 1.0) {
    std::ostringstream out;
    out << "must be in [0, 1] (got " << v << ")";
    throw ConfigError("", field, out.str());
  }
}
}  // namespace

void VehicleParams::Validate() const {
  RequirePositive(m, "m");
  RequirePositive(Iz, "Iz");
  RequirePositive(lf, "lf");
  RequirePositive(lr, "lr");
  RequirePositive(tw, "tw");
  RequirePositive(Cf, "Cf");
  RequirePositive(Cr, "Cr");
  RequirePositive(tyre.mu, "tyre.mu");
  RequirePositive(tyre.C_y, "tyre.C_y");
  RequirePositive(tyre.C_x, "tyre.C_x");
  if (!(tyre.E_y <= 1.0) || !(tyre.E_x <= 1.0)) {
    throw ConfigError("", "tyre.E_y/E_x", "must be <= 1 (magic formula curvature factor)");
  }
  RequirePositive(tyre.slip_stiffness_per_load, "tyre.slip_stiffness_per_load");
  RequirePositive(h_cg, "body.h_cg");
  RequireFraction(roll_stiffness_front, "body.roll_stiffness_front");
  RequirePositive(load_transfer_lag_s, "body.load_transfer_lag_s");
  RequirePositive(wheel_radius, "wheel.radius");
  RequirePositive(wheel_inertia, "wheel.inertia");
  RequirePositive(steering_ratio, "steering.ratio");
  RequirePositive(steering_lag_s, "steering.lag_s");
  RequirePositive(brake_lag_s, "brakes.lag_s");
  RequirePositive(brake_torque_max, "brakes.torque_max");
  RequireFraction(brake_front_share, "brakes.front_share");
  if (!std::isfinite(rho_air) || rho_air < 0) throw ConfigError("", "aero.rho_air", "must be >= 0");
  if (!std::isfinite(CdA) || CdA < 0) throw ConfigError("", "aero.CdA", "must be >= 0");
  if (!std::isfinite(rolling_resistance) || rolling_resistance < 0) {
    throw ConfigError("", "rolling_resistance", "must be >= 0");
  }
  if (drive != "rear" && drive != "front" && drive != "none") {
    throw ConfigError("", "drive",
                      "must be \"rear\", \"front\" or \"none\" (got \"" + drive + "\")");
  }
}

LateralCoefficients LateralErrorCoefficients(const VehicleParams& v, double vx) {
  if (!(vx > 0.0) || !std::isfinite(vx)) throw ConfigError("", "vx", "must be finite and > 0");
  double c[LateralCoefficients::kCount];
  LateralCoefficientsOf(v.Cf, v.Cr, v.Iz, v.m, v.lf, v.lr, v.tw, vx, c);
  return LateralCoefficients::FromValues(c, vx);
}

Assumption2Report CheckAssumption2(const LateralCoefficients& c) {
  Assumption2Report r;
  const HurwitzResult h = TestHurwitz(std::vector<double>{c.a23, c.a24});
  r.holds = h.hurwitz;
  r.margin = h.margin;
  std::ostringstream out;
  if (r.holds) {
    out << "Assumption 2 holds: a24 s + a23 has its root at " << -r.margin
        << " 1/s (a24 = " << c.a24 << " > 0: understeer)";
  } else {
    out << "Assumption 2 fails: a24 = " << c.a24
        << (c.a24 == 0 ? " (neutral steer: 1/(a24 b_F4) is infinite)"
                       : " <= 0 (oversteer: the internal dynamics are unstable)");
  }
  r.message = out.str();
  return r;
}

std::unique_ptr<CoupledModel> MakeLateralErrorModel(const LateralCoefficients& c) {
  for (size_t i = 0; i < c.Values().size(); ++i) {
    if (!std::isfinite(c.Values()[i])) {
      throw ConfigError("", LateralCoefficients::kNames[i], "not finite");
    }
  }
  if (c.a24 == 0.0) {
    throw ConfigError("", "a24", "is zero (neutral steer); eq. (1) needs a_n != 0");
  }
  if (c.b_F4 == 0.0) throw ConfigError("", "b_F4", "must be finite and nonzero");
  return MakeLinearCoupled(4, 2, 2, {c.a23, c.a24}, {0.0, c.a22}, {0.0, c.a42, c.a43, c.a44},
                           {c.b_d2, c.b_w2}, {c.b_d4, c.b_w4}, 0.0, 0.0, c.b_F4);
}

double UndersteerGradient(const VehicleParams& v) {
  return v.m / v.L() * (v.lr / v.Cf - v.lf / v.Cr);
}

}  // namespace bstune

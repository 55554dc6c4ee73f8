#include "bstune/vehicle/vehicle.h"

#include <cmath>
#include <sstream>

#include "../io/json_config.h"
#include "bstune/model/plants.h"

namespace bstune {

namespace {
void RequirePositive(double v, const char* field) {
  if (!std::isfinite(v) || v <= 0.0) {
    std::ostringstream out;
    out << field << ": must be finite and > 0 (got " << v << ")";
    throw ConfigError(out.str());
  }
}
void RequireFraction(double v, const char* field) {
  if (!std::isfinite(v) || v < 0.0 || v > 1.0) {
    std::ostringstream out;
    out << field << ": must be in [0, 1] (got " << v << ")";
    throw ConfigError(out.str());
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
    throw ConfigError("tyre.E_y/E_x: must be <= 1 (magic formula curvature factor)");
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
  if (!std::isfinite(rho_air) || rho_air < 0) throw ConfigError("aero.rho_air: must be >= 0");
  if (!std::isfinite(CdA) || CdA < 0) throw ConfigError("aero.CdA: must be >= 0");
  if (!std::isfinite(rolling_resistance) || rolling_resistance < 0) {
    throw ConfigError("rolling_resistance: must be >= 0");
  }
  if (drive != "rear" && drive != "front" && drive != "none") {
    throw ConfigError("drive: must be \"rear\", \"front\" or \"none\" (got \"" + drive + "\")");
  }
}

VehicleParams ParseVehicle(const std::string& text, const std::string& origin) {
  const io::Json json = io::ParseJson(text, origin);
  const io::Node root(json, origin, "");
  root.RejectUnknownKeys({"name", "m", "Iz", "lf", "lr", "tw", "Cf", "Cr", "tyre", "body", "wheel",
                          "steering", "brakes", "aero", "rolling_resistance", "drive", "sources"});
  VehicleParams v;
  v.name = root.String("name", "vehicle");
  v.m = root.Number("m");
  v.Iz = root.Number("Iz");
  v.lf = root.Number("lf");
  v.lr = root.Number("lr");
  v.tw = root.Number("tw");
  v.Cf = root.Number("Cf");
  v.Cr = root.Number("Cr");
  if (root.Has("tyre")) {
    const io::Node t = root.Object("tyre");
    t.RejectUnknownKeys({"mu", "C_y", "E_y", "C_x", "E_x", "slip_stiffness_per_load"});
    v.tyre.mu = t.Number("mu", v.tyre.mu);
    v.tyre.C_y = t.Number("C_y", v.tyre.C_y);
    v.tyre.E_y = t.Number("E_y", v.tyre.E_y);
    v.tyre.C_x = t.Number("C_x", v.tyre.C_x);
    v.tyre.E_x = t.Number("E_x", v.tyre.E_x);
    v.tyre.slip_stiffness_per_load =
        t.Number("slip_stiffness_per_load", v.tyre.slip_stiffness_per_load);
  }
  if (root.Has("body")) {
    const io::Node b = root.Object("body");
    b.RejectUnknownKeys({"h_cg", "roll_stiffness_front", "load_transfer_lag_s"});
    v.h_cg = b.Number("h_cg", v.h_cg);
    v.roll_stiffness_front = b.Number("roll_stiffness_front", v.roll_stiffness_front);
    v.load_transfer_lag_s = b.Number("load_transfer_lag_s", v.load_transfer_lag_s);
  }
  if (root.Has("wheel")) {
    const io::Node w = root.Object("wheel");
    w.RejectUnknownKeys({"radius", "inertia"});
    v.wheel_radius = w.Number("radius", v.wheel_radius);
    v.wheel_inertia = w.Number("inertia", v.wheel_inertia);
  }
  if (root.Has("steering")) {
    const io::Node s = root.Object("steering");
    s.RejectUnknownKeys({"ratio", "lag_s"});
    v.steering_ratio = s.Number("ratio", v.steering_ratio);
    v.steering_lag_s = s.Number("lag_s", v.steering_lag_s);
  }
  if (root.Has("brakes")) {
    const io::Node b = root.Object("brakes");
    b.RejectUnknownKeys({"lag_s", "torque_max", "front_share"});
    v.brake_lag_s = b.Number("lag_s", v.brake_lag_s);
    v.brake_torque_max = b.Number("torque_max", v.brake_torque_max);
    v.brake_front_share = b.Number("front_share", v.brake_front_share);
  }
  if (root.Has("aero")) {
    const io::Node a = root.Object("aero");
    a.RejectUnknownKeys({"rho_air", "CdA"});
    v.rho_air = a.Number("rho_air", v.rho_air);
    v.CdA = a.Number("CdA", v.CdA);
  }
  v.rolling_resistance = root.Number("rolling_resistance", v.rolling_resistance);
  v.drive = root.String("drive", v.drive);
  try {
    v.Validate();
  } catch (const ConfigError& e) {
    throw ConfigError(origin + ": " + e.what());
  }
  return v;
}

VehicleParams LoadVehicle(const std::string& path) {
  return ParseVehicle(io::ReadConfigText(path), path);
}

LateralCoefficients LateralErrorCoefficients(const VehicleParams& v, double vx) {
  if (!(vx > 0.0) || !std::isfinite(vx)) throw ConfigError("vx: must be finite and > 0");
  LateralCoefficients c;
  const double m = v.m, Iz = v.Iz, lf = v.lf, lr = v.lr, Cf = v.Cf, Cr = v.Cr;
  c.vx = vx;
  c.a22 = -(Cf + Cr) / (m * vx);
  c.a23 = (Cf + Cr) / m;
  c.a24 = (Cr * lr - Cf * lf) / (m * vx);
  c.a42 = (Cr * lr - Cf * lf) / (Iz * vx);
  c.a43 = (Cf * lf - Cr * lr) / Iz;
  c.a44 = -(Cf * lf * lf + Cr * lr * lr) / (Iz * vx);
  c.b_d2 = Cf / m;
  c.b_d4 = Cf * lf / Iz;
  c.b_w2 = (Cr * lr - Cf * lf) / (m * vx) - vx;
  c.b_w4 = -(Cf * lf * lf + Cr * lr * lr) / (Iz * vx);
  c.b_F4 = v.tw / (2.0 * Iz);
  return c;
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
      throw ConfigError(std::string(LateralCoefficients::kNames[i]) + ": not finite");
    }
  }
  if (c.a24 == 0.0) throw ConfigError("a24: is zero (neutral steer); eq. (1) needs a_n != 0");
  try {
    return MakeLinearCoupled(4, 2, 2, {c.a23, c.a24}, {0.0, c.a22}, {0.0, c.a42, c.a43, c.a44},
                             {c.b_d2, c.b_w2}, {c.b_d4, c.b_w4}, 0.0, 0.0, c.b_F4);
  } catch (const ConfigError& e) {
    const std::string what = e.what();
    if (what.rfind("g0", 0) == 0) throw ConfigError("b_F4: must be finite and nonzero");
    throw;
  }
}

double UndersteerGradient(const VehicleParams& v) {
  return v.m / v.L() * (v.lr / v.Cf - v.lf / v.Cr);
}

}  // namespace bstune

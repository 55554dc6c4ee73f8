#include "bstune/io/vehicle_io.h"

#include "json_config.h"

namespace bstune {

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
    throw e.In(origin);
  }
  return v;
}

VehicleParams LoadVehicle(const std::string& path) {
  return ParseVehicle(io::ReadConfigText(path), path);
}

}  // namespace bstune

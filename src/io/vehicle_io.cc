#include "bstune/io/vehicle_io.h"

#include "config_tables.h"
#include "json_config.h"

namespace bstune {

VehicleParams ParseVehicle(const std::string& text, const std::string& origin) {
  const io::Json json = io::ParseJson(text, origin);
  const io::Node root(json, origin, "");
  VehicleParams v;
  v.name = "vehicle";
  io::ReadFields(root, io::VehicleFields(), &v, {"sources"});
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

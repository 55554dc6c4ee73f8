// VEHICLE.json (DESIGN "Model and gains"): top-level m, Iz, lf, lr, tw, Cf, Cr, and the truth
// plant's further data in sub-objects (tyre, body, wheel, steering, brakes, aero). Unknown fields
// are errors; every error names the file and the field.
#pragma once

#include <string>

#include "bstune/vehicle/vehicle.h"

namespace bstune {

VehicleParams LoadVehicle(const std::string& path);
VehicleParams ParseVehicle(const std::string& text, const std::string& origin);

}  // namespace bstune

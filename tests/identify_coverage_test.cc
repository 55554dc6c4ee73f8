// Monte Carlo check of the stated uncertainty on the truth vehicle: the shipped 80 km/h drive with
// every sensor's noise (camera, gyro, accelerometer, speed, steering angle) drawn afresh, grey-box
// from that one log as `bstune identify` does by default (brake lag estimated, input-noise
// replicates). The error is taken against the estimate from the same drive with noise-free
// sensors, which removes the bias common to every realisation (the truth plant at the drive's
// amplitude is not exactly eq. (83): C_f −1.1 %, warned about and not inside any std).
//
// Not a unit test (16 identifications, about 15 s in Release): the label `coverage` keeps it out
// of the sanitizer run, whose identify tests cover the same code.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "bstune/identify/identify.h"
#include "bstune/io/vehicle_io.h"
#include "test_support.h"

namespace bstune {
namespace {

using namespace bstune::testing;

TEST(IdentifyCoverage, StatedStdCoversTheSensorNoiseOnTheTruthVehicle) {
  const VehicleParams sedan = LoadVehicle(Source("tuning/vehicles/c_class_sedan.json"));
  IdentifyOptions o;
  o.mode = IdentifyMode::kGreyBox;
  o.vehicle = sedan;
  o.estimate_brake_lag = true;
  const Identification reference =
      RunIdentification({TruthVehicleLog("ident_80kph", 0, /*noise=*/false)}, {}, o);
  ASSERT_TRUE(reference.brake_lag_estimated);
  // The common bias, for the record (what no std from the logs can contain).
  EXPECT_NEAR(reference.physical[0], sedan.Cf, 0.02 * sedan.Cf);
  EXPECT_NEAR(reference.physical[1], sedan.Cr, 0.02 * sedan.Cr);
  EXPECT_NEAR(reference.physical[2], sedan.Iz, 0.02 * sedan.Iz);

  constexpr int kRealisations = 16;
  double z2 = 0.0, z2_white = 0.0, z2_lag = 0.0;
  int n = 0;
  for (uint64_t seed = 1; seed <= kRealisations; ++seed) {
    const Identification m = RunIdentification({TruthVehicleLog("ident_80kph", 100 + seed)}, {}, o);
    ASSERT_TRUE(m.brake_lag_estimated) << seed;
    for (int i = 0; i < 3; ++i) {
      const double err = m.physical[i] - reference.physical[i];
      ASSERT_GT(m.physical_std[i], 0.0);
      z2 += err * err / (m.physical_std[i] * m.physical_std[i]);
      z2_white += err * err / (m.physical_std_white[i] * m.physical_std_white[i]);
      ++n;
    }
    const double lag_err = m.inputs.brake_lag_s - reference.inputs.brake_lag_s;
    z2_lag += lag_err * lag_err / (m.brake_lag_std * m.brake_lag_std);
  }
  z2 /= n;
  z2_white /= n;
  z2_lag /= kRealisations;
  std::printf(
      "mean squared z-score over %d realisations: C_f, C_r, I_z %.2f (white std %.1f), "
      "brake lag %.2f\n",
      kRealisations, z2, z2_white, z2_lag);
  // 1 is ideal; over 48 z-scores a correct std gives 0.6 … 1.5. The white one is far off.
  EXPECT_LT(z2, 2.5);
  EXPECT_GT(z2, 0.2);  // not uselessly wide either
  EXPECT_GT(z2_white, 10.0);
  EXPECT_LT(z2_lag, 2.5);
}

}  // namespace
}  // namespace bstune

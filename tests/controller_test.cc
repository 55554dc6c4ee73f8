#include "bstune/control/backstepping_controller.h"
#include "bstune/control/levant_differentiator.h"

#include <gtest/gtest.h>

#include <cmath>

#include "bstune/model/plants.h"
#include "bstune/sim/signals.h"

namespace bstune {
namespace {

std::string ErrorOf(const CoupledModel& model, const Gains& gains,
                    const ControllerOptions& options = {}) {
  try {
    BacksteppingController c(model, gains, options);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "no error";
}

TEST(ControllerValidation, ErrorsNameTheField) {
  const auto model = MakePaperExample81(20, 4);
  Gains g = PaperExampleGains();
  EXPECT_EQ(ErrorOf(*model, g), "no error");
  g.k_s1 = -1;
  EXPECT_EQ(ErrorOf(*model, g).rfind("k_s1:", 0), 0u) << ErrorOf(*model, g);
  g = PaperExampleGains();
  g.sigma = {100, -20};
  EXPECT_EQ(ErrorOf(*model, g).rfind("sigma:", 0), 0u);
  EXPECT_NE(ErrorOf(*model, g).find("not Hurwitz"), std::string::npos);
  g.sigma = {100};
  EXPECT_EQ(ErrorOf(*model, g).rfind("sigma:", 0), 0u);
  g = PaperExampleGains();
  g.eps2 = 0;
  EXPECT_EQ(ErrorOf(*model, g).rfind("eps2:", 0), 0u);
  g = PaperExampleGains();
  g.k_z2 = NAN;
  EXPECT_EQ(ErrorOf(*model, g).rfind("k_z2:", 0), 0u);
  g = PaperExampleGains();
  g.s2d.kind = S2dSourceKind::kLevant;
  g.s2d.L = 0;
  EXPECT_EQ(ErrorOf(*model, g).rfind("s2d.L:", 0), 0u);
  g = PaperExampleGains();
  g.s2d.kind = S2dSourceKind::kDifference;
  g.s2d.tau = -1;
  EXPECT_EQ(ErrorOf(*model, g).rfind("s2d.tau:", 0), 0u);
  ControllerOptions o;
  o.period_s = 0;
  EXPECT_EQ(ErrorOf(*model, PaperExampleGains(), o).rfind("period_s:", 0), 0u);
  // Assumption 2 fails for a₃ = −20, a₄ = 4.
  const auto bad = MakePaperExample81(-20, 4);
  const std::string e = ErrorOf(*bad, PaperExampleGains());
  EXPECT_EQ(e.rfind("a:", 0), 0u) << e;
  EXPECT_NE(e.find("Assumption 2"), std::string::npos);
}

// eq. (45) makes ż₂ = −φ₁ + φ₂ along the model when d₂ = d̂₂ and ṡ₂d is the source's value.
TEST(Controller, InputSatisfiesEquation45) {
  const auto model = MakePaperExample81(20, 4);
  const BacksteppingController c(*model, PaperExampleGains(), {});
  BacksteppingController::State st;
  c.Reset(&st);
  const TimeSignal yd = TimeSignal::PaperReference();
  double x[4] = {0.1, -0.2, 0.05, 0.3};
  double y[4];
  BacksteppingController::Output out;
  for (int k = 0; k < 5; ++k) {  // a few steps so that φ₂ and e₀ are nonzero
    const double t = 0.3 + k * 1e-3;
    x[0] += 1e-4;
    yd.Evaluate(t, 3, y);
    BacksteppingController::Input in{t, x, nullptr, nullptr, y};
    c.Step(in, &st, &out);
  }
  ASSERT_TRUE(out.finite);
  ASSERT_NE(out.phi2, 0.0);
  double fr, fn, g;
  model->Evaluate(x, nullptr, 0.0, &fr, &fn, &g);
  const double a3 = 20, a4 = 4;
  const double z2_dot = a3 * x[3] + a4 * (fn + g * out.u + out.d2_hat) - out.s2d_dot;  // eq. (21)
  EXPECT_NEAR(z2_dot, -out.phi1 + out.phi2, 1e-9 * (1 + std::abs(out.u)));
  EXPECT_NEAR(out.phi1, 20 * std::sqrt(std::abs(out.z2)) * (out.z2 > 0 ? 1 : -1), 1e-12);
  EXPECT_NEAR(out.s2, a3 * x[2] + a4 * x[3], 1e-15);
  EXPECT_NEAR(out.z2, out.s2 - out.s2d, 1e-12);
}

TEST(Controller, FirstSampleAgreesWithContinuousForm) {
  const auto model = MakePaperExample81(20, 4);
  const BacksteppingController c(*model, PaperExampleGains(), {});
  const TimeSignal yd = TimeSignal::PaperReference();
  double y[4];
  yd.Evaluate(0.0, 3, y);
  const double x[4] = {0.05, 0.1, -0.02, 0.01};
  BacksteppingController::Input in{0.0, x, nullptr, nullptr, y};
  BacksteppingController::State st;
  c.Reset(&st);
  BacksteppingController::Output discrete, continuous;
  c.Step(in, &st, &discrete);
  double z[BacksteppingController::kNumContinuousStates],
      z_dot[BacksteppingController::kNumContinuousStates];
  c.ContinuousInitialState(in, z);
  c.ContinuousDerivatives(in, z, &continuous, z_dot);
  EXPECT_DOUBLE_EQ(discrete.s2d, continuous.s2d);
  EXPECT_NEAR(discrete.u, continuous.u, 1e-12 * std::abs(discrete.u));
  EXPECT_NEAR(discrete.d1_hat, 0.0, 1e-12);
  EXPECT_NEAR(continuous.d1_hat, 0.0, 1e-12);
}

TEST(Controller, NonFiniteMeasurementGivesZeroAndFlag) {
  const auto model = MakePaperExample81(20, 4);
  const BacksteppingController c(*model, PaperExampleGains(), {});
  BacksteppingController::State st;
  c.Reset(&st);
  const double x[4] = {NAN, 0, 0, 0};
  const double y[4] = {0, 0, 0, 0};
  BacksteppingController::Output out;
  c.Step({0.0, x, nullptr, nullptr, y}, &st, &out);
  EXPECT_FALSE(out.finite);
  EXPECT_EQ(out.u, 0.0);
}

TEST(Controller, ClampsToKnownLimits) {
  const auto model = MakePaperExample81(20, 4);
  ControllerOptions o;
  o.u_min = -1;
  o.u_max = 2;
  const BacksteppingController c(*model, PaperExampleGains(), o);
  BacksteppingController::State st;
  c.Reset(&st);
  const double x[4] = {1, 1, 1, 1};  // far from the reference: a large input
  const double y[4] = {0, 0, 0, 0};
  BacksteppingController::Output out;
  c.Step({0.0, x, nullptr, nullptr, y}, &st, &out);
  EXPECT_GE(out.u, -1.0);
  EXPECT_LE(out.u, 2.0);
  EXPECT_TRUE(out.u == -1.0 || out.u == 2.0);
}

// Levant's differentiator on f = 3 sin 2t (|f̈| ≤ 12 = L) at 1 kHz: after convergence the
// derivative error is of order λ₀ L T, far below the derivative's amplitude 6.
TEST(LevantDifferentiator, DifferentiatesASinusoidToOrderLT) {
  const LevantDifferentiator d{12.0, 1.1, 1.5};
  LevantDifferentiator::State s;
  const double T = 1e-3;
  double worst = 0;
  for (int k = 0; k <= 10000; ++k) {
    const double t = k * T;
    const double estimate = d.Step(3 * std::sin(2 * t), T, 1, &s);
    // The estimate after the update refers to the end of the period (t + T).
    if (t > 3.0) worst = std::max(worst, std::abs(estimate - 6 * std::cos(2 * (t + T))));
  }
  EXPECT_LT(worst, 10 * 1.1 * 12.0 * T);
  EXPECT_LT(worst, 0.02 * 6);
}

TEST(LevantDifferentiator, ExactForARampAfterFiniteTime) {
  // f = 5t: ḟ = 5 exactly; once converged, z₁ stays within λ₀ L T of it.
  const LevantDifferentiator d{1.0, 1.1, 1.5};
  LevantDifferentiator::State s;
  const double T = 1e-3;
  double estimate = 0;
  for (int k = 0; k <= 20000; ++k) estimate = d.Step(5 * k * T, T, 1, &s);
  EXPECT_NEAR(estimate, 5.0, 2 * 1.1 * 1.0 * T);
}

}  // namespace
}  // namespace bstune

namespace bstune {
namespace {

Gains TwoPointSchedule() {
  Gains g = PaperExampleGains();
  g.schedule = {{10.0, {50.0, 10.0}, 100.0, 20.0, 10.0, 0.1, 0.05},
                {30.0, {150.0, 30.0}, 300.0, 40.0, 10.0, 0.3, 0.05}};
  return g;
}

TEST(GainSchedule, InterpolatesLinearlyAndClampsAtTheEnds) {
  const Gains g = TwoPointSchedule();
  const Gains mid = g.AtSpeed(20.0);
  EXPECT_DOUBLE_EQ(mid.k_s1, 200.0);
  EXPECT_DOUBLE_EQ(mid.k_z1, 30.0);
  EXPECT_DOUBLE_EQ(mid.eps1, 0.2);
  EXPECT_DOUBLE_EQ(mid.sigma[0], 100.0);
  EXPECT_DOUBLE_EQ(mid.sigma[1], 20.0);
  EXPECT_TRUE(mid.schedule.empty());
  EXPECT_EQ(g.AtSpeed(1.0).k_s1, 100.0);            // clamped below
  EXPECT_EQ(g.AtSpeed(99.0).k_s1, 300.0);           // and above
  EXPECT_EQ(g.AtSpeed(std::nan("")).k_s1, g.k_s1);  // no speed: the fixed gains
  EXPECT_FALSE(g.Check(2).has_value());
}

TEST(GainSchedule, EveryPointAndEveryInterpolatedPointIsValidated) {
  Gains g = TwoPointSchedule();
  g.schedule[1].k_s1 = -1.0;
  auto e = g.Check(2);
  ASSERT_TRUE(e.has_value());
  EXPECT_EQ(e->field(), "schedule.k_s1");
  EXPECT_NE(e->message().find("at 108 km/h"), std::string::npos) << e->what();
  g = TwoPointSchedule();
  g.schedule[1].speed_mps = 10.0;
  e = g.Check(2);
  ASSERT_TRUE(e.has_value());
  EXPECT_EQ(e->field(), "schedule.speed_kmh");
  // r = 3: s³ + σ₂s² + σ₁s + σ₀ is Hurwitz at both ends (σ₂σ₁ > σ₀) but not in between, where
  // (1 + 10f)² < 0.5 + 100f: the Hurwitz set is not convex, so the interpolation is checked.
  Gains h;
  h.sigma = {0.5, 1.0, 1.0};
  h.k_s1 = h.k_z1 = h.k_z2 = h.eps1 = h.eps2 = 1.0;
  h.schedule = {{10.0, {0.5, 1.0, 1.0}, 1, 1, 1, 1, 1}, {20.0, {100.5, 11.0, 11.0}, 1, 1, 1, 1, 1}};
  e = h.Check(3);
  ASSERT_TRUE(e.has_value());
  EXPECT_EQ(e->field(), "schedule.sigma");
  EXPECT_NE(e->message().find("interpolated at"), std::string::npos) << e->what();
  // A controller refuses such a schedule as it refuses invalid fixed gains.
  const auto model = MakePaperExample81(20, 4);
  Gains bad = TwoPointSchedule();
  bad.schedule[0].eps2 = 0.0;
  EXPECT_THROW(BacksteppingController(*model, bad, {}), ConfigError);
}

TEST(GainSchedule, TheControllerUsesTheGainsAtTheInputsSpeed) {
  // At a speed between the points the scheduled controller is the fixed one at the interpolated
  // gains (to rounding); without a speed it is the fixed gains.
  const auto model = MakePaperExample81(20, 4);
  const Gains g = TwoPointSchedule();
  const BacksteppingController scheduled(*model, g, {});
  const BacksteppingController at20(*model, g.AtSpeed(20.0), {});
  const BacksteppingController fixed(*model, PaperExampleGains(), {});
  BacksteppingController::State s1, s2, s3;
  scheduled.Reset(&s1);
  at20.Reset(&s2);
  fixed.Reset(&s3);
  BacksteppingController::State s4 = s1;
  const TimeSignal ref = TimeSignal::Constant(0.0);
  for (int k = 0; k < 500; ++k) {
    const double t = k * 1e-3;
    double x[4] = {0.1 * std::sin(t), 0.05 * std::cos(3 * t), 0.02, -0.01};
    double y[4];
    ref.Evaluate(t, 3, y);
    BacksteppingController::Input in{t, x, nullptr, nullptr, y};
    BacksteppingController::Output a, b, c, d;
    in.speed = 20.0;
    scheduled.Step(in, &s1, &a);
    at20.Step(in, &s2, &b);
    EXPECT_NEAR(a.u, b.u, 1e-9 * (1 + std::abs(b.u))) << k;
    in.speed = std::nan("");
    scheduled.Step(in, &s4, &d);
    fixed.Step(in, &s3, &c);
    EXPECT_EQ(d.u, c.u) << k;
  }
}

}  // namespace
}  // namespace bstune

#include "bstune/control/controller_spec.h"
#include "bstune/model/lateral_model.h"
#include "bstune/model/speed_family.h"
#include "bstune/vehicle/vehicle.h"

namespace bstune {
namespace {

// eq. (83) of a sedan-like car held at vx, and its family on 10 … 30 m/s every 0.5 m/s.
LateralCoefficients SedanAt(double vx) {
  std::array<double, LateralCoefficients::kCount> c{};
  LateralCoefficientsOf(80000.0, 90000.0, 2800.0, 1600.0, 1.2, 1.6, 1.6, vx, c.data());
  return LateralCoefficients::FromValues(c.data(), vx);
}

SpeedModelFamily SedanFamily(double vx_ref) {
  const auto ref = SedanAt(vx_ref).Values();
  std::vector<std::shared_ptr<const CoupledModel>> models;
  for (int k = 0; k <= 40; ++k) {
    const double v = 10.0 + 0.5 * k;
    std::array<double, LateralCoefficients::kCount> at{};
    LateralCoefficientsAtSpeed(ref.data(), vx_ref, v, at.data());
    models.push_back(MakeLateralErrorModel(LateralCoefficients::FromValues(at.data(), v)));
  }
  return SpeedModelFamily(10.0, 0.5, std::move(models));
}

// Issue 14 (2a): with a model family the controller runs the model at the measured speed: at a
// grid speed bit for bit the controller built on that speed's model, between grid points within
// the interpolation's error, without a measured speed the fixed model. The same for the SMC.
TEST(ModelFamily, TheControllerRunsTheModelAtTheMeasuredSpeed) {
  const SpeedModelFamily family = SedanFamily(22.0);
  const auto held = MakeLateralErrorModel(SedanAt(22.0));  // the scenario's fixed model
  // The grid's model at 15 m/s, from the 22 m/s one as the family makes it (the same bits).
  std::array<double, LateralCoefficients::kCount> c15{};
  LateralCoefficientsAtSpeed(SedanAt(22.0).Values().data(), 22.0, 15.0, c15.data());
  const auto at15 = MakeLateralErrorModel(LateralCoefficients::FromValues(c15.data(), 15.0));
  const auto at15_3 = MakeLateralErrorModel(SedanAt(15.3));
  ControllerSpec proposed;
  proposed.gains = PaperExampleGains();
  proposed.gains.sigma = {4.0, 2.8};
  proposed.gains.k_s1 = 5.0;
  ControllerSpec smc;
  smc.kind = ControllerKind::kSmc;
  smc.gains = proposed.gains;
  smc.baseline.smc_c = {1.0, 2.0, 3.0};
  smc.baseline.smc_phi = 0.1;
  for (const ControllerSpec& spec : {proposed, smc}) {
    SCOPED_TRACE(spec.Name());
    ControllerOptions with;
    with.model_family = &family;
    const auto following = MakeControlLaw(*held, spec, with);
    const auto fixed22 = MakeControlLaw(*held, spec, {});
    const auto fixed15 = MakeControlLaw(*at15, spec, {});
    const auto fixed15_3 = MakeControlLaw(*at15_3, spec, {});
    ControlLawState sa, sb, sc, sd, se, sf;
    following->Reset(&sa);
    following->Reset(&sb);
    following->Reset(&sc);
    fixed15->Reset(&sd);
    fixed15_3->Reset(&se);
    fixed22->Reset(&sf);
    double max_du = 0.0, max_u = 0.0;
    for (int k = 0; k < 400; ++k) {
      const double t = k * 1e-3;
      const double x[4] = {0.2 * std::sin(t), 0.05 * std::cos(3 * t), 0.01 * std::sin(2 * t),
                           -0.02 * std::cos(t)};
      const double w[2] = {0.01 * std::sin(5 * t), 0.02};
      const double w_dot[2] = {0.05 * std::cos(5 * t), 0.0};
      const double y[4] = {0, 0, 0, 0};
      ControlInput in{t, x, w, w_dot, y};
      ControlOutput a, b, c, d, e, f;
      in.speed = 15.0;
      following->Step(in, &sa, &a);
      fixed15->Step(in, &sd, &d);
      EXPECT_EQ(a.u, d.u) << k;
      in.speed = 15.3;
      following->Step(in, &sb, &b);
      fixed15_3->Step(in, &se, &e);
      max_du = std::max(max_du, std::abs(b.u - e.u));
      max_u = std::max(max_u, std::abs(e.u));
      in.speed = std::nan("");
      following->Step(in, &sc, &c);
      fixed22->Step(in, &sf, &f);
      EXPECT_EQ(c.u, f.u) << k;
    }
    // 1/v_x interpolated linearly over 0.5 m/s at 15 m/s is within 3e-4 of the exact 1/v_x.
    EXPECT_LT(max_du, 1e-3 * max_u);
    EXPECT_GT(max_du, 0.0);  // interpolated, not the exact model
  }
}

TEST(ModelFamily, BracketsClampAndRefusesWhatItCannotInterpolate) {
  const SpeedModelFamily family = SedanFamily(22.0);
  EXPECT_EQ(family.size(), 41);
  EXPECT_DOUBLE_EQ(family.speed_max(), 30.0);
  SpeedModelFamily::Bracket b = family.At(12.25);
  EXPECT_EQ(b.lo, &family.model(4));
  EXPECT_EQ(b.hi, &family.model(5));
  EXPECT_DOUBLE_EQ(b.f, 0.5);
  b = family.At(3.0);  // below: the first
  EXPECT_EQ(b.lo, &family.model(0));
  EXPECT_EQ(b.f, 0.0);
  b = family.At(99.0);  // above: the last
  EXPECT_EQ(b.hi, &family.model(40));
  EXPECT_EQ(b.f, 1.0);
  std::shared_ptr<const CoupledModel> lateral = MakeLateralErrorModel(SedanAt(20.0));
  std::shared_ptr<const CoupledModel> other = MakePaperExample81(20, 4);
  EXPECT_THROW(SpeedModelFamily(10.0, 0.5, {lateral, other}), ConfigError);  // (n, r, num_w)
  EXPECT_THROW(SpeedModelFamily(10.0, 0.0, {lateral}), ConfigError);
  EXPECT_THROW(SpeedModelFamily(10.0, 0.5, {}), ConfigError);
  EXPECT_THROW(
      SpeedModelFamily(10.0, 0.5,
                       std::vector<std::shared_ptr<const CoupledModel>>(
                           static_cast<size_t>(SpeedModelFamily::kMaxModels) + 1, lateral)),
      ConfigError);
  // An oversteering car (a24 < 0) violates Assumption 2 at every speed.
  LateralCoefficients over = SedanAt(20.0);
  over.a24 = -over.a24;
  std::shared_ptr<const CoupledModel> bad = MakeLateralErrorModel(over);
  EXPECT_THROW(SpeedModelFamily(10.0, 0.5, {lateral, bad}), ConfigError);
}

}  // namespace
}  // namespace bstune

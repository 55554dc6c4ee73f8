#include "bstune/model/polynomial.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace bstune {
namespace {

TEST(Hurwitz, SecondOrderRootsAndMargin) {
  // s^2 + 20 s + 100 = (s + 10)^2: margin 10.
  const std::vector<double> c = {100, 20, 1};
  const HurwitzResult h = TestHurwitz(c);
  EXPECT_TRUE(h.hurwitz);
  EXPECT_NEAR(h.margin, 10.0, 1e-6);
}

TEST(Hurwitz, PaperVehicleSigma) {
  // s^2 + 200 s + 1e6: roots -100 ± 995 i.
  const HurwitzResult h = TestHurwitz(std::vector<double>{1e6, 200, 1});
  EXPECT_TRUE(h.hurwitz);
  EXPECT_NEAR(h.margin, 100.0, 1e-6);
  EXPECT_NEAR(std::abs(h.worst_root_im), std::sqrt(1e6 - 1e4), 1e-6);
}

TEST(Hurwitz, RejectsUnstableAndMarginal) {
  EXPECT_FALSE(TestHurwitz(std::vector<double>{-1, 1}).hurwitz);        // s - 1
  EXPECT_FALSE(TestHurwitz(std::vector<double>{1, 0, 1}).hurwitz);      // s^2 + 1
  EXPECT_FALSE(TestHurwitz(std::vector<double>{6, -1, 1, 1}).hurwitz);  // s^3 + s^2 - s + 6
  EXPECT_TRUE(TestHurwitz(std::vector<double>{6, 11, 6, 1}).hurwitz);   // (s+1)(s+2)(s+3)
}

TEST(Hurwitz, NegativeLeadingCoefficientIsNormalised) {
  // -4 s - 20: root -5.
  const HurwitzResult h = TestHurwitz(std::vector<double>{-20, -4});
  EXPECT_TRUE(h.hurwitz);
  EXPECT_NEAR(h.margin, 5.0, 1e-12);
}

TEST(Hurwitz, ConstantAndInvalid) {
  EXPECT_TRUE(TestHurwitz(std::vector<double>{3}).hurwitz);
  EXPECT_TRUE(std::isinf(TestHurwitz(std::vector<double>{3}).margin));
  EXPECT_FALSE(TestHurwitz(std::vector<double>{1, 0}).hurwitz);  // zero leading coefficient
  EXPECT_FALSE(TestHurwitz(std::vector<double>{NAN, 1}).hurwitz);
}

}  // namespace
}  // namespace bstune

// The intersample behaviour of the logged inputs: names; and the residual RMS the weights and
// the intersample choice (the weighting pass, shooting.cc) use.
#include <cmath>

#include "shooting.h"

namespace bstune {

const char* ToString(Intersample i) {
  switch (i) {
    case Intersample::kZoh:
      return "zoh";
    case Intersample::kFoh:
      return "foh";
    case Intersample::kCubic:
      return "cubic";
    case Intersample::kAuto:
      return "auto";
  }
  return "?";
}

bool IntersampleFromString(std::string_view text, Intersample* out) {
  for (Intersample i :
       {Intersample::kZoh, Intersample::kFoh, Intersample::kCubic, Intersample::kAuto}) {
    if (text == ToString(i)) {
      *out = i;
      return true;
    }
  }
  return false;
}

namespace identify_internal {

std::array<double, 4> ResidualRms(const Shooting& s, const std::vector<const Segment*>& order,
                                  double* count_out) {
  std::array<double, 4> sq{}, count{};
  const std::array<double, 4> unit = {1.0, 1.0, 1.0, 1.0};
  std::vector<double> r;
  for (const Segment* seg : order) {
    SegmentSpec one = seg->spec;
    one.inv_sigma = &unit;
    one.huber = 0.0;
    one.has_next = false;  // measurement residuals only
    one.k1 = seg->spec.has_next ? seg->spec.k1 - 1 : seg->spec.k1;
    r.resize(static_cast<size_t>(4 * (one.k1 - one.k0 + 1)));
    const double* theta = s.grey ? s.theta_grey.data() : s.theta_free.data();
    SegmentResiduals<double>(one, theta, s.x0s[seg->log][seg->index].data(),
                             s.offsets[seg->log].data(), nullptr, r.data());
    for (size_t k = 0; k < r.size(); ++k) {
      sq[k % 4] += r[k] * r[k];
      count[k % 4] += 1;
    }
  }
  std::array<double, 4> rms{};
  for (int i = 0; i < 4; ++i) rms[i] = std::sqrt(sq[i] / std::max(1.0, count[i]));
  if (count_out) *count_out = count[0];
  return rms;
}

}  // namespace identify_internal
}  // namespace bstune

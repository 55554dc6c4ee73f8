#include "bstune/control/gains.h"

#include "bstune/control/controller_spec.h"

namespace bstune {

const char* ToString(S2dSourceKind kind) {
  switch (kind) {
    case S2dSourceKind::kModel:
      return "model";
    case S2dSourceKind::kDifference:
      return "difference";
    case S2dSourceKind::kLevant:
      return "levant";
  }
  return "?";
}

std::optional<S2dSourceKind> S2dSourceFromString(std::string_view name) {
  for (S2dSourceKind k :
       {S2dSourceKind::kModel, S2dSourceKind::kDifference, S2dSourceKind::kLevant}) {
    if (name == ToString(k)) return k;
  }
  return std::nullopt;
}

std::optional<ConfigError> Gains::Check(int r) const {
  ControllerSpec spec;  // the proposed controller: its table holds the gains
  spec.gains = *this;
  return CheckParameters(spec, r + 1, r);
}

bool Gains::IsValid(int r, std::string* error) const {
  const std::optional<ConfigError> e = Check(r);
  if (e && error) *error = e->what();
  return !e;
}

Gains PaperExampleGains() {
  Gains g;
  g.sigma = {100.0, 20.0};
  g.k_s1 = 1000.0;
  g.k_z1 = 20.0;
  g.k_z2 = 10.0;
  g.eps1 = 0.1;
  g.eps2 = 0.05;
  return g;
}

}  // namespace bstune

#include "signals_io.h"

#include <numbers>
#include <vector>

namespace bstune::io {

namespace {

// "t" → −1, "x3" → 2.
int ParseArgument(const Node& node, const std::string& key, bool allow_state) {
  const std::string of = node.String(key, "t");
  if (of == "t") return -1;
  if (allow_state && of.size() >= 2 && of[0] == 'x') {
    try {
      size_t used = 0;
      const int j = std::stoi(of.substr(1), &used);
      if (used + 1 == of.size() && j >= 1) return j - 1;
    } catch (const std::exception&) {
    }
  }
  node.Fail(key, allow_state ? "must be \"t\" or a state \"x1\", \"x2\", ... (got \"" + of + "\")"
                             : "must be \"t\" (got \"" + of + "\")");
}

// One signal term; appends to time or state terms.
enum TermFlags : int { kAllowState = 1, kAllowInputOnly = 2 };

void ParseTerm(const Node& node, int flags, std::vector<TimeTerm>* time_terms,
               std::vector<StateTerm>* state_terms) {
  const bool allow_state = (flags & kAllowState) != 0;
  const std::string type = node.String("type");
  if ((type == "chirp" || type == "prbs") && !(flags & kAllowInputOnly)) {
    node.Fail("type", "\"" + type +
                          "\" is an input-only term (no derivatives); it is allowed in plant "
                          "inputs (w, open_loop_input, maneuver inputs), not here");
  }
  if (type == "constant") {
    node.RejectUnknownKeys({"type", "value"});
    TimeTerm t;
    t.kind = TimeTerm::Kind::kConstant;
    t.value = node.Number("value");
    time_terms->push_back(t);
  } else if (type == "sin" || type == "cos") {
    node.RejectUnknownKeys({"type", "amplitude", "omega", "phase", "of"});
    const int arg = ParseArgument(node, "of", allow_state);
    const double amplitude = node.Number("amplitude", 1.0);
    const double omega = node.Number("omega");
    const double phase = node.Number("phase", 0.0);
    if (arg < 0) {
      TimeTerm t;
      t.kind = TimeTerm::Kind::kExpSin;
      t.amplitude = amplitude;
      t.omega = omega;
      t.phase = phase + (type == "cos" ? std::numbers::pi / 2 : 0.0);
      time_terms->push_back(t);
    } else {
      StateTerm s;
      s.kind = type == "sin" ? StateTerm::Kind::kSin : StateTerm::Kind::kCos;
      s.state = arg;
      s.amplitude = amplitude;
      s.omega = omega;
      s.phase = phase;
      state_terms->push_back(s);
    }
  } else if (type == "linear") {
    node.RejectUnknownKeys({"type", "gain", "of"});
    const int arg = ParseArgument(node, "of", allow_state);
    if (arg < 0) {
      TimeTerm t;
      t.kind = TimeTerm::Kind::kPolynomial;
      t.coefficients = {0.0, node.Number("gain")};
      time_terms->push_back(t);
    } else {
      StateTerm s;
      s.kind = StateTerm::Kind::kLinear;
      s.state = arg;
      s.amplitude = node.Number("gain");
      state_terms->push_back(s);
    }
  } else if (type == "exp_sin") {
    node.RejectUnknownKeys({"type", "amplitude", "lambda", "omega", "phase"});
    TimeTerm t;
    t.kind = TimeTerm::Kind::kExpSin;
    t.amplitude = node.Number("amplitude", 1.0);
    t.lambda = node.Number("lambda", 0.0);
    t.omega = node.Number("omega", 0.0);
    t.phase = node.Number("phase", 0.0);
    time_terms->push_back(t);
  } else if (type == "polynomial") {
    node.RejectUnknownKeys({"type", "coefficients"});
    TimeTerm t;
    t.kind = TimeTerm::Kind::kPolynomial;
    t.coefficients = node.Numbers("coefficients");
    time_terms->push_back(t);
  } else if (type == "step") {
    node.RejectUnknownKeys({"type", "time", "value"});
    TimeTerm t;
    t.kind = TimeTerm::Kind::kStep;
    t.t0 = node.Number("time");
    t.value = node.Number("value");
    time_terms->push_back(t);
  } else if (type == "smooth_step") {
    node.RejectUnknownKeys({"type", "start", "end", "value"});
    TimeTerm t;
    t.kind = TimeTerm::Kind::kSmoothStep;
    t.t0 = node.Number("start");
    t.t1 = node.Number("end");
    t.value = node.Number("value");
    if (!(t.t1 > t.t0)) node.Fail("end", "must be after start");
    time_terms->push_back(t);
  } else if (type == "sine_pulse") {
    node.RejectUnknownKeys({"type", "amplitude", "start", "end"});
    TimeTerm t;
    t.kind = TimeTerm::Kind::kSinePulse;
    t.amplitude = node.Number("amplitude");
    t.t0 = node.Number("start");
    t.t1 = node.Number("end");
    if (!(t.t1 > t.t0)) node.Fail("end", "must be after start");
    time_terms->push_back(t);
  } else if (type == "chirp") {
    node.RejectUnknownKeys({"type", "amplitude", "start", "end", "f0_hz", "f1_hz"});
    TimeTerm t;
    t.kind = TimeTerm::Kind::kChirp;
    t.amplitude = node.Number("amplitude");
    t.t0 = node.Number("start");
    t.t1 = node.Number("end");
    t.f0 = node.Number("f0_hz");
    t.f1 = node.Number("f1_hz");
    if (!(t.t1 > t.t0)) node.Fail("end", "must be after start");
    if (t.f0 < 0 || t.f1 < 0) node.Fail("f0_hz", "frequencies must be >= 0");
    time_terms->push_back(t);
  } else if (type == "prbs") {
    node.RejectUnknownKeys(
        {"type", "amplitude", "start", "end", "min_dwell_s", "max_dwell_s", "seed"});
    const double t0 = node.Number("start"), t1 = node.Number("end");
    const double dmin = node.Number("min_dwell_s"), dmax = node.Number("max_dwell_s");
    if (!(t1 > t0)) node.Fail("end", "must be after start");
    if (!(dmin > 0.0)) node.Fail("min_dwell_s", "must be > 0");
    if (!(dmax >= dmin)) node.Fail("max_dwell_s", "must be >= min_dwell_s");
    if ((t1 - t0) / dmin > 1e6) node.Fail("min_dwell_s", "more than 1e6 switches");
    time_terms->push_back(
        TimeTerm::Prbs(node.Number("amplitude"), t0, t1, dmin, dmax, node.Unsigned("seed", 1)));
  } else if (type == "paper") {
    node.RejectUnknownKeys({"type", "a", "omega", "amplitude"});
    const TimeSignal s = TimeSignal::PaperReference(
        node.Number("a", 2.0), node.Number("omega", 0.2), node.Number("amplitude", 1.0));
    for (const TimeTerm& t : s.terms()) time_terms->push_back(t);
  } else {
    node.Fail("type", "unknown term type \"" + type +
                          "\" (expected constant, sin, cos, linear, exp_sin, polynomial, step, "
                          "smooth_step, sine_pulse, chirp, prbs, paper)");
  }
}

void ParseTerms(const Node& parent, const std::string& key, int flags,
                std::vector<TimeTerm>* time_terms, std::vector<StateTerm>* state_terms) {
  if (!parent.Has(key)) return;
  const Json& v = parent.json()[key];
  if (v.is_number()) {  // shorthand: a constant
    TimeTerm t;
    t.kind = TimeTerm::Kind::kConstant;
    t.value = parent.Number(key);
    time_terms->push_back(t);
    return;
  }
  if (v.is_object()) {  // a single term
    ParseTerm(parent.Object(key), flags, time_terms, state_terms);
    return;
  }
  const size_t count = parent.ArraySize(key);
  for (size_t i = 0; i < count; ++i) {
    ParseTerm(parent.Element(key, i), flags, time_terms, state_terms);
  }
}

}  // namespace

TimeSignal ParseTimeSignal(const Node& parent, const std::string& key, bool input) {
  std::vector<TimeTerm> terms;
  ParseTerms(parent, key, input ? kAllowInputOnly : 0, &terms, nullptr);
  return TimeSignal(std::move(terms));
}

Disturbance ParseDisturbance(const Node& parent, const std::string& key, int n) {
  std::vector<TimeTerm> terms;
  std::vector<StateTerm> state_terms;
  ParseTerms(parent, key, kAllowState, &terms, &state_terms);
  for (const StateTerm& s : state_terms) {
    if (s.state >= n) {
      parent.Fail(key, "refers to x" + std::to_string(s.state + 1) +
                           " but the plant has n = " + std::to_string(n));
    }
  }
  return Disturbance(TimeSignal(std::move(terms)), std::move(state_terms));
}

}  // namespace bstune::io

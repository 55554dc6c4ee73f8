// The tuning loop: NLopt (C API, so no exception ever crosses its callback) over the normalised
// free variables, a global phase then a local polish from the best point so far.
#include <nlopt.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <exception>
#include <random>
#include <stdexcept>
#include <string_view>

#include "bstune/format.h"
#include "bstune/tune/tune.h"

namespace bstune {

const char* ToString(Algorithm a) {
  switch (a) {
    case Algorithm::kNone:
      return "none";
    case Algorithm::kDirectL:
      return "DIRECT_L";
    case Algorithm::kCrs2Lm:
      return "CRS2_LM";
    case Algorithm::kMlslLds:
      return "MLSL_LDS";
    case Algorithm::kIsres:
      return "ISRES";
    case Algorithm::kSbplx:
      return "SBPLX";
    case Algorithm::kBobyqa:
      return "BOBYQA";
    case Algorithm::kCobyla:
      return "COBYLA";
    case Algorithm::kNelderMead:
      return "NELDERMEAD";
  }
  return "?";
}

Algorithm AlgorithmFromString(const std::string& name) {
  for (Algorithm a : {Algorithm::kNone, Algorithm::kDirectL, Algorithm::kCrs2Lm,
                      Algorithm::kMlslLds, Algorithm::kIsres, Algorithm::kSbplx, Algorithm::kBobyqa,
                      Algorithm::kCobyla, Algorithm::kNelderMead}) {
    if (name == ToString(a)) return a;
  }
  throw ConfigError(
      "", "",
      "\"" + name +
          "\" is not an algorithm (global: DIRECT_L, CRS2_LM, MLSL_LDS, ISRES; local: "
          "SBPLX, BOBYQA, COBYLA, NELDERMEAD; or none)");
}

bool IsGlobal(Algorithm a) {
  return a == Algorithm::kDirectL || a == Algorithm::kCrs2Lm || a == Algorithm::kMlslLds ||
         a == Algorithm::kIsres;
}

bool TuneOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (global != Algorithm::kNone && !IsGlobal(global)) {
    return fail(std::string("global: ") + ToString(global) + " is a local algorithm");
  }
  if (local != Algorithm::kNone && IsGlobal(local)) {
    return fail(std::string("local: ") + ToString(local) + " is a global algorithm");
  }
  if (global_evaluations < 0 || local_evaluations < 0) {
    return fail("evaluations: must be >= 0");
  }
  if (global_evaluations > kMaxEvaluations || local_evaluations > kMaxEvaluations) {
    return fail("evaluations: at most " + std::to_string(kMaxEvaluations) +
                " per phase (the history keeps a row for each)");
  }
  if (!(max_time_s >= 0.0)) return fail("max_time_s: must be >= 0");
  if (!(local_step > 0.0 && local_step <= 1.0)) return fail("local_step: must be in (0, 1]");
  return true;
}

namespace {

double ToUnit(const TuneVariable& v, double value) {
  if (v.log) return (std::log(value) - std::log(v.min)) / (std::log(v.max) - std::log(v.min));
  return (value - v.min) / (v.max - v.min);
}

double FromUnit(const TuneVariable& v, double u) {
  u = std::clamp(u, 0.0, 1.0);
  if (v.log) return std::exp(std::log(v.min) + u * (std::log(v.max) - std::log(v.min)));
  return v.min + u * (v.max - v.min);
}

nlopt_algorithm NloptAlgorithm(Algorithm a) {
  switch (a) {
    case Algorithm::kDirectL:
      return NLOPT_GN_DIRECT_L;
    case Algorithm::kCrs2Lm:
      return NLOPT_GN_CRS2_LM;
    case Algorithm::kMlslLds:
      return NLOPT_G_MLSL_LDS;
    case Algorithm::kIsres:
      return NLOPT_GN_ISRES;
    case Algorithm::kSbplx:
      return NLOPT_LN_SBPLX;
    case Algorithm::kBobyqa:
      return NLOPT_LN_BOBYQA;
    case Algorithm::kCobyla:
      return NLOPT_LN_COBYLA;
    case Algorithm::kNelderMead:
    case Algorithm::kNone:
      break;
  }
  return NLOPT_LN_NELDERMEAD;
}

using Clock = std::chrono::steady_clock;

struct Context {
  // The origin of the history's elapsed_s: the run's start, moved at each replayed row so that
  // the rows after it continue from the time it recorded.
  Clock::time_point elapsed_origin;

  const TuneOptions* options = nullptr;
  const std::vector<TuneVariable>* free = nullptr;
  const ControllerSpec* start = nullptr;
  CostEvaluator* evaluator = nullptr;
  TuneSummary* summary = nullptr;
  nlopt_opt opt = nullptr;
  Clock::time_point t0;
  const char* phase = "";
  int budget = 0;
  std::vector<double> best_u;
  bool interrupted = false;
  bool reached_stop_value = false;
  // Under a team of ranks the wall-clock budget of a phase is checked here, by the leader for
  // every rank (NLopt's own clock would stop each rank at a different evaluation).
  Clock::time_point phase_t0;
  double phase_time_s = 0.0;
  bool out_of_time = false;
  std::string error;
};

// Whether to stop before the next evaluation: Ctrl-C (interrupted) or, under a team, the
// phase's wall-clock budget (out_of_time), both as the leader sees them, on every rank.
bool StopBeforeEvaluating(Context* ctx) {
  bool stop = ctx->options->stop && ctx->options->stop->load();
  Team& team = ctx->evaluator->team();
  if (team.size() > 1) {  // the leader's decision, on every rank
    const bool late =
        ctx->phase_time_s > 0.0 &&
        std::chrono::duration<double>(Clock::now() - ctx->phase_t0).count() >= ctx->phase_time_s;
    std::string b(1, static_cast<char>('0' + (stop ? 1 : 0) + (late ? 2 : 0)));
    team.Broadcast(&b);
    stop = (b[0] - '0') & 1;
    if ((b[0] - '0') & 2) {
      ctx->out_of_time = true;
      return true;
    }
  }
  if (stop) ctx->interrupted = true;
  return stop;
}

// One evaluated point into the summary: its history row (phase, elapsed time; a row replayed
// from the cache keeps the time it recorded), the best so far, the journal, the progress line and
// the stop value. Returns the cost.
double Book(Context* ctx, const double* u, unsigned n, const ControllerSpec& g, CostBreakdown b,
            const EvaluationCache::Entry* hit, const std::string& phase,
            const double* elapsed_s = nullptr) {
  TuneSummary& s = *ctx->summary;
  ++s.evaluations;
  const bool best = b.total < s.best_cost.total;
  TuneHistoryRow row;
  row.evaluation = s.evaluations;
  row.phase = phase;
  const Clock::time_point now = Clock::now();
  if (hit) {
    ++s.replayed;
    ctx->elapsed_origin = now - std::chrono::duration_cast<Clock::duration>(
                                    std::chrono::duration<double>(hit->elapsed_s));
  }
  row.elapsed_s = hit         ? hit->elapsed_s  // exactly as recorded
                  : elapsed_s ? *elapsed_s
                              : std::chrono::duration<double>(now - ctx->elapsed_origin).count();
  row.spec = g;
  row.best_so_far = best;
  if (best) {
    s.best = g;
    s.best_cost = b;
    ctx->best_u.assign(u, u + n);
  }
  row.cost = std::move(b);
  row.cost.runs.clear();
  s.history.push_back(std::move(row));
  if (ctx->options->record) ctx->options->record(s.history.back());
  if (ctx->options->progress) {
    TuneProgress p;
    p.evaluations = s.evaluations;
    p.budget = ctx->budget;
    p.phase = ctx->phase;
    p.elapsed_s = s.history.back().elapsed_s;
    p.eta_s = s.evaluations > 0
                  ? p.elapsed_s / s.evaluations * std::max(0, ctx->budget - s.evaluations)
                  : 0.0;
    p.latest = &s.history.back().cost;
    p.best = &s.best_cost;
    ctx->options->progress(p);
  }
  if (s.best_cost.total <= ctx->options->stop_value) {
    ctx->reached_stop_value = true;
    if (ctx->opt) nlopt_force_stop(ctx->opt);
  }
  return s.history.back().cost.total;
}

double Objective(unsigned n, const double* u, double* grad, void* data) {
  auto* ctx = static_cast<Context*>(data);
  if (grad) std::fill(grad, grad + n, 0.0);  // derivative-free algorithms only
  try {
    if (StopBeforeEvaluating(ctx)) {
      nlopt_force_stop(ctx->opt);
      return ctx->summary->best_cost.total;
    }
    const ControllerSpec g = SpecFromUnit(*ctx->start, *ctx->free, u);
    const EvaluationCache* cache = ctx->options->cache;
    const EvaluationCache::Entry* hit = cache ? cache->Find(g) : nullptr;
    CostBreakdown b = hit ? hit->cost : ctx->evaluator->Evaluate(g);
    return Book(ctx, u, n, g, std::move(b), hit, ctx->phase);
  } catch (const std::exception& e) {
    ctx->error = e.what();
  } catch (...) {
    ctx->error = "unknown exception";
  }
  nlopt_force_stop(ctx->opt);
  return 1e300;
}

// One NLopt phase from ctx->best_u; returns the NLopt result.
nlopt_result RunPhase(Context* ctx, Algorithm algorithm, int evaluations, double time_s) {
  const unsigned n = static_cast<unsigned>(ctx->free->size());
  nlopt_opt opt = nlopt_create(NloptAlgorithm(algorithm), n);
  nlopt_opt local = nullptr;
  std::vector<double> lb(n, 0.0), ub(n, 1.0);
  nlopt_set_lower_bounds(opt, lb.data());
  nlopt_set_upper_bounds(opt, ub.data());
  nlopt_set_min_objective(opt, Objective, ctx);
  nlopt_set_maxeval(opt, evaluations);
  ctx->phase_time_s = 0.0;
  if (time_s > 0.0 && ctx->evaluator->team().size() > 1) {
    ctx->phase_t0 = Clock::now();
    ctx->phase_time_s = time_s;
  } else if (time_s > 0.0) {
    nlopt_set_maxtime(opt, time_s);
  }
  if (!IsGlobal(algorithm)) {
    nlopt_set_xtol_rel(opt, ctx->options->x_tolerance);
    std::vector<double> step(n, ctx->options->local_step);
    nlopt_set_initial_step(opt, step.data());
  }
  if (algorithm == Algorithm::kMlslLds) {
    local = nlopt_create(NLOPT_LN_SBPLX, n);
    nlopt_set_xtol_rel(local, 1e-3);
    nlopt_set_maxeval(local, std::max(20, evaluations / 10));
    nlopt_set_local_optimizer(opt, local);
  }
  if (algorithm == Algorithm::kIsres || algorithm == Algorithm::kCrs2Lm) {
    nlopt_set_population(opt, 0);  // NLopt's default population size
  }
  ctx->opt = opt;
  std::vector<double> u = ctx->best_u;
  double f = 0.0;
  const nlopt_result result = nlopt_optimize(opt, u.data(), &f);
  ctx->opt = nullptr;
  nlopt_destroy(opt);
  if (local) nlopt_destroy(local);
  return result;
}

// --- When the ranks outnumber the runs of one evaluation: points evaluated whole, in batches ---

// Plain bytes of a cost breakdown (for the results that ranks share).
class Packer {
 public:
  template <typename T>
  void Put(const T& v) {
    out.append(reinterpret_cast<const char*>(&v), sizeof(v));
  }
  void Put(const std::string& v) {
    Put(static_cast<uint64_t>(v.size()));
    out += v;
  }
  void Put(const CostBreakdown& b, bool with_runs) {
    for (double v : {b.total, b.tracking, b.effort, b.noise, b.saturation, b.tracking_raw,
                     b.effort_raw, b.noise_raw, b.chatter, b.chatter_raw}) {
      Put(v);
    }
    Put(static_cast<int64_t>(b.diverged));
    Put(static_cast<int64_t>(b.feasible));
    Put(b.infeasible_reason);
    Put(static_cast<uint64_t>(with_runs ? b.runs.size() : 0));
    if (with_runs) {
      for (const CostBreakdown::Run& r : b.runs) Put(r);
    }
  }
  std::string out;
};

class Unpacker {
 public:
  explicit Unpacker(std::string_view in) : in_(in) {}
  template <typename T>
  T Get() {
    T v;
    if (in_.size() < sizeof(T)) throw std::runtime_error("MPI: a short cost record");
    std::memcpy(&v, in_.data(), sizeof(T));
    in_.remove_prefix(sizeof(T));
    return v;
  }
  std::string GetString() {
    const uint64_t n = Get<uint64_t>();
    if (in_.size() < n) throw std::runtime_error("MPI: a short cost record");
    std::string v(in_.substr(0, n));
    in_.remove_prefix(n);
    return v;
  }
  CostBreakdown GetCost() {
    CostBreakdown b;
    for (double* v : {&b.total, &b.tracking, &b.effort, &b.noise, &b.saturation, &b.tracking_raw,
                      &b.effort_raw, &b.noise_raw, &b.chatter, &b.chatter_raw}) {
      *v = Get<double>();
    }
    b.diverged = static_cast<int>(Get<int64_t>());
    b.feasible = Get<int64_t>() != 0;
    b.infeasible_reason = GetString();
    const uint64_t runs = Get<uint64_t>();
    if (runs > in_.size() / sizeof(CostBreakdown::Run)) {
      throw std::runtime_error("MPI: a short cost record");
    }
    b.runs.resize(runs);
    for (CostBreakdown::Run& r : b.runs) r = Get<CostBreakdown::Run>();
    return b;
  }

 private:
  std::string_view in_;
};

// The radical inverse of k in base b (van der Corput).
double RadicalInverse(uint64_t k, uint64_t b) {
  double inv = 1.0 / static_cast<double>(b), f = inv, r = 0.0;
  for (; k > 0; k /= b, f *= inv) r += f * static_cast<double>(k % b);
  return r;
}

// The global phase as a batch: `evaluations` points of a Halton sequence in the unit box
// (rotated by a shift drawn from the seed), evaluated 2 per rank at a time, each point whole on
// one rank (its threads); the leader gathers and broadcasts the costs, and every rank books them
// in the sequence's order.
void RunBatchGlobal(Context* ctx, int evaluations) {
  static constexpr uint64_t kPrimes[] = {2,  3,  5,  7,  11, 13, 17, 19, 23, 29, 31, 37, 41,
                                         43, 47, 53, 59, 61, 67, 71, 73, 79, 83, 89, 97};
  const unsigned n = static_cast<unsigned>(ctx->free->size());
  Team& team = ctx->evaluator->team();
  std::mt19937_64 random(ctx->options->seed);
  std::vector<double> shift(n);
  for (double& v : shift) v = std::uniform_real_distribution<double>(0.0, 1.0)(random);
  auto point = [&](int k, double* u) {
    for (unsigned i = 0; i < n; ++i) {
      // Beyond 25 variables, further dimensions reuse the primes with another rotation.
      const double h = RadicalInverse(static_cast<uint64_t>(k) + 1, kPrimes[i % 25]);
      u[i] = std::fmod(h + shift[i] + 0.618033988749895 * static_cast<double>(i / 25), 1.0);
    }
  };
  const int batch = 2 * team.size();
  std::vector<double> u(static_cast<size_t>(batch) * n);
  for (int first = 0; first < evaluations; first += batch) {
    if (StopBeforeEvaluating(ctx)) return;
    const int count = std::min(batch, evaluations - first);
    std::vector<ControllerSpec> specs;
    std::vector<const EvaluationCache::Entry*> hits;
    std::vector<int> todo;  // the points the cache does not hold
    for (int k = 0; k < count; ++k) {
      point(first + k, &u[static_cast<size_t>(k) * n]);
      specs.push_back(SpecFromUnit(*ctx->start, *ctx->free, &u[static_cast<size_t>(k) * n]));
      const EvaluationCache* cache = ctx->options->cache;
      hits.push_back(cache ? cache->Find(specs.back()) : nullptr);
      if (!hits.back()) todo.push_back(k);
    }
    std::vector<std::string> packed(todo.size());
    team.Map(
        static_cast<int>(todo.size()), 1,
        [&](int t, int /*worker*/, std::string* out) {
          Packer p;
          p.Put(ctx->evaluator->EvaluateHere(specs[static_cast<size_t>(todo[t])]), true);
          *out = std::move(p.out);
        },
        [&](int t, std::string_view bytes) { packed[static_cast<size_t>(t)] = bytes; });
    std::string all;
    if (team.leader()) {
      for (const std::string& b : packed) all += b;
    }
    team.Broadcast(&all);
    Unpacker in(all);
    for (int k = 0; k < count; ++k) {
      const bool hit = hits[static_cast<size_t>(k)] != nullptr;
      CostBreakdown b = hit ? hits[static_cast<size_t>(k)]->cost : in.GetCost();
      Book(ctx, &u[static_cast<size_t>(k) * n], n, specs[static_cast<size_t>(k)], std::move(b),
           hits[static_cast<size_t>(k)], ctx->phase);
      if (ctx->reached_stop_value) return;
    }
  }
}

// The local phase as G parallel searches, G = ranks / runs of an evaluation (at most the
// distinct points evaluated so far): group g of the ranks (its own team and evaluator, its
// evaluations spread over its ranks) runs the local algorithm with the phase's budget from the
// g-th best point so far. Their rows are booked afterwards, group after group, phase "local/g".
// Returns false when there is one group (the caller runs the phase on the whole team).
bool RunGroupLocal(Context* ctx, Algorithm algorithm, int evaluations, double time_s,
                   nlopt_result* result) {
  Team& team = ctx->evaluator->team();
  const int runs = std::max(1, ctx->evaluator->runs_per_evaluation());
  const unsigned n = static_cast<unsigned>(ctx->free->size());
  // The starts: the best distinct points so far, by cost (ties: the earlier).
  std::vector<std::pair<double, size_t>> order;
  for (size_t i = 0; i < ctx->summary->history.size(); ++i) {
    order.emplace_back(ctx->summary->history[i].cost.total, i);
  }
  std::stable_sort(order.begin(), order.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<std::vector<double>> starts;
  for (const auto& [cost, i] : order) {
    std::vector<double> us = UnitFromSpec(ctx->summary->history[i].spec, *ctx->free);
    if (std::find(starts.begin(), starts.end(), us) == starts.end()) starts.push_back(us);
    if (static_cast<int>(starts.size()) >= team.size() / runs) break;
  }
  const int groups = static_cast<int>(starts.size());
  if (groups <= 1) return false;
  const int color = team.rank() * groups / team.size();
  std::unique_ptr<Team> sub = team.Split(color);
  CostEvaluator evaluator(ctx->evaluator->set(), ctx->evaluator->options(),
                          ctx->evaluator->threads(), sub.get());
  evaluator.SetScales(ctx->evaluator->tracking_scale(), ctx->evaluator->effort_scale(),
                      ctx->evaluator->noise_scale(), ctx->evaluator->chatter_scale());
  TuneOptions options = *ctx->options;
  options.record = nullptr;  // booked below, in group order
  if (color != 0) options.progress = nullptr;
  TuneSummary mine;
  mine.best_cost.total = std::numeric_limits<double>::infinity();
  Context g = *ctx;
  g.options = &options;
  g.evaluator = &evaluator;
  g.summary = &mine;
  g.best_u = starts[static_cast<size_t>(color)];
  g.interrupted = g.out_of_time = false;
  const std::string phase = std::string(ctx->phase) + "/" + std::to_string(color);
  g.phase = phase.c_str();
  const nlopt_result r = RunPhase(&g, algorithm, evaluations, time_s);
  // Every group's rows to every rank: the group leaders' records in rank order (the groups'
  // order; the other ranks add nothing).
  Packer p;
  if (sub->leader()) {
    p.Put(static_cast<int64_t>(r));
    p.Put(static_cast<int64_t>(g.interrupted));
    p.Put(static_cast<int64_t>(g.out_of_time));
    p.Put(static_cast<int64_t>(g.reached_stop_value));
    p.Put(g.error);
    p.Put(static_cast<uint64_t>(mine.history.size()));
    for (const TuneHistoryRow& row : mine.history) {
      for (double v : UnitFromSpec(row.spec, *ctx->free)) p.Put(v);
      p.Put(row.elapsed_s);
      p.Put(row.cost, false);
    }
    p.Put(mine.best_cost, true);
  }
  const std::string all = team.AllGather(p.out);
  Unpacker in(all);
  *result = NLOPT_MAXEVAL_REACHED;
  for (int k = 0; k < groups; ++k) {
    const auto rk = static_cast<nlopt_result>(in.Get<int64_t>());
    if (k == 0 || rk == NLOPT_XTOL_REACHED || rk == NLOPT_FTOL_REACHED) *result = rk;
    ctx->interrupted |= in.Get<int64_t>() != 0;
    ctx->out_of_time |= in.Get<int64_t>() != 0;
    const bool reached = in.Get<int64_t>() != 0;
    const std::string error = in.GetString();
    if (!error.empty() && ctx->error.empty()) ctx->error = error;
    const uint64_t rows = in.Get<uint64_t>();
    const std::string row_phase = std::string(ctx->phase) + "/" + std::to_string(k);
    std::vector<double> u(n);
    for (uint64_t i = 0; i < rows; ++i) {
      for (double& v : u) v = in.Get<double>();
      const double elapsed = in.Get<double>();
      CostBreakdown b = in.GetCost();
      const ControllerSpec spec = SpecFromUnit(*ctx->start, *ctx->free, u.data());
      const EvaluationCache* cache = ctx->options->cache;
      const EvaluationCache::Entry* hit = cache ? cache->Find(spec) : nullptr;
      Book(ctx, u.data(), n, spec, std::move(b), hit, row_phase, &elapsed);
    }
    CostBreakdown best = in.GetCost();
    // The group's best with its per-run breakdown, where it is the best of all.
    if (best.total == ctx->summary->best_cost.total && ctx->summary->best_cost.runs.empty()) {
      ctx->summary->best_cost = std::move(best);
    }
    ctx->reached_stop_value |= reached;
  }
  return true;
}

}  // namespace

ControllerSpec SpecFromUnit(const ControllerSpec& start, const std::vector<TuneVariable>& free,
                            const double* u) {
  ControllerSpec g = start;
  for (size_t i = 0; i < free.size(); ++i) free[i].ref.Set(&g, FromUnit(free[i], u[i]));
  return g;
}

std::vector<double> UnitFromSpec(const ControllerSpec& gains,
                                 const std::vector<TuneVariable>& free) {
  std::vector<double> u;
  for (const TuneVariable& v : free) {
    u.push_back(std::clamp(ToUnit(v, v.ref.Get(gains)), 0.0, 1.0));
  }
  return u;
}

const char* ToString(Termination termination) {
  switch (termination) {
    case Termination::kNotRun:
      return "not run";
    case Termination::kBudget:
      return "budget";
    case Termination::kConverged:
      return "converged";
    case Termination::kStopValue:
      return "stop_value";
    case Termination::kInterrupted:
      return "interrupted";
    case Termination::kError:
      return "error";
    case Termination::kTime:
      return "time";
  }
  return "?";
}

std::string TuneSummary::TerminationText() const {
  if (termination == Termination::kError) return std::string(ToString(termination)) + ": " + error;
  return ToString(termination);
}

std::string TuneSummary::BriefReport() const {
  std::string o = "termination: " + TerminationText() + ", " + std::to_string(evaluations) +
                  " evaluations in " + FormatNumber(time_in_seconds) + " s; cost " +
                  FormatNumber(start_cost.total) + " (start) -> " + FormatNumber(best_cost.total);
  if (start_cost.total > 0.0 && std::isfinite(start_cost.total)) {
    const double change = 100.0 * (1.0 - best_cost.total / start_cost.total);
    o += " (" + FormatNumber(std::abs(change)) + (change >= 0.0 ? " % lower)" : " % higher)");
  }
  return o;
}

void Tune(const TuneOptions& options, const std::vector<TuneVariable>& variables,
          const ControllerSpec& start, CostEvaluator* evaluator, TuneSummary* summary) {
  *summary = TuneSummary{};
  std::string error;
  if (!options.IsValid(&error)) throw ConfigError("", "algorithm", error);
  std::vector<TuneVariable> free;
  for (const TuneVariable& v : variables) {
    if (v.fixed) continue;
    if (!(v.min < v.max) || !std::isfinite(v.min) || !std::isfinite(v.max)) {
      throw ConfigError("", "variables." + v.name, "needs finite min < max");
    }
    if (v.log && !(v.min > 0.0)) {
      throw ConfigError("", "variables." + v.name, "a log-scaled variable needs min > 0");
    }
    free.push_back(v);
    summary->free_names.push_back(v.name);
  }
  Context ctx;
  ctx.options = &options;
  ctx.free = &free;
  ctx.start = &start;
  ctx.evaluator = evaluator;
  ctx.summary = summary;
  ctx.t0 = Clock::now();
  ctx.elapsed_origin = ctx.t0;
  summary->ran = true;
  summary->start = start;

  // The start itself is the first evaluation: the result can never be worse.
  summary->best_cost.total = std::numeric_limits<double>::infinity();
  ctx.best_u = UnitFromSpec(start, free);
  ctx.phase = "start";
  const int budget = 1 + (options.global != Algorithm::kNone ? options.global_evaluations : 0) +
                     (options.local != Algorithm::kNone ? options.local_evaluations : 0);
  ctx.budget = budget;
  {
    // Evaluate the start exactly (not its projection onto the bounds).
    CostBreakdown b = evaluator->Evaluate(start);
    ++summary->evaluations;
    summary->start_cost = b;
    summary->best_cost = b;
    summary->best = start;
    TuneHistoryRow row;
    row.evaluation = 1;
    row.phase = "start";
    row.spec = start;
    row.best_so_far = true;
    row.cost = b;
    row.cost.runs.clear();
    if (options.cache) {
      if (const EvaluationCache::Entry* known = options.cache->Find(start)) {
        if (std::bit_cast<uint64_t>(known->cost.total) != std::bit_cast<uint64_t>(b.total)) {
          throw ConfigError(options.cache->origin(), "cost",
                            "its start costs " + RoundTripNumber(known->cost.total) +
                                ", this job's start " + RoundTripNumber(b.total) +
                                ": it was written by another job, scenario set, model or "
                                "version of bstune (run without --resume to start afresh)");
        }
        row.elapsed_s = known->elapsed_s;
      }
    }
    summary->history.push_back(std::move(row));
    if (options.record) options.record(summary->history.back());
  }

  const double total_evals = std::max(1, options.global_evaluations + options.local_evaluations);
  Termination termination = Termination::kBudget;
  bool out_of_time = false;  // the wall-clock budget stopped a phase (or kept one from running)
  auto run = [&](Algorithm a, int evals, const char* phase) {
    if (a == Algorithm::kNone || evals <= 0 || free.empty()) return;
    if (ctx.interrupted || ctx.reached_stop_value || !ctx.error.empty()) return;
    double time_s = 0.0;
    if (options.max_time_s > 0.0) {
      const double used = std::chrono::duration<double>(Clock::now() - ctx.t0).count();
      if (evaluator->team().Agree(used >= options.max_time_s)) {
        out_of_time = true;
        return;
      }
      const double share = options.max_time_s * evals / total_evals;
      time_s = std::max(0.05, std::min(share, options.max_time_s - used));
    }
    ctx.phase = phase;
    nlopt_srand(options.seed);
    // More ranks than runs in an evaluation: the global phase as a batch of points evaluated
    // whole, the local phase as parallel searches on groups of ranks (docs/cluster.md).
    const bool batch = evaluator->team().size() > evaluator->runs_per_evaluation();
    nlopt_result r = NLOPT_MAXEVAL_REACHED;
    if (batch && IsGlobal(a)) {
      RunBatchGlobal(&ctx, evals);
    } else if (!(batch && !IsGlobal(a) && RunGroupLocal(&ctx, a, evals, time_s, &r))) {
      r = RunPhase(&ctx, a, evals, time_s);
    }
    if (r == NLOPT_XTOL_REACHED || r == NLOPT_FTOL_REACHED) termination = Termination::kConverged;
    if (r == NLOPT_MAXEVAL_REACHED) termination = Termination::kBudget;
    if (r == NLOPT_MAXTIME_REACHED) out_of_time = true;
    if (r < 0 && r != NLOPT_FORCED_STOP && r != NLOPT_ROUNDOFF_LIMITED) {
      summary->warnings.push_back(std::string(phase) + " phase: NLopt returned " +
                                  nlopt_result_to_string(r));
    }
  };
  run(options.global, options.global_evaluations, "global");
  run(options.local, options.local_evaluations, "local");
  if (out_of_time || ctx.out_of_time) termination = Termination::kTime;
  if (ctx.interrupted) termination = Termination::kInterrupted;
  if (ctx.reached_stop_value) termination = Termination::kStopValue;
  if (!ctx.error.empty()) {
    termination = Termination::kError;
    summary->error = ctx.error;
  }
  // A best point replayed from the cache has no per-run breakdown: simulate it once more (the
  // same function, so the same cost to the bit).
  if (options.cache && summary->best_cost.runs.empty() && summary->best_cost.feasible &&
      termination != Termination::kError && termination != Termination::kInterrupted) {
    CostBreakdown b = evaluator->Evaluate(summary->best);
    if (std::bit_cast<uint64_t>(b.total) != std::bit_cast<uint64_t>(summary->best_cost.total)) {
      throw ConfigError(options.cache->origin(), "cost",
                        "the best point replayed costs " +
                            RoundTripNumber(summary->best_cost.total) + " there, " +
                            RoundTripNumber(b.total) + " now: the history is not this job's");
    }
    summary->best_cost = std::move(b);
  }
  summary->termination = termination;
  summary->time_in_seconds = std::chrono::duration<double>(Clock::now() - ctx.t0).count();
}

EvaluationCache::EvaluationCache(std::vector<ParamRef> refs, std::string origin)
    : refs_(std::move(refs)), origin_(std::move(origin)) {}

std::vector<uint64_t> EvaluationCache::Key(S2dSourceKind source, const double* values) const {
  std::vector<uint64_t> key;
  key.reserve(refs_.size() + 1);
  key.push_back(static_cast<uint64_t>(source));
  for (size_t i = 0; i < refs_.size(); ++i) key.push_back(std::bit_cast<uint64_t>(values[i]));
  return key;
}

void EvaluationCache::Add(S2dSourceKind source, const std::vector<double>& values, Entry entry) {
  if (values.size() != refs_.size()) {
    throw std::invalid_argument("EvaluationCache::Add: " + std::to_string(values.size()) +
                                " values for " + std::to_string(refs_.size()) + " parameters");
  }
  entry.cost.runs.clear();
  entries_.insert_or_assign(Key(source, values.data()), std::move(entry));
}

const EvaluationCache::Entry* EvaluationCache::Find(const ControllerSpec& spec) const {
  std::vector<double> values(refs_.size());
  for (size_t i = 0; i < refs_.size(); ++i) values[i] = refs_[i].Get(spec);
  const auto it = entries_.find(Key(spec.gains.s2d.kind, values.data()));
  return it == entries_.end() ? nullptr : &it->second;
}

}  // namespace bstune

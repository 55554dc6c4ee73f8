// The evaluations a resumed tuning run replays (EvaluationCache, tune.h): each evaluated point's
// cost, keyed by its ṡ₂d source and the exact bits of the free variables.
#include <bit>
#include <stdexcept>
#include <string>

#include "bstune/tune/tune.h"

namespace bstune {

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

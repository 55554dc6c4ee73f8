#include "bstune/sim/trace.h"

#include <stdexcept>

namespace bstune {

void Trace::Reset(std::vector<std::string> columns, int capacity_rows) {
  columns_ = std::move(columns);
  capacity_ = capacity_rows;
  data_.assign(static_cast<size_t>(capacity_rows) * columns_.size(), 0.0);
  rows_ = 0;
}

int Trace::Column(const std::string& name) const {
  for (size_t i = 0; i < columns_.size(); ++i) {
    if (columns_[i] == name) return static_cast<int>(i);
  }
  throw std::out_of_range("trace has no column '" + name + "'");
}

bool Trace::HasColumn(const std::string& name) const {
  for (const std::string& c : columns_) {
    if (c == name) return true;
  }
  return false;
}

std::vector<double> Trace::ColumnValues(const std::string& name) const {
  const int c = Column(name);
  std::vector<double> values(static_cast<size_t>(rows_));
  for (int k = 0; k < rows_; ++k) values[static_cast<size_t>(k)] = (*this)(k, c);
  return values;
}

}  // namespace bstune

// A recorded time series: named columns, one row per controller sample, stored row-major in one
// buffer that is allocated once (Reserve) so recording never allocates inside a run.
#pragma once

#include <atomic>
#include <string>
#include <vector>

namespace bstune {

/// How far a run has recorded its trace, for a writer that formats the rows while the run goes
/// on (RunOptions::trace_progress, WriteTraceCsv): `rows` complete rows, published after each
/// (release), and `done` once the run has ended (the last `rows` stored before it).
struct TraceProgress {
  std::atomic<int> rows{0};
  std::atomic<bool> done{false};
};

class Trace {
 public:
  /// Sets the columns and allocates room for `capacity_rows` rows; clears the rows.
  void Reset(std::vector<std::string> columns, int capacity_rows);
  /// Drops the rows, keeps columns and capacity.
  void Clear() { rows_ = 0; }

  int rows() const { return rows_; }
  int cols() const { return static_cast<int>(columns_.size()); }
  int capacity() const { return capacity_; }
  const std::vector<std::string>& columns() const { return columns_; }
  /// Index of a column; throws std::out_of_range if absent.
  int Column(const std::string& name) const;
  bool HasColumn(const std::string& name) const;

  double operator()(int row, int col) const {
    return data_[static_cast<size_t>(row) * cols() + col];
  }
  /// Appends a row and returns a pointer to its cols() entries, or nullptr when full.
  double* AppendRow() {
    if (rows_ >= capacity_) return nullptr;
    return &data_[static_cast<size_t>(rows_++) * cols()];
  }
  /// The rows, row after row (rows() × cols() doubles): column c of row r at r·cols() + c.
  const double* data() const { return data_.data(); }
  /// Column as a vector (allocates; for tests and output).
  std::vector<double> ColumnValues(const std::string& name) const;

 private:
  std::vector<std::string> columns_;
  std::vector<double> data_;
  int rows_ = 0;
  int capacity_ = 0;
};

}  // namespace bstune

// Reading back the CSV journals a run writes as it goes (the tuning history, bench's
// metrics.journal.csv): complete lines after a fixed header, cells split at commas, numbers in
// round-trip digits. Private to io/.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace bstune::io {

/// One row of a journal, its cells, and errors that name path:line:column and the column.
class JournalRow {
 public:
  /// `where` is "path:line"; `column_name(c)` names column c in errors. With a `salt`, the
  /// last cell is the row's check (RowCheck) and must match the cells before it.
  JournalRow(std::string where, std::string_view line, size_t expected_cells,
             std::function<std::string(size_t)> column_name,
             std::optional<uint64_t> salt = std::nullopt);

  std::string_view cell(size_t c) const { return cells_[c]; }
  /// A finite number, or NaN for an empty cell.
  double Number(size_t c) const;
  /// A finite number (not empty).
  double RequiredNumber(size_t c) const;
  long long Integer(size_t c, long long lo, long long hi) const;
  [[noreturn]] void Fail(size_t c, const std::string& what) const;

 private:
  std::string where_;
  std::vector<std::string_view> cells_;
  std::function<std::string(size_t)> column_name_;
};

/// A fingerprint or check as the journals write it: 16 hex digits.
std::string Hex16(uint64_t v);
/// The check that ends a journal row: FNV-1a of the row before it (through its last comma),
/// from `salt` (the fingerprint of the job that wrote it), in 16 hex digits. One digit edited in
/// a row, or a row of another job, fails it.
std::string RowCheck(std::string_view row_through_comma, uint64_t salt);
/// `row` (no '\n'), its check cell and '\n'.
std::string WithRowCheck(std::string row, uint64_t salt);

/// Checks that `text` (read from `origin`) begins with `header` (else ConfigError at origin:1
/// with `mismatch`) and calls `row(line_number, line)` for every complete line after it: a
/// partial last line, from a killed run, is dropped.
void ForEachJournalLine(std::string_view text, const std::string& origin, const std::string& header,
                        const std::string& mismatch,
                        const std::function<void(int, std::string_view)>& row);

}  // namespace bstune::io

#include "journal_csv.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <limits>

#include "bstune/common.h"
#include "bstune/io/bench_io.h"

namespace bstune::io {

JournalRow::JournalRow(std::string where, std::string_view line, size_t expected_cells,
                       std::function<std::string(size_t)> column_name, std::optional<uint64_t> salt)
    : where_(std::move(where)), column_name_(std::move(column_name)) {
  for (size_t a = 0;;) {
    const size_t b = line.find(',', a);
    cells_.push_back(line.substr(a, b == std::string_view::npos ? std::string_view::npos : b - a));
    if (b == std::string_view::npos) break;
    a = b + 1;
  }
  if (cells_.size() != expected_cells) {
    throw ConfigError(
        where_, "",
        std::to_string(cells_.size()) + " cells, the header has " + std::to_string(expected_cells));
  }
  if (salt) {
    const std::string_view check = cells_.back();
    const std::string_view before = line.substr(0, line.size() - check.size());
    if (check != RowCheck(before, *salt)) {
      Fail(cells_.size() - 1,
           "the row does not match its check: a cell was edited, or the row is another job's");
    }
  }
}

std::string Hex16(uint64_t v) {
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(v));
  return hex;
}

std::string RowCheck(std::string_view row_through_comma, uint64_t salt) {
  return Hex16(Fnv1a(row_through_comma, salt));
}

std::string WithRowCheck(std::string row, uint64_t salt) {
  row += ',';
  row += RowCheck(row, salt);
  return row + "\n";
}

void JournalRow::Fail(size_t c, const std::string& what) const {
  throw ConfigError(where_ + ":" + std::to_string(c + 1), column_name_ ? column_name_(c) : "",
                    what + " (\"" + std::string(cells_[c]) + "\")");
}

double JournalRow::Number(size_t c) const {
  const std::string_view cell = cells_[c];
  if (cell.empty()) return std::numeric_limits<double>::quiet_NaN();
  double v = 0.0;
  const auto r = std::from_chars(cell.data(), cell.data() + cell.size(), v);
  if (r.ec != std::errc() || r.ptr != cell.data() + cell.size() || !std::isfinite(v)) {
    Fail(c, "not a number");
  }
  return v;
}

double JournalRow::RequiredNumber(size_t c) const {
  const double v = Number(c);
  if (!std::isfinite(v)) Fail(c, "a number is needed");
  return v;
}

long long JournalRow::Integer(size_t c, long long lo, long long hi) const {
  const std::string_view cell = cells_[c];
  long long v = 0;
  const auto r = std::from_chars(cell.data(), cell.data() + cell.size(), v);
  if (r.ec != std::errc() || r.ptr != cell.data() + cell.size() || v < lo || v > hi) {
    Fail(c, "not an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return v;
}

void ForEachJournalLine(std::string_view text, const std::string& origin, const std::string& header,
                        const std::string& mismatch,
                        const std::function<void(int, std::string_view)>& row) {
  // Only complete lines: a killed run may have left a partial last one.
  const size_t last = text.rfind('\n');
  text = text.substr(0, last == std::string_view::npos ? 0 : last + 1);
  if (text.substr(0, header.size()) != header) throw ConfigError(origin + ":1", "", mismatch);
  int line_no = 1 + static_cast<int>(std::count(header.begin(), header.end(), '\n'));
  for (size_t pos = header.size(); pos < text.size(); ++line_no) {
    const size_t end = text.find('\n', pos);
    row(line_no, text.substr(pos, end - pos));
    pos = end + 1;
  }
}

}  // namespace bstune::io

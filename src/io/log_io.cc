#include "bstune/io/log_io.h"

#include <charconv>
#include <cmath>
#include <numeric>
#include <string_view>

#include "bstune/common.h"
#include "bstune/io/atomic_file.h"

namespace bstune {

namespace {

std::vector<std::string_view> SplitFields(std::string_view line) {
  std::vector<std::string_view> fields;
  size_t start = 0;
  while (true) {
    const size_t comma = line.find(',', start);
    std::string_view f =
        line.substr(start, comma == std::string_view::npos ? line.npos : comma - start);
    while (!f.empty() && (f.front() == ' ' || f.front() == '\t')) f.remove_prefix(1);
    while (!f.empty() && (f.back() == ' ' || f.back() == '\t' || f.back() == '\r'))
      f.remove_suffix(1);
    fields.push_back(f);
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return fields;
}

// Optional columns of the schema (read as numbers); anything else is ignored.
bool IsKnownOptional(const std::string& name) {
  for (const char* known : {"yaw_rate", "ay", "c0", "c1", "c2", "c3", "bank", "e1_true", "e2_true",
                            "e3_true", "e4_true", "steering_wheel"}) {
    if (name == known) return true;
  }
  return false;
}

}  // namespace

VehicleLog ParseVehicleLog(const std::string& text, const std::string& origin) {
  VehicleLog log;
  log.path = origin;
  auto fail = [&](size_t line, const std::string& message) -> void {
    throw ConfigError(origin + ":" + std::to_string(line), "", message);
  };
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) {
    throw ConfigError(origin, "", "empty file (expected a header row and data)");
  }
  std::vector<std::string> header;
  std::vector<int> role;  // per column: 0..8 required index, 100 optional, -1 ignored
  std::vector<std::vector<double>*> target;
  size_t line_no = 0, pos = 0;
  if (text.rfind("\xEF\xBB\xBF", 0) == 0) pos = 3;  // a UTF-8 byte-order mark (spreadsheets)
  double t_prev = 0.0;
  size_t t_prev_line = 0;
  while (pos <= text.size()) {
    const size_t end = text.find('\n', pos);
    std::string_view line(text.data() + pos, (end == std::string::npos ? text.size() : end) - pos);
    pos = end == std::string::npos ? text.size() + 1 : end + 1;
    ++line_no;
    if (line.size() > kMaxLogLineBytes) {
      fail(line_no, "a line longer than " + std::to_string(kMaxLogLineBytes >> 10) + " KiB");
    }
    std::string_view trimmed = line;
    while (!trimmed.empty() && (trimmed.back() == '\r' || trimmed.back() == ' '))
      trimmed.remove_suffix(1);
    if (trimmed.empty()) continue;
    if (trimmed.front() == '#') {
      log.comments.emplace_back(trimmed.substr(1));
      continue;
    }
    const std::vector<std::string_view> fields = SplitFields(trimmed);
    if (header.empty()) {  // the header row
      for (std::string_view f : fields) {
        if (f.size() >= 2 && f.front() == '"' && f.back() == '"') f = f.substr(1, f.size() - 2);
        header.emplace_back(f);  // a quoted name ("t", as spreadsheets write it) is the name
      }
      for (size_t c = 0; c < header.size(); ++c) {
        for (size_t d = 0; d < c; ++d) {
          if (header[c] == header[d]) fail(line_no, "column '" + header[c] + "' appears twice");
        }
      }
      for (const char* required : kRequiredLogColumns) {
        bool found = false;
        for (const std::string& h : header) found = found || h == required;
        if (!found) {
          fail(line_no, std::string("missing required column '") + required +
                            "' (required: t, vx, delta, psi_dot_des, F_bs, e1, e2, e3, e4)");
        }
      }
      for (const std::string& h : header) {
        std::vector<double>* dest = nullptr;
        if (h == "t")
          dest = &log.t;
        else if (h == "vx")
          dest = &log.vx;
        else if (h == "delta")
          dest = &log.delta;
        else if (h == "psi_dot_des")
          dest = &log.psi_dot_des;
        else if (h == "F_bs")
          dest = &log.F_bs;
        else if (h == "e1")
          dest = &log.e[0];
        else if (h == "e2")
          dest = &log.e[1];
        else if (h == "e3")
          dest = &log.e[2];
        else if (h == "e4")
          dest = &log.e[3];
        else if (IsKnownOptional(h))
          dest = &log.optional[h];
        target.push_back(dest);
      }
      continue;
    }
    if (log.t.size() >= kMaxLogRows) {
      fail(line_no,
           "more than " + std::to_string(kMaxLogRows) + " data rows (split the log into drives)");
    }
    if (fields.size() != header.size()) {
      fail(line_no, std::to_string(fields.size()) + " fields, but the header has " +
                        std::to_string(header.size()));
    }
    for (size_t c = 0; c < fields.size(); ++c) {
      if (!target[c]) continue;
      const std::string_view f = fields[c];
      double v = 0.0;
      const auto [ptr, ec] = std::from_chars(f.data(), f.data() + f.size(), v);
      const std::string where =
          "column '" + header[c] + "' (field " + std::to_string(c + 1) + "): ";
      if (f.empty()) fail(line_no, where + "empty");
      if (ec != std::errc() || ptr != f.data() + f.size()) {
        fail(line_no, where + "not a number: '" + std::string(f) + "'");
      }
      if (std::isnan(v)) fail(line_no, where + "NaN");
      if (!std::isfinite(v)) fail(line_no, where + "not finite");
      target[c]->push_back(v);
    }
    log.line.push_back(line_no);
    const double t = log.t.back();
    if (log.t.size() > 1 && !(t > t_prev)) {
      fail(line_no, "column 't': time does not increase (" + std::to_string(t) + " after " +
                        std::to_string(t_prev) + " at line " + std::to_string(t_prev_line) + ")");
    }
    t_prev = t;
    t_prev_line = line_no;
  }
  if (header.empty()) throw ConfigError(origin, "", "no header row (only comments)");
  if (log.t.empty()) throw ConfigError(origin, "", "no data rows after the header");
  return log;
}

VehicleLog ReadVehicleLog(const std::string& path) {
  std::string text;
  try {
    text = ReadFile(path, kMaxLogBytes);
  } catch (const std::exception& e) {
    throw ConfigError(e.what());
  }
  return ParseVehicleLog(text, path);
}

}  // namespace bstune

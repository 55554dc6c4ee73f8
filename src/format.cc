#include "bstune/format.h"

#include <charconv>
#include <cmath>
#include <cstdio>

namespace bstune {

namespace {

std::string Printf(double v, const char* format) {
  char buffer[64];
  const int n = std::snprintf(buffer, sizeof buffer, format, v);
  return n < 0 ? std::string()
               : std::string(buffer, static_cast<size_t>(n) < sizeof buffer ? static_cast<size_t>(n)
                                                                            : sizeof buffer - 1);
}

}  // namespace

std::string FormatNumber(double v, const char* printf_format) {
  if (!std::isfinite(v)) return std::string(kMissingNumber);
  return Printf(v, printf_format);
}

std::string CsvNumber(double v, const char* printf_format) {
  if (!std::isfinite(v)) return "";
  return Printf(v, printf_format);
}

std::string RoundTripNumber(double v) {
  if (!std::isfinite(v)) return "";
  char buffer[32];
  const auto r = std::to_chars(buffer, buffer + sizeof buffer, v);
  return std::string(buffer, r.ptr);
}

std::string CsvText(std::string_view text, bool quote) {
  if (!quote && text.find_first_of(",\"\r\n") == std::string_view::npos) {
    return std::string(text);
  }
  std::string o = "\"";
  for (char c : text) {
    if (c == '"') o += '"';
    o += c;
  }
  return o + "\"";
}

}  // namespace bstune

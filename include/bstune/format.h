// The one number formatter: how bstune prints a number for people and in CSV files, and the one
// spelling of a value that does not exist (a non-finite number) in each medium — "—" in text
// (reports, the console, messages), an empty cell in CSV, null in JSON (io's JSON writer).
// (trace.csv, the tuning history and the bench journal write round-trip digits: RoundTripNumber.)
#pragma once

#include <string>
#include <string_view>

namespace bstune {

/// What a non-finite number is in text.
inline constexpr std::string_view kMissingNumber = "—";

/// v with a printf format for one double (default: 4 significant digits), or kMissingNumber
/// when v is not finite.
std::string FormatNumber(double v, const char* printf_format = "%.4g");

/// v as a CSV cell (default: 10 significant digits), empty when v is not finite.
std::string CsvNumber(double v, const char* printf_format = "%.10g");

/// Text as a CSV cell (RFC 4180): as it is, or in double quotes with each quote doubled when it
/// holds a comma, a quote, a CR or an LF (or always, with `quote`).
std::string CsvText(std::string_view text, bool quote = false);

/// v as a CSV cell in the shortest digits that read back as exactly v (std::to_chars), empty
/// when v is not finite: for files that are read back (a tuning history, a bench journal).
std::string RoundTripNumber(double v);

}  // namespace bstune

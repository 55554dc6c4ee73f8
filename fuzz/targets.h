// The fuzz targets of bstune's parsers (fuzz/targets.cc); each libFuzzer binary runs one.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace bstune::fuzz {

struct Target {
  std::string_view name;  ///< also the binary (fuzz_NAME) and its corpus (fuzz/corpus/NAME)
  void (*parse)(const std::string& text);
};

/// Every target, by name.
const std::vector<Target>& Targets();

/// One execution of the target `name` on the input: the parser's ConfigError is caught (the
/// expected answer to bad input), anything else escapes to libFuzzer.
int RunOne(std::string_view name, const uint8_t* data, size_t size);

}  // namespace bstune::fuzz

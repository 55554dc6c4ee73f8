// Atomic output files: write to a temporary file beside the target, then rename, so a reader
// never sees a half-written file (DESIGN: "Every output file is written atomically").
#pragma once

#include <filesystem>
#include <string>

namespace bstune {

/// Writes `contents` to `path` atomically. Creates missing parent directories. Throws
/// std::runtime_error naming the file on failure.
void WriteFileAtomic(const std::filesystem::path& path, const std::string& contents);

/// A temporary path beside `path` (same directory, so rename is atomic).
std::filesystem::path TemporaryPathFor(const std::filesystem::path& path);

/// Reads a whole file; throws std::runtime_error naming the file on failure.
std::string ReadFile(const std::filesystem::path& path);

}  // namespace bstune

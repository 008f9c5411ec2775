// Writing files so that an interrupted run never leaves a truncated one.
#pragma once

#include <string>
#include <string_view>

namespace rapport::grammar {

// Writes `content` to a temporary file beside `path`, flushes it to disk and renames it over
// `path`. Throws IoError; on failure `path` is untouched and no temporary file remains.
void write_file_atomically(const std::string& path, std::string_view content);

// A short fingerprint of a file's content (FNV-1a, 64 bits, in hex): tells whether a file is
// the one a recorded state belongs to. Not for security.
std::string content_hash(std::string_view content);

} // namespace rapport::grammar

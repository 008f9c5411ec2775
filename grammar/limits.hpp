// Caps on what a reader accepts, each reported with a clear diagnostic (README, "Limits").
#pragma once

#include <cstddef>

namespace rapport::grammar {

constexpr std::size_t max_file_bytes = 64u << 20; // one domain or rule file
constexpr std::size_t max_identifier_bytes = 256; // a name of anything
constexpr std::size_t max_statements = 2'000'000; // statements of one rule file

} // namespace rapport::grammar

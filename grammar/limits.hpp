// Caps on what a reader of domain and rule files accepts, each reported with a clear
// diagnostic (README, "Limits"). The limits of the model itself, such as the length of a name,
// are in rules/limits.hpp.
#pragma once

#include "rules/limits.hpp"

#include <cstddef>

namespace rapport::grammar {

constexpr std::size_t max_file_bytes = 64u << 20; // one domain or rule file
constexpr std::size_t max_statements = 2'000'000; // statements of one rule file

} // namespace rapport::grammar

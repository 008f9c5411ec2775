// Traces as JSON Lines (docs/formats.md#traces).
#pragma once

#include "rules/trace.hpp"

#include <string>
#include <string_view>
#include <variant>

namespace rapport::kb {

constexpr std::size_t max_trace_line_bytes = 16u << 20;
constexpr std::size_t max_json_depth = 16;

// What is said of a line longer than max_trace_line_bytes.
std::string line_too_long_message();

// A parsed trace, or what is wrong with the line (`obsels[2].kind: ...`).
std::variant<Trace, TraceError> parse_trace_line(std::string_view line);

// One line of JSON, keys in the order of docs/formats.md#traces, no trailing newline.
std::string to_json_line(const Trace& trace);

// Orders profile and env attributes as the domain declares them, and drops the profile's nulls
// (an attribute left out is unknown too), so that the same trace written with keys in another
// order, or with a null instead of nothing, is recognised as the same.
void canonicalize(Trace& trace, const Domain& domain);

} // namespace rapport::kb

#include "tests/fuzz/fuzz.hpp"

#include "grammar/printer.hpp"
#include "grammar/reader.hpp"
#include "kb/trace_json.hpp"
#include "rules/trace.hpp"

#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>
#include <variant>

namespace rapport::fuzz {

namespace {

// An invariant broke: say which and stop, so that the fuzzer keeps the input.
[[noreturn]] void broken(const char* what) {
    std::fprintf(stderr, "fuzz invariant broken: %s\n", what);
    std::abort();
}

// The domain the rule and trace targets read against: the bundled example, which the golden
// rule files and traces use too.
const Domain& example() {
    static const Domain domain = [] {
        Diagnostics diagnostics;
        const auto file = grammar::load_source(
            RAPPORT_SOURCE_DIR "/examples/video_projection/video.domain", diagnostics);
        if (!file) broken("the example domain does not load");
        auto read = grammar::read_domain(*file, diagnostics);
        if (!read) broken("the example domain does not read");
        return *read;
    }();
    return domain;
}

std::string text_of(const std::uint8_t* data, std::size_t size) {
    return std::string(reinterpret_cast<const char*>(data), size);
}

} // namespace

int domain(const std::uint8_t* data, std::size_t size) {
    Diagnostics diagnostics;
    const auto read = grammar::read_domain({"fuzz.domain", text_of(data, size)}, diagnostics);
    if (!read) return 0;
    const std::string printed = grammar::print_domain(*read);
    Diagnostics again;
    const auto back = grammar::read_domain({"printed.domain", printed}, again);
    if (!back) broken("a printed domain does not read back");
    if (!(*back == *read)) broken("a printed domain reads back as another");
    if (grammar::print_domain(*back) != printed) broken("printing a domain is not idempotent");
    return 0;
}

int rules(const std::uint8_t* data, std::size_t size) {
    Diagnostics diagnostics;
    const auto read =
        grammar::read_rules({"fuzz.rules", text_of(data, size)}, example(), diagnostics);
    if (!read) return 0;
    const std::string printed = grammar::print_rules(*read, example());
    Diagnostics again;
    const auto back = grammar::read_rules({"printed.rules", printed}, example(), again);
    if (!back) broken("a printed rule file does not read back");
    if (!(*back == *read)) broken("a printed rule file reads back as another");
    if (grammar::print_rules(*back, example()) != printed)
        broken("printing a rule file is not idempotent");
    return 0;
}

int traces(const std::uint8_t* data, std::size_t size) {
    const std::string_view all(reinterpret_cast<const char*>(data), size);
    for (std::size_t begin = 0; begin <= all.size();) {
        std::size_t end = all.find('\n', begin);
        if (end == std::string_view::npos) end = all.size();
        const std::string_view line = all.substr(begin, end - begin);
        begin = end + 1;
        auto parsed = kb::parse_trace_line(line);
        if (!std::holds_alternative<Trace>(parsed)) continue;
        Trace trace = std::get<Trace>(parsed);
        if (!validate_trace(trace, example()).empty()) continue;
        kb::canonicalize(trace, example());
        const auto rewards = extract_feedback_rewards(trace, example());
        // What ingest stores must read back as the same trace (JSON objects keep no order, so
        // in canonical order again).
        auto back = kb::parse_trace_line(kb::to_json_line(trace));
        if (!std::holds_alternative<Trace>(back)) broken("a stored trace does not read back");
        Trace& stored = std::get<Trace>(back);
        kb::canonicalize(stored, example());
        if (!(stored == trace)) broken("a stored trace reads back as another");
        if (extract_feedback_rewards(stored, example()) != rewards)
            broken("a stored trace gives other feedback rewards");
    }
    return 0;
}

} // namespace rapport::fuzz

#ifdef RAPPORT_LIBFUZZER
extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    return rapport::fuzz::RAPPORT_LIBFUZZER(data, size);
}
#endif

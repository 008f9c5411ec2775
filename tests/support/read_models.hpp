// Reading models from text in tests: the diagnostics are shown when a text does not read.
#pragma once

#include "grammar/reader.hpp"

#include <doctest/doctest.h>

#include <optional>
#include <string>
#include <utility>

namespace rapport::testing {

// What a reader returned, after showing its diagnostics; fails the test if it read nothing.
template <class T>
T required(std::optional<T> read, const Diagnostics& d) {
    for (const auto& item : d.items())
        MESSAGE(render(item));
    REQUIRE(read);
    return std::move(*read);
}

inline Domain read_domain(const std::string& text) {
    Diagnostics d;
    return required(grammar::read_domain({"t.domain", text}, d), d);
}

inline Domain read_domain_file(const std::string& path) {
    Diagnostics d;
    const auto source = required(grammar::load_source(path, d), d);
    return required(grammar::read_domain(source, d), d);
}

inline RuleBase read_rules(const std::string& text, const Domain& domain) {
    Diagnostics d;
    return required(grammar::read_rules({"t.rules", text}, domain, d), d);
}

inline RuleBase read_rules_file(const std::string& path, const Domain& domain) {
    Diagnostics d;
    const auto source = required(grammar::load_source(path, d), d);
    return required(grammar::read_rules(source, domain, d), d);
}

} // namespace rapport::testing

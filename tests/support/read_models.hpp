// Reading models from text in tests: the diagnostics are shown when a text does not read.
#pragma once

#include "grammar/reader.hpp"

#include <doctest/doctest.h>

#include <string>

namespace rapport::testing {

inline Domain read_domain(const std::string& text) {
    Diagnostics d;
    auto domain = grammar::read_domain({"t.domain", text}, d);
    for (const auto& item : d.items())
        MESSAGE(render(item));
    REQUIRE(domain);
    return *domain;
}

inline RuleBase read_rules(const std::string& text, const Domain& domain) {
    Diagnostics d;
    auto rules = grammar::read_rules({"t.rules", text}, domain, d);
    for (const auto& item : d.items())
        MESSAGE(render(item));
    REQUIRE(rules);
    return *rules;
}

} // namespace rapport::testing

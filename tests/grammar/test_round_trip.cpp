// Properties of reading and printing over random models: read(print(x)) == x, and printing
// is idempotent.
#include "grammar/printer.hpp"
#include "grammar/reader.hpp"
#include "tests/support/random_models.hpp"

#include <doctest/doctest.h>

using namespace rapport;

namespace {
std::string rendered(const Diagnostics& d) {
    std::string s;
    for (const auto& item : d.items())
        s += render(item);
    return s;
}
} // namespace

TEST_CASE("printed domains read back to the same model, 1000 random domains") {
    testing::RandomModels random(20261213);
    for (int round = 0; round < 1000; ++round) {
        const Domain domain = random.domain();
        const std::string text = grammar::print_domain(domain);
        Diagnostics diagnostics;
        const auto back = grammar::read_domain({"random.domain", text}, diagnostics);
        INFO("round ", round, "\n", text, rendered(diagnostics));
        REQUIRE(back.has_value());
        CHECK(*back == domain);
        CHECK(grammar::print_domain(*back) == text);
    }
}

TEST_CASE("printed rule bases read back to the same model, 1000 random rule bases") {
    testing::RandomModels random(7);
    int statements = 0;
    for (int round = 0; round < 1000; ++round) {
        const Domain domain = random.domain();
        const Schema schema(domain, random.uniform(0, domain.activities.size() - 1));
        const RuleBase rules = random.rule_base(schema);
        statements += static_cast<int>(rules.statements.size());
        const std::string text = grammar::print_rules(rules, domain);
        Diagnostics diagnostics;
        const auto back = grammar::read_rules({"random.rules", text}, domain, diagnostics);
        INFO("round ", round, "\n", grammar::print_domain(domain), "\n", text,
             rendered(diagnostics));
        REQUIRE(back.has_value());
        CHECK(*back == rules);
        CHECK(grammar::print_rules(*back, domain) == text);
    }
    CHECK(statements > 5000); // the generator really produces rules
}

TEST_CASE("formatting a hand-written file is idempotent") {
    const std::string domain_text = "profile{a:x|y|z b:u|v}feedback{ok=+1 ko=-0.25}"
                                    "activity act{context{c:p|q}phase one:go|stop # trailing\n"
                                    "phase two: end}";
    Diagnostics d;
    const auto domain = grammar::read_domain({"t.domain", domain_text}, d);
    REQUIRE(domain);
    const std::string rules_text = "rules for act  reward go when b=v and a in {z,x} => 0.50\n"
                                   "# lead\nforbid stop when a != y important go: b, a like end";
    const auto rules = grammar::read_rules({"t.rules", rules_text}, *domain, d);
    REQUIRE(rules);
    const std::string once = grammar::print_rules(*rules, *domain);
    CHECK(once == "rules for act\n\nimportant go: a, b\n\n# lead\nforbid stop when a != y\n\n"
                  "reward go when a != y and b = v => +0.5\n\nlike end\n");
    const auto again = grammar::read_rules({"t.rules", once}, *domain, d);
    REQUIRE(again);
    CHECK(grammar::print_rules(*again, *domain) == once);
}

TEST_CASE("numbers print with the fewest digits that read back") {
    CHECK(grammar::format_number(1) == "+1");
    CHECK(grammar::format_number(-0.5) == "-0.5");
    CHECK(grammar::format_number(0) == "+0");
    CHECK(grammar::format_number(-0.0) == "+0");
    CHECK(grammar::format_number(0.1) == "+0.1");
    CHECK(grammar::format_number(1.0 / 3.0) == "+0.3333333333333333");
}

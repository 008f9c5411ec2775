// Properties of reading and printing over random models: read(print(x)) == x, and printing
// is idempotent.
#include "grammar/printer.hpp"
#include "grammar/reader.hpp"
#include "tests/support/random_models.hpp"

#include <doctest/doctest.h>

#include <map>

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
        const RuleBase rules = random.rule_base(schema, round % 2 == 1); // odd: with users
        statements += static_cast<int>(rules.statements.size());
        const std::string text = grammar::print_rules(rules, domain);
        Diagnostics diagnostics;
        const auto back = grammar::read_rules({"random.rules", text}, domain, diagnostics);
        INFO("round ", round, "\n", grammar::print_domain(domain), "\n", text,
             rendered(diagnostics));
        REQUIRE(back.has_value());
        CHECK(*back == rules);
        CHECK(grammar::print_rules(*back, domain) == text);
        // The lines the printer says each statement is on are the ones it is read from.
        std::vector<std::uint32_t> lines;
        CHECK(grammar::print_rules(rules, domain, &lines) == text);
        REQUIRE(lines.size() == rules.statements.size());
        std::map<std::uint32_t, const Statement*> at;
        for (const auto& st : back->statements)
            at[st.origin.line] = &st;
        for (std::size_t i = 0; i < lines.size(); ++i) {
            const auto it = at.find(lines[i]);
            REQUIRE(it != at.end());
            CHECK(*it->second == rules.statements[i]);
        }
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

TEST_CASE("learned by: read with where its name is, printed right after the header, comments "
          "kept; the position takes no part in equality") {
    const std::string domain_text = "feedback { yes = +1 } activity act { phase one: go | stop }";
    Diagnostics d;
    const auto domain = grammar::read_domain({"t.domain", domain_text}, d);
    REQUIRE(domain);
    const std::string text = "rules for act  # head\n"
                             "# who\n"
                             "learned\n  by   direct # written by learn\n"
                             "like go\n";
    const auto rules = grammar::read_rules({"t.rules", text}, *domain, d);
    INFO(rendered(d));
    REQUIRE(rules);
    CHECK(rules->learned_by.learner == "direct");
    CHECK(rules->learned_by.line == 4);
    CHECK(rules->learned_by.column == 8);
    CHECK(text.substr(rules->learned_by.span.begin,
                      rules->learned_by.span.end - rules->learned_by.span.begin) == "direct");
    CHECK(rules->learned_by.comments.before == std::vector<std::string>{"# who"});
    CHECK(rules->learned_by.comments.after == "# written by learn");
    CHECK(rules->header_comments.after == "# head");
    CHECK(rules->statements.front().comments.empty());
    const std::string once = grammar::print_rules(*rules, *domain);
    CHECK(once == "rules for act  # head\n# who\nlearned by direct  # written by learn\n\n"
                  "like go\n");
    const auto again = grammar::read_rules({"t.rules", once}, *domain, d);
    REQUIRE(again);
    CHECK(again->learned_by.line == 3);
    CHECK(*again == *rules); // the line moved; the rule base is the same
    CHECK(grammar::print_rules(*again, *domain) == once);

    RuleBase other = *rules;
    other.learned_by.learner = "robust";
    CHECK_FALSE(other == *rules);
    other.learned_by = {};
    CHECK_FALSE(other == *rules);
    CHECK(grammar::print_rules(other, *domain) == "rules for act  # head\n\nlike go\n");
}

TEST_CASE("learned by: a file without it reads as before; 'learned' and 'by' are names elsewhere") {
    const std::string domain_text = "profile { by: yes | no } feedback { ok = +1 } activity "
                                    "learned { phase one: learned | by }";
    Diagnostics d;
    const auto domain = grammar::read_domain({"t.domain", domain_text}, d);
    INFO(rendered(d));
    REQUIRE(domain);
    const std::string text = "rules for learned\nlearned by by\nlike learned when by = yes\n"
                             "like by\n";
    const auto rules = grammar::read_rules({"t.rules", text}, *domain, d);
    INFO(rendered(d));
    REQUIRE(rules);
    CHECK(rules->learned_by.learner == "by");
    CHECK(rules->statements.size() == 2);
    CHECK(grammar::print_rules(*rules, *domain) ==
          "rules for learned\nlearned by by\n\nlike learned when by = yes\nlike by\n");
    const auto plain = grammar::read_rules({"p.rules", "rules for learned like by"}, *domain, d);
    REQUIRE(plain);
    CHECK(plain->learned_by == LearnedBy{});
    CHECK(plain->learned_by.line == 0);
}

TEST_CASE("learned by: errors name the file, line and column") {
    const std::string domain_text = "feedback { yes = +1 } activity act { phase one: go | stop }";
    Diagnostics d;
    const auto domain = grammar::read_domain({"t.domain", domain_text}, d);
    REQUIRE(domain);
    auto errors = [&](const std::string& text) {
        Diagnostics e;
        CHECK_FALSE(grammar::read_rules({"t.rules", text}, *domain, e));
        return rendered(e);
    };
    CHECK(errors("rules for act\nlearned by\nlike go\n")
              .starts_with("t.rules:3:1: error: expected an identifier, found keyword 'like'"));
    CHECK(
        errors("rules for act\nlearned direct\n").starts_with("t.rules:2:9: error: expected 'by'"));
    CHECK(errors("rules for act\nlike go\nlearned by direct\n")
              .starts_with("t.rules:3:1: error: expected a statement: 'learned by' goes once"));
    CHECK(errors("rules for act\nlearned by " + std::string(300, 'x') + "\n")
              .starts_with("t.rules:2:12: error: name is 300 bytes long; the limit is 256"));
}

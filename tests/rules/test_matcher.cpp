// The matcher and condition algebra agree with brute force over random conditions.
#include "grammar/printer.hpp"
#include "grammar/reader.hpp"
#include "rules/coverage.hpp"
#include "rules/suggest.hpp"
#include "tests/support/random_models.hpp"

#include <doctest/doctest.h>

#include <bit>

using namespace rapport;

namespace {

// A test as a person reads it: attribute, operator, value names.
struct TextTest {
    std::size_t attribute;
    std::string op;
    std::vector<std::size_t> values;
};

// Evaluates the tests on value names, independently of the bit masks of Condition.
bool brute_force(const std::vector<TextTest>& tests, const Schema& schema, const Situation& s) {
    for (const auto& t : tests) {
        const std::string& actual = schema.attribute(t.attribute).values[s[t.attribute]];
        bool listed = false;
        for (const auto v : t.values)
            listed = listed || schema.attribute(t.attribute).values[v] == actual;
        if (t.op == "!=" ? listed : !listed) return false;
    }
    return true;
}

} // namespace

TEST_CASE("the matcher agrees with a brute-force evaluation of written conditions") {
    testing::RandomModels random(99);
    int matched = 0;
    int checked = 0;
    for (int round = 0; round < 1000; ++round) {
        const Domain domain = random.domain();
        const Schema schema(domain, 0);
        std::vector<TextTest> tests;
        std::string text =
            "rules for " + schema.activity().name + "\nlike " + schema.activity().actions[0].name;
        for (std::size_t i = 0; i < schema.size(); ++i) {
            if (random.chance(0.4)) continue;
            const std::size_t n = schema.cardinality(i);
            TextTest t{
                i, random.chance(0.3) ? "in" : (n > 1 && random.chance(0.5) ? "!=" : "="), {}};
            if (t.op == "in") {
                for (std::size_t v = 0; v < n; ++v)
                    if (random.chance(0.5) || (v + 1 == n && t.values.empty()))
                        t.values.push_back(v);
            } else {
                t.values.push_back(random.uniform(0, n - 1));
            }
            text += tests.empty() ? " when " : " and ";
            text += schema.attribute(i).name + " " + t.op + " ";
            if (t.op == "in") {
                text += "{";
                for (std::size_t k = 0; k < t.values.size(); ++k)
                    text += (k ? ", " : "") + schema.attribute(i).values[t.values[k]];
                text += "}";
            } else {
                text += schema.attribute(i).values[t.values[0]];
            }
            tests.push_back(t);
        }
        Diagnostics d;
        const auto rules = grammar::read_rules({"m.rules", text}, domain, d);
        INFO(text);
        REQUIRE(rules);
        const Condition& c = rules->statements.at(0).condition;
        for (int k = 0; k < 20; ++k) {
            const Situation s = random.situation(schema);
            const bool expected = brute_force(tests, schema, s);
            CHECK(c.matches(s) == expected);
            matched += expected;
            ++checked;
        }
    }
    // Both outcomes occur often enough for the agreement to mean something.
    CHECK(matched > checked / 10);
    CHECK(matched < checked * 9 / 10);
}

TEST_CASE("containment, intersection and coverage agree with enumeration") {
    testing::RandomModels random(5);
    for (int round = 0; round < 300; ++round) {
        const Domain domain = random.domain();
        const Schema schema(domain, 0);
        if (schema.situation_count() > 2000) continue;
        const Condition a = random.condition(schema);
        const Condition b = random.condition(schema);
        bool contains = true;
        bool intersects = false;
        std::size_t coverage = 0;
        Situation s(schema.size(), 0);
        for (std::size_t n = 0; n < schema.situation_count(); ++n) {
            std::size_t rest = n;
            for (std::size_t i = 0; i < schema.size(); ++i) {
                s[i] = static_cast<std::uint8_t>(rest % schema.cardinality(i));
                rest /= schema.cardinality(i);
            }
            coverage += a.matches(s);
            if (b.matches(s) && !a.matches(s)) contains = false;
            if (a.matches(s) && b.matches(s)) intersects = true;
        }
        CHECK(a.coverage() == coverage);
        CHECK(a.contains(b) == contains);
        CHECK(a.intersects(b) == intersects);
    }
}

TEST_CASE("coverage of like rules finds a situation without a liked action") {
    const char* world = "profile { age: child | teen | adult }\nfeedback { yes = +1 }\n"
                        "activity a { context { hour: day | night } phase p: x | y  phase q: z }";
    Diagnostics d;
    const auto domain = grammar::read_domain({"w.domain", world}, d);
    REQUIRE(domain);
    const Schema schema(*domain, 0);
    const auto rules = grammar::read_rules(
        {"u.rules", "rules for a like x when age = child like y when age = teen and hour = day "
                    "like y when age = adult like z"},
        *domain, d);
    REQUIRE(rules);
    const auto p = like_coverage(*rules, schema, 0);
    REQUIRE(p.result == CoverageResult::uncovered);
    // The only gap: a teenager at night.
    CHECK(p.example == Situation{1, 1});
    CHECK(like_coverage(*rules, schema, 1).result == CoverageResult::covered);
}

TEST_CASE("did you mean") {
    CHECK(closest_name("teen", {"child", "teenage", "adult"}) == "teenage");
    CHECK(closest_name("propose_films", {"propose_film", "propose_episode"}) == "propose_film");
    CHECK(closest_name("zzz", {"child", "teenage", "adult"}).empty());
    CHECK(did_you_mean("gendr", {"age", "gender"}) == "; did you mean 'gender'?");
}

TEST_CASE("canonical order of conditions: `*` first, then value lists compared as lists") {
    for (std::size_t n = 1; n <= 7; ++n) {
        std::string text = "feedback { yes = +1 }\nactivity a {\n  context { x:";
        for (std::size_t v = 0; v < n; ++v)
            text += std::string(v ? " |" : "") + " v" + std::to_string(v);
        text += " }\n  phase p: go\n}\n";
        Diagnostics d;
        const auto domain = grammar::read_domain({"one.domain", text}, d);
        REQUIRE(domain);
        const Schema schema(*domain, 0);
        const ValueMask full = full_mask(n);
        auto values = [](ValueMask m) {
            std::vector<int> out;
            for (; m != 0; m &= m - 1)
                out.push_back(std::countr_zero(m));
            return out;
        };
        for (ValueMask a = 1; a <= full; ++a)
            for (ValueMask b = 1; b <= full; ++b) {
                Condition x = Condition::any(schema), y = Condition::any(schema);
                x.set_mask(0, a);
                y.set_mask(0, b);
                const int expected = a == b                  ? 0
                                     : a == full             ? -1
                                     : b == full             ? 1
                                     : values(a) < values(b) ? -1
                                                             : 1;
                INFO(n, " values: ", a, " against ", b);
                CHECK(Condition::compare(schema, x, y) == expected);
            }
    }
}

// Profile completion (engine/profile_completion.hpp): the distribution over a user's unknown
// profile values from their answers under the group rules, and the completions a decision
// weighs.
#include "engine/profile_completion.hpp"
#include "grammar/reader.hpp"
#include "kb/knowledge_base.hpp"
#include "tests/support/read_models.hpp"
#include "tests/support/scratch.hpp"

#include <doctest/doctest.h>

#include <cmath>

using namespace rapport;
using namespace rapport::engine;

namespace {

const char* const world = R"(profile { age: child | adult  gender: female | male }
feedback { yes = +1  no = -1 }
activity watch {
    context { noise: low | high }
    phase film: comedy | sports
}
)";

struct World {
    Domain domain;
    RuleBase rules;
    World(const std::string& rules_text)
        : domain(testing::read_domain(world))
        , rules(testing::read_rules(rules_text, domain)) {}
};

// An answer to `action` in a situation (age, gender, noise; unknown_value where unknown).
FeedbackReward answer(std::size_t action, Situation situation, bool yes) {
    FeedbackReward r;
    r.action = action;
    r.situation = std::move(situation);
    r.value = yes ? 1 : -1;
    return r;
}

constexpr std::uint8_t u = unknown_value;
constexpr std::size_t comedy = 0, sports = 1;
constexpr std::size_t age = 0, gender = 1;

} // namespace

TEST_CASE("profile completion: each answer the rules predict weighs 1 - flip against flip") {
    const World w("rules for watch\n"
                  "reward sports when gender = male => +1\n"
                  "reward sports when gender = female => -1\n"
                  "reward comedy => +1\n");
    const Schema schema(w.domain, 0);
    const double f = completion_flip;
    auto male = [&](const std::vector<FeedbackReward>& answers) {
        const auto b = complete_profile(schema, w.rules, {gender}, answers);
        REQUIRE(b.size() == 1);
        CHECK(b[0].attribute == gender);
        REQUIRE(b[0].probability.size() == 2);
        CHECK(b[0].probability[0] + b[0].probability[1] == doctest::Approx(1));
        return b[0].probability[1];
    };
    // No answers: the uniform prior.
    CHECK(male({}) == doctest::Approx(0.5));
    // One yes to sports: only a man's rules predict it.
    CHECK(male({answer(sports, {1, u, 0}, true)}) == doctest::Approx(1 - f));
    // Three: the odds multiply.
    const double three = std::pow(1 - f, 3) / (std::pow(1 - f, 3) + std::pow(f, 3));
    CHECK(male({answer(sports, {1, u, 0}, true), answer(sports, {1, u, 1}, true),
                answer(sports, {0, u, 0}, true)}) == doctest::Approx(three));
    CHECK(three >= 0.95);
    // A no to sports says woman, as strongly.
    CHECK(male({answer(sports, {1, u, 0}, false)}) == doctest::Approx(f));
    // Comedy is liked whatever the gender: its answers say nothing.
    CHECK(male({answer(comedy, {1, u, 0}, false), answer(comedy, {1, u, 0}, true)}) ==
          doctest::Approx(0.5));
    // A yes and a no cancel.
    CHECK(male({answer(sports, {1, u, 0}, true), answer(sports, {1, u, 1}, false)}) ==
          doctest::Approx(0.5));
    // An answer whose own trace gave the gender says nothing of the unknown one.
    CHECK(male({answer(sports, {1, 0, 0}, true)}) == doctest::Approx(0.5));
    CHECK_THROWS_AS(complete_profile(schema, w.rules, {gender}, {}, 0.5), std::invalid_argument);
    CHECK_THROWS_AS(complete_profile(schema, w.rules, {gender}, {}, 0), std::invalid_argument);
}

TEST_CASE("profile completion: two unknown attributes, the joint and its marginals") {
    // The most specific rule decides: only an adult man is predicted to like sports.
    const World w("rules for watch\n"
                  "reward sports when age = adult and gender = male => +1\n"
                  "reward sports => -1\n");
    const Schema schema(w.domain, 0);
    const double f = completion_flip;
    const auto b =
        complete_profile(schema, w.rules, {age, gender}, {answer(sports, {u, u, 0}, true)});
    REQUIRE(b.size() == 2);
    // (adult, male) has 1 - f, the three others f each.
    const double adult_male = (1 - f) / ((1 - f) + 3 * f);
    CHECK(b[0].attribute == age);
    CHECK(b[0].probability[1] == doctest::Approx(adult_male + f / ((1 - f) + 3 * f)));
    CHECK(b[1].attribute == gender);
    CHECK(b[1].probability[1] == doctest::Approx(b[0].probability[1]));
}

TEST_CASE("completions: each way to fill the unknown values, by the beliefs or uniformly") {
    const World w("rules for watch\n");
    const Schema schema(w.domain, 0);
    const auto whole = completions(schema, {1, 0, 1}, {});
    REQUIRE(whole.size() == 1);
    CHECK(whole[0].situation == Situation{1, 0, 1});
    CHECK(whole[0].probability == 1);
    const auto one = completions(schema, {1, u, 1}, {{gender, {0.2, 0.8}}});
    REQUIRE(one.size() == 2);
    CHECK(one[0].situation == Situation{1, 0, 1});
    CHECK(one[0].probability == doctest::Approx(0.2));
    CHECK(one[1].situation == Situation{1, 1, 1});
    CHECK(one[1].probability == doctest::Approx(0.8));
    // A value of probability 0 is left out; an attribute without a belief is uniform.
    const auto two = completions(schema, {u, u, 0}, {{gender, {0, 1}}});
    REQUIRE(two.size() == 2);
    for (const auto& c : two) {
        CHECK(c.situation[gender] == 1);
        CHECK(c.probability == doctest::Approx(0.5));
    }
}

TEST_CASE("completions beyond the limit are refused with a reason") {
    std::string values;
    for (int v = 0; v < 20; ++v)
        values += (v ? " | v" : "v") + std::to_string(v);
    Diagnostics d;
    const auto domain = grammar::read_domain(
        {"big.domain", "profile { a: " + values + "  b: " + values + "  c: " + values +
                           " } feedback { yes = +1 no = -1 } activity x { phase p: go }"},
        d);
    REQUIRE(domain);
    const Schema schema(*domain, 0);
    CHECK(completions(schema, {u, u, 0}, {}).size() == 400);
    CHECK_THROWS_WITH_AS(completions(schema, {u, u, u}, {}),
                         doctest::Contains("more than 4096 combinations"), CompletionLimitError);
}

TEST_CASE("infer_profiles: from a knowledge base's traces, per user, replaced each time") {
    const World w("rules for watch\n"
                  "reward sports when gender = male => +1\n"
                  "reward sports when gender = female => -1\n");
    const Schema schema(w.domain, 0);
    testing::Scratch scratch;
    kb::KnowledgeBase kb(scratch.file("kb.db"), kb::OpenMode::create);
    auto add = [&](const std::string& id, const std::string& user,
                   std::vector<std::pair<std::string, std::string>> profile, const char* feedback) {
        Trace t;
        t.id = id;
        t.user = user;
        t.activity = "watch";
        t.profile = std::move(profile);
        Obsel e, r, a;
        e.kind = ObselKind::env;
        e.attrs = {{"noise", "low"}};
        r.kind = ObselKind::robot;
        r.action = "sports";
        a.kind = ObselKind::user;
        a.feedback = feedback;
        t.obsels = {e, r, a};
        REQUIRE(validate_trace(t, w.domain).empty());
        kb::Transaction tx(kb.database());
        REQUIRE(kb.add_trace(t, extract_feedback_rewards(t, w.domain), w.domain) ==
                kb::AddOutcome::added);
        tx.commit();
    };
    add("t1", "ann", {{"age", "adult"}}, "yes");
    add("t2", "ann", {{"age", "adult"}}, "yes");
    add("t3", "bob", {{"age", "adult"}, {"gender", "male"}}, "yes");
    {
        kb::Transaction tx(kb.database());
        CHECK(infer_profiles(kb, schema, w.rules) == 1);
        tx.commit();
    }
    const double f = completion_flip;
    const double two = (1 - f) * (1 - f) / ((1 - f) * (1 - f) + f * f);
    auto inferred = kb.inferred("ann");
    REQUIRE(inferred.size() == 2);
    CHECK(inferred[0].attribute == "gender");
    CHECK(inferred[0].value == "male"); // the likeliest first
    CHECK(inferred[0].probability == doctest::Approx(two));
    CHECK(inferred[1].value == "female");
    CHECK(kb.inferred("bob").empty());
    // ann's latest trace gives her gender: nothing is left to infer.
    add("t4", "ann", {{"age", "adult"}, {"gender", "female"}}, "no");
    {
        kb::Transaction tx(kb.database());
        CHECK(infer_profiles(kb, schema, w.rules) == 0);
        tx.commit();
    }
    CHECK(kb.inferred("ann").empty());
}

// Traces in the core model: the obsel kinds' one table of names, and which obsel each
// feedback reward came from.
#include "grammar/reader.hpp"
#include "rules/trace.hpp"

#include <doctest/doctest.h>

using namespace rapport;

namespace {

Obsel env(std::vector<std::pair<std::string, std::string>> attrs) {
    Obsel o;
    o.kind = ObselKind::env;
    o.attrs = std::move(attrs);
    return o;
}

Obsel robot(std::string action) {
    Obsel o;
    o.kind = ObselKind::robot;
    o.action = std::move(action);
    return o;
}

Obsel user(std::string feedback) {
    Obsel o;
    o.kind = ObselKind::user;
    o.feedback = std::move(feedback);
    return o;
}

} // namespace

TEST_CASE("obsel kinds: one table of names, read back both ways") {
    for (const ObselKind k : {ObselKind::env, ObselKind::robot, ObselKind::user})
        CHECK(obsel_kind_named(obsel_kind_name(k)) == k);
    CHECK(std::string(obsel_kind_name(ObselKind::env)) == "env");
    CHECK(std::string(obsel_kind_name(ObselKind::robot)) == "robot");
    CHECK(std::string(obsel_kind_name(ObselKind::user)) == "user");
    CHECK_FALSE(obsel_kind_named("User"));
    CHECK_FALSE(obsel_kind_named(""));
    CHECK_FALSE(obsel_kind_named("envx"));
    CHECK(obsel_kind_list() == "env, robot or user");
}

TEST_CASE("each feedback reward knows the user obsel it came from") {
    Diagnostics d;
    const auto domain = grammar::read_domain(
        {"w.domain",
         "profile { age: child | adult } feedback { yes = +1 no = -1 }"
         "activity watch { context { noise: low | high } phase room: kitchen | lounge }"},
        d);
    REQUIRE(domain);
    Trace t;
    t.id = "t1";
    t.user = "u";
    t.activity = "watch";
    t.profile = {{"age", "child"}};
    t.obsels = {env({{"noise", "low"}}),  // 0
                robot("kitchen"),         // 1
                user("no"),               // 2: a reward
                user("yes"),              // 3: a second answer to one action: none
                env({{"noise", "high"}}), // 4
                robot("lounge"),          // 5
                user("yes"),              // 6: a reward
                robot("kitchen")};        // 7: unanswered
    REQUIRE(validate_trace(t, *domain).empty());
    const auto rewards = extract_feedback_rewards(t, *domain);
    REQUIRE(rewards.size() == 2);
    CHECK(rewards[0].obsel == 2);
    CHECK(rewards[1].obsel == 6);
    for (const auto& r : rewards) {
        CHECK(t.obsels[r.obsel].kind == ObselKind::user);
        CHECK(t.obsels[r.obsel].feedback == domain->feedback[r.feedback].name);
    }
    // The index is part of a reward's identity, as the rest of what extraction found.
    FeedbackReward moved = rewards[0];
    moved.obsel = 3;
    CHECK_FALSE(moved == rewards[0]);
}

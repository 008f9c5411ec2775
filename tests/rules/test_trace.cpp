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

namespace {

Obsel at(Obsel o, std::string time) {
    o.at = std::move(time);
    return o;
}

Obsel answering(std::size_t robot_obsel, std::string feedback) {
    Obsel o = user(std::move(feedback));
    o.answers = robot_obsel;
    return o;
}

// A domain with a silence value, and a trace of it.
struct Silent {
    Domain domain;
    Trace trace;
    Silent() {
        Diagnostics d;
        auto read = grammar::read_domain(
            {"s.domain", "profile { age: child | adult } feedback { yes = +1 no = -1 silence = "
                         "-0.2 } activity watch { context { noise: low | high } phase room: "
                         "kitchen | lounge }"},
            d);
        REQUIRE(read);
        domain = *read;
        trace.id = "t";
        trace.user = "u";
        trace.activity = "watch";
        trace.profile = {{"age", "adult"}};
    }
    std::vector<std::string> errors() const {
        std::vector<std::string> out;
        for (const auto& e : validate_trace(trace, domain))
            out.push_back(e.field + ": " + e.message);
        return out;
    }
    std::vector<std::string> unrewarded(const FeedbackOptions& options = {}) const {
        std::vector<std::string> out;
        for (const auto& e : unrewarded_answers(trace, domain, options))
            out.push_back(e.field + ": " + e.message);
        return out;
    }
};

} // namespace

TEST_CASE("an answer counts for the robot obsel it names, in the context at that action") {
    Silent s;
    s.trace.obsels = {env({{"noise", "low"}}),  // 0
                      robot("kitchen"),         // 1
                      env({{"noise", "high"}}), // 2
                      robot("lounge"),          // 3
                      answering(1, "no"),       // 4: for kitchen, though lounge came after
                      user("yes")};             // 5: the last action not yet answered: lounge
    REQUIRE(s.errors().empty());
    const auto rewards = extract_feedback_rewards(s.trace, s.domain);
    REQUIRE(rewards.size() == 2);
    CHECK(rewards[0].obsel == 4);
    CHECK(rewards[0].action_obsel() == 1);
    CHECK(rewards[0].action == 0);
    CHECK(rewards[0].value == -1);
    CHECK(rewards[0].situation == Situation{1, 0}); // noise low, at kitchen, not at the answer
    CHECK(rewards[1].obsel == 5);
    CHECK(rewards[1].action_obsel() == 3);
    CHECK(rewards[1].action == 1);
    CHECK(rewards[1].situation == Situation{1, 1});
    CHECK(s.unrewarded().empty());
}

TEST_CASE("an answer after other obsels still counts for the last unanswered action") {
    Silent s;
    s.trace.obsels = {env({{"noise", "low"}}),  // 0
                      robot("kitchen"),         // 1
                      env({{"noise", "high"}}), // 2: a sensor reading between action and answer
                      env({{"noise", "low"}}),  // 3
                      env({{"noise", "high"}}), // 4
                      user("yes")};             // 5
    REQUIRE(s.errors().empty());
    const auto rewards = extract_feedback_rewards(s.trace, s.domain);
    REQUIRE(rewards.size() == 1);
    CHECK(rewards[0].obsel == 5);
    CHECK(rewards[0].action_obsel() == 1);
    CHECK(rewards[0].obsels_between == 3);
    CHECK(rewards[0].situation == Situation{1, 0}); // the context at the action
}

TEST_CASE("an action gets one feedback reward; the others are said, with why") {
    Silent s;
    s.trace.obsels = {env({{"noise", "low"}}), // 0
                      robot("kitchen"),        // 1
                      user("yes"),             // 2: for kitchen
                      user("no"),              // 3: kitchen is answered: none
                      answering(1, "no"),      // 4: names kitchen, answered: none
                      robot("lounge"),         // 5
                      robot("kitchen"),        // 6
                      user("no"),              // 7: for 6
                      user("yes")};            // 8: the last unanswered action: lounge (5)
    REQUIRE(s.errors().empty());
    const auto rewards = extract_feedback_rewards(s.trace, s.domain);
    REQUIRE(rewards.size() == 3);
    CHECK(rewards[0].obsel == 2);
    CHECK(rewards[1].obsel == 7);
    CHECK(rewards[1].action_obsel() == 6);
    CHECK(rewards[2].obsel == 8);
    CHECK(rewards[2].action_obsel() == 5);
    CHECK(s.unrewarded() ==
          std::vector<std::string>{
              "obsels[3]: an answer with no unanswered robot action before it; it gives no "
              "feedback reward",
              "obsels[4]: an answer to obsel 1, which obsel 2 already answered; it gives no "
              "feedback reward"});
}

TEST_CASE("answers must name an earlier robot obsel; the context must be known at that action") {
    Silent s;
    s.trace.obsels = {robot("kitchen"),        // 0: before any context
                      env({{"noise", "low"}}), // 1
                      robot("lounge"),         // 2
                      answering(1, "yes"),     // 3: an env obsel
                      answering(9, "yes"),     // 4: after it
                      answering(5, "yes"),     // 5: itself
                      answering(0, "yes"),     // 6: kitchen, whose context was unknown
                      user("no")};             // 7: lounge: known
    CHECK(s.errors() ==
          std::vector<std::string>{
              "obsels[3].answers: obsel 1 is not a robot action",
              "obsels[4].answers: names obsel 9, which does not come before it",
              "obsels[5].answers: names obsel 5, which does not come before it",
              "obsels[6]: feedback on 'kitchen' (obsel 0) while context attribute 'noise' is "
              "unknown: no env obsel set it before"});
    // An answer after env obsels that set the context late: the action's context counts.
    s.trace.obsels = {robot("kitchen"), env({{"noise", "low"}}), user("yes")};
    CHECK(s.errors() == std::vector<std::string>{
                            "obsels[2]: feedback on 'kitchen' (obsel 0) while context attribute "
                            "'noise' is unknown: no env obsel set it before"});
    // Only a robot obsel has a probability, from 0 to 1; only a user obsel answers.
    Obsel sure = robot("lounge");
    sure.probability = 1.5;
    Obsel odd = env({{"noise", "low"}});
    odd.probability = 0.5;
    odd.answers = 0;
    s.trace.obsels = {odd, sure};
    CHECK(s.errors() ==
          std::vector<std::string>{"obsels[0].probability: only a robot obsel has a probability",
                                   "obsels[0].answers: only a user obsel answers",
                                   "obsels[1].probability: expected a number from 0 to 1, "
                                   "found 1.5"});
    // A feedback named silence is the domain's silence value, which no answer gives.
    s.trace.obsels = {env({{"noise", "low"}}), robot("lounge"), user("silence")};
    CHECK(s.errors() == std::vector<std::string>{
                            "obsels[2].feedback: unknown feedback 'silence': in this domain's "
                            "feedback block, silence is the value of no answer, not a feedback "
                            "an answer can give"});
}

TEST_CASE("silence: an action unanswered for the answer window gets the silence value") {
    Silent s;
    s.trace.obsels = {at(env({{"noise", "low"}}), "2026-01-02T10:00:00Z"),  // 0
                      at(robot("kitchen"), "2026-01-02T10:00:00Z"),         // 1: answered at 4 s
                      at(user("yes"), "2026-01-02T10:00:04Z"),              // 2
                      at(robot("lounge"), "2026-01-02T10:00:05Z"),          // 3: answered at 20 s
                      at(env({{"noise", "high"}}), "2026-01-02T10:00:06Z"), // 4
                      at(user("no"), "2026-01-02T10:00:25+00:00"),          // 5: too late
                      at(robot("kitchen"), "2026-01-02T11:00:26+01:00"),    // 6: 10:00:26Z
                      at(env({{"noise", "low"}}), "2026-01-02T10:00:40Z")}; // 7: 14 s later
    REQUIRE(s.errors().empty());
    SUBCASE("without a window nothing changes") {
        const auto rewards = extract_feedback_rewards(s.trace, s.domain);
        REQUIRE(rewards.size() == 2);
        CHECK(rewards[0].obsel == 2);
        CHECK(rewards[1].obsel == 5);
        CHECK(s.unrewarded().empty());
    }
    SUBCASE("a window of 10 s: the late answer gives way to silence, the last action too") {
        const FeedbackOptions options{10.0};
        const auto rewards = extract_feedback_rewards(s.trace, s.domain, options);
        REQUIRE(rewards.size() == 3);
        CHECK(rewards[0].obsel == 2);
        CHECK_FALSE(rewards[0].is_silence());
        CHECK(rewards[1].obsel == 3); // a silence reward is at its robot obsel
        CHECK(rewards[1].action_obsel() == 3);
        CHECK(rewards[1].is_silence());
        CHECK(rewards[1].value == -0.2);
        CHECK(rewards[1].action == 1);
        CHECK(rewards[1].situation == Situation{1, 0}); // at the action
        CHECK(feedback_name(rewards[1], s.domain) == "silence");
        CHECK(feedback_name(rewards[0], s.domain) == "yes");
        CHECK(rewards[2].obsel == 6);
        CHECK(rewards[2].is_silence());
        CHECK(s.unrewarded(options) ==
              std::vector<std::string>{
                  "obsels[5]: an answer 20 seconds after obsel 3, not within the answer window "
                  "of 10 seconds; obsel 3 gets the silence value instead; it gives no feedback "
                  "reward"});
    }
    SUBCASE("a window of 14 s: the last obsel is just that long after the last action") {
        const auto rewards = extract_feedback_rewards(s.trace, s.domain, FeedbackOptions{14.0});
        REQUIRE(rewards.size() == 3);
        CHECK(rewards[2].obsel == 6);
        CHECK(rewards[2].is_silence());
        CHECK(extract_feedback_rewards(s.trace, s.domain, FeedbackOptions{14.5}).size() == 2);
    }
    SUBCASE("a window of 30 s: every answer in time, the last action not yet silent") {
        CHECK(extract_feedback_rewards(s.trace, s.domain, FeedbackOptions{30.0}) ==
              extract_feedback_rewards(s.trace, s.domain));
    }
    SUBCASE("without times, or without a silence value, no silence") {
        Trace untimed = s.trace;
        for (auto& o : untimed.obsels)
            o.at.clear();
        CHECK(extract_feedback_rewards(untimed, s.domain, FeedbackOptions{1.0}).size() == 2);
        Domain quiet = s.domain;
        quiet.silence.reset();
        CHECK(extract_feedback_rewards(s.trace, quiet, FeedbackOptions{1.0}) ==
              extract_feedback_rewards(s.trace, quiet));
    }
}

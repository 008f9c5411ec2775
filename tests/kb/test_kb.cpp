// The knowledge base: extraction of feedback rewards, ingest rules, export round trip,
// migrations, concurrent access.
#include "grammar/reader.hpp"
#include "kb/knowledge_base.hpp"
#include "kb/schema.hpp"
#include "kb/trace_json.hpp"
#include "tests/support/random_traces.hpp"
#include "tests/support/read_models.hpp"
#include "tests/support/scratch.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sys/stat.h>
#include <unistd.h>

using namespace rapport;
namespace fs = std::filesystem;

namespace {

const char* const world = R"(
profile { age: child | adult }
feedback { yes = +1  meh = +0.25  no = -1 }
activity watch {
    context { noise: low | high  light: dim | bright }
    phase room: kitchen | lounge
    phase film: comedy | drama
}
)";

Domain the_domain() {
    return testing::read_domain(world);
}

Trace parse(const std::string& line) {
    auto parsed = kb::parse_trace_line(line);
    if (auto* e = std::get_if<TraceError>(&parsed)) FAIL(e->field, ": ", e->message);
    return std::get<Trace>(parsed);
}

std::string first_error(const std::string& line, const Domain& domain) {
    auto parsed = kb::parse_trace_line(line);
    if (auto* e = std::get_if<TraceError>(&parsed)) return e->field + ": " + e->message;
    const auto errors = validate_trace(std::get<Trace>(parsed), domain);
    return errors.empty() ? "" : errors.front().field + ": " + errors.front().message;
}

// One canonical trace with every kind of obsel, a time and a subject.
Trace watched_t1(const Domain& domain) {
    Trace t =
        parse(R"({"trace":"t1","user":"u","activity":"watch","profile":{"age":"adult"},"obsels":[
        {"kind":"env","attrs":{"light":"dim","noise":"low"}},
        {"kind":"robot","action":"kitchen","at":"2026-01-02T10:00:00Z"},
        {"kind":"user","feedback":"yes","subject":"u"}]})");
    kb::canonicalize(t, domain);
    return t;
}

// A scratch folder removed at the end of the test.
using testing::Scratch;

} // namespace

TEST_CASE("feedback rewards: context changes, double feedback, trailing action, feedback values") {
    const Domain domain = the_domain();
    const Trace t = parse(R"({"trace":"t1","user":"u","activity":"watch","profile":{"age":"child"},
        "obsels":[{"kind":"env","attrs":{"noise":"low","light":"dim"}},
                  {"kind":"robot","action":"kitchen"},{"kind":"user","feedback":"no"},
                  {"kind":"user","feedback":"yes"},
                  {"kind":"env","attrs":{"noise":"high"}},
                  {"kind":"robot","action":"lounge"},{"kind":"user","feedback":"meh"},
                  {"kind":"robot","action":"comedy"},{"kind":"env","attrs":{"light":"bright"}},
                  {"kind":"user","feedback":"yes"},
                  {"kind":"robot","action":"drama"}]})");
    REQUIRE(validate_trace(t, domain).empty());
    const auto rewards = extract_feedback_rewards(t, domain);
    // kitchen: only the first feedback counts; lounge: after the noise changed; comedy's
    // feedback comes after an env obsel, in the context at comedy (light still dim); drama ends
    // the trace unanswered.
    REQUIRE(rewards.size() == 3);
    CHECK(rewards[0].action == 0);
    CHECK(rewards[0].value == -1);
    CHECK(rewards[0].situation == Situation{0, 0, 0});
    CHECK(rewards[1].action == 1);
    CHECK(rewards[1].feedback == 1);
    CHECK(rewards[1].value == 0.25);
    CHECK(rewards[1].situation == Situation{0, 1, 0});
    CHECK(rewards[1].trace == "t1");
    CHECK(rewards[2].action == 2);
    CHECK(rewards[2].obsel == 9);
    CHECK(rewards[2].situation == Situation{0, 1, 0});
}

TEST_CASE("trace validation names the field") {
    const Domain domain = the_domain();
    const std::string head =
        R"({"trace":"t","user":"u","activity":"watch","profile":{"age":"child"},"obsels":)";
    const std::string env = R"({"kind":"env","attrs":{"noise":"low","light":"dim"}})";
    CHECK(first_error(head + "[" + env + R"(,{"kind":"robot","action":"kitchn"}]})", domain) ==
          "obsels[1].action: unknown action 'kitchn' of activity 'watch'; did you mean 'kitchen'?");
    CHECK(first_error(head + R"([{"kind":"user","feedback":"yes"}]})", domain) ==
          "obsels[0]: feedback with no robot action before it");
    CHECK(first_error(
              head + "[" + env +
                  R"(,{"kind":"robot","action":"kitchen"},{"kind":"user","feedback":"yess"}]})",
              domain) == "obsels[2].feedback: unknown feedback 'yess'; did you mean 'yes'?");
    CHECK(first_error(head + R"([{"kind":"env","attrs":{"nois":"low"}}]})", domain) ==
          "obsels[0].attrs: unknown context attribute 'nois'; did you mean 'noise'?");
    CHECK(first_error(head + R"([{"kind":"env","attrs":{"noise":"loud"}}]})", domain) ==
          "obsels[0].attrs.noise: unknown value 'loud' for attribute 'noise'");
    CHECK(first_error(
              head + R"([{"kind":"robot","action":"kitchen"},{"kind":"user","feedback":"yes"}]})",
              domain) ==
          "obsels[1]: feedback on 'kitchen' (obsel 0) while context attributes 'noise', "
          "'light' are unknown: no env obsel set "
          "them before");
    CHECK(first_error(head + R"([{"kind":"sensor"}]})", domain) ==
          "obsels[0].kind: unknown kind 'sensor'; expected env, robot or user");
    CHECK(first_error(head + R"([{"kind":"robot","action":"kitchen","at":"yesterday"}]})",
                      domain) == "obsels[0].at: not an ISO 8601 time: 'yesterday'; expected "
                                 "YYYY-MM-DD[THH:MM[:SS[.fraction]]][Z|+HH:MM|-HH:MM]");
    CHECK(first_error(R"({"trace":"t","user":"u","activity":"wach","profile":{},"obsels":[]})",
                      domain) == "activity: unknown activity 'wach'; did you mean 'watch'?");
    // A profile attribute left out is unknown, not an error (tests/kb/test_unknown_profile.cpp).
    CHECK(first_error(R"({"trace":"t","user":"u","activity":"watch","profile":{},"obsels":[]})",
                      domain) == "");
    CHECK(first_error(
              R"({"trace":"t","user":"u","activity":"watch","profile":{"age":"old"},"obsels":[]})",
              domain) == "profile.age: unknown value 'old' for attribute 'age'");
    CHECK(
        first_error(
            R"({"trace":"t","user":"u","activity":"watch","profile":{"age":"child","size":"s"},"obsels":[]})",
            domain) == "profile: unknown profile attribute 'size'");
    CHECK(first_error(R"({"trace":"t","user":"u","activity":"watch","profile":{"age":"child"}})",
                      domain) == "obsels: missing");
    CHECK(first_error(
              R"({"trace":7,"user":"u","activity":"watch","profile":{"age":"child"},"obsels":[]})",
              domain) == "trace: expected a string, found number");
    CHECK(
        first_error(
            R"({"trace":"t","extra":1,"user":"u","activity":"watch","profile":{"age":"child"},"obsels":[]})",
            domain) == "extra: unknown field");
    CHECK(first_error("[1, 2]", domain) == ": expected a JSON object, found array");
    CHECK(first_error(R"({"trace": "t", )", domain).starts_with(": malformed JSON at byte"));
    CHECK(first_error(std::string(100000, '[') + std::string(100000, ']'), domain) ==
          ": JSON nested deeper than 16 levels");
}

TEST_CASE("probability and answers: read, checked, written back the same") {
    const Domain domain = the_domain();
    const std::string head =
        R"({"trace":"t","user":"u","activity":"watch","profile":{"age":"child"},"obsels":[)"
        R"({"kind":"env","attrs":{"light":"dim","noise":"low"}},)";
    // Canonical: after the action / feedback; a probability in its shortest round-trip form.
    const std::string line =
        head +
        R"({"kind":"robot","action":"kitchen","probability":0.1},)"
        R"({"kind":"robot","at":"2026-01-02T10:00:00Z","action":"lounge","probability":1.0},)"
        R"({"kind":"user","feedback":"yes","answers":1}]})";
    const Trace t = parse(line);
    CHECK(t.obsels[1].probability == 0.1);
    CHECK(t.obsels[2].probability == 1.0);
    CHECK(t.obsels[3].answers == std::size_t{1});
    CHECK_FALSE(t.obsels[0].probability);
    CHECK_FALSE(t.obsels[1].answers);
    CHECK(validate_trace(t, domain).empty());
    CHECK(kb::to_json_line(t) == line);
    // Any double reads back the same.
    Trace u = t;
    for (const double p : {1.0 / 3, 0.1 + 0.2, 5e-324, 0.0, 1 - 1e-16, 0.123456789012345678}) {
        u.obsels[1].probability = p;
        CHECK(parse(kb::to_json_line(u)) == u);
    }
    CHECK(kb::to_json_line(parse(head + R"({"kind":"robot","action":"kitchen","probability":)"
                                        R"(2.50e-1}]})"))
              .find(R"("probability":0.25})") != std::string::npos);
    // An integer-valued number is an index too.
    CHECK(parse(head + R"({"kind":"robot","action":"kitchen"},{"kind":"user","feedback":"yes",)"
                       R"("answers":1.0}]})")
              .obsels[2]
              .answers == std::size_t{1});
    auto robot_with = [&](const std::string& p) {
        return first_error(
            head + R"({"kind":"robot","action":"kitchen","probability":)" + p + "}]}", domain);
    };
    const std::string expected = "obsels[1].probability: expected a number from 0 to 1, found ";
    CHECK(robot_with("1.5") == expected + "1.5");
    CHECK(robot_with("-0.1") == expected + "-0.1");
    CHECK(robot_with("2") == expected + "2");
    CHECK(robot_with(R"("0.5")") == expected + "string");
    CHECK(robot_with("null") == expected + "null");
    auto user_with = [&](const std::string& a) {
        return first_error(head +
                               R"({"kind":"robot","action":"kitchen"},)"
                               R"({"kind":"user","feedback":"yes","answers":)" +
                               a + "}]}",
                           domain);
    };
    const std::string index =
        "obsels[2].answers: expected the index of an obsel (an integer from 0), found ";
    CHECK(user_with("-1") == index + "-1");
    CHECK(user_with("1.5") == index + "1.5");
    CHECK(user_with(R"("1")") == index + "string");
    CHECK(user_with("0") == "obsels[2].answers: obsel 0 is not a robot action");
    CHECK(user_with("2") == "obsels[2].answers: names obsel 2, which does not come before it");
    // Each key on its kind only.
    CHECK(first_error(head + R"({"kind":"user","feedback":"yes","probability":0.5}]})", domain) ==
          "obsels[1].probability: unknown field");
    CHECK(first_error(head + R"({"kind":"robot","action":"kitchen","answers":0}]})", domain) ==
          "obsels[1].answers: unknown field");
    CHECK(first_error(head + R"({"kind":"env","attrs":{},"answers":0}]})", domain) ==
          "obsels[1].answers: unknown field");
}

TEST_CASE("a key given twice is refused, at any level, by its path") {
    const Domain domain = the_domain();
    const std::string twice = ": key given twice; each key of an object goes once";
    CHECK(
        first_error(
            R"({"trace":"t","trace":"u","user":"u","activity":"watch","profile":{"age":"child"},"obsels":[]})",
            domain) == "trace" + twice);
    CHECK(
        first_error(
            R"({"trace":"t","user":"u","activity":"watch","profile":{"age":"child","age":"adult"},"obsels":[]})",
            domain) == "profile.age" + twice);
    const std::string head =
        R"({"trace":"t","user":"u","activity":"watch","profile":{"age":"child"},"obsels":)";
    const std::string env = R"({"kind":"env","attrs":{"noise":"low","light":"dim"}})";
    CHECK(first_error(head + "[" + env + "," + env +
                          R"(,{"kind":"env","attrs":{"noise":"low","noise":"high"}}]})",
                      domain) == "obsels[2].attrs.noise" + twice);
    CHECK(first_error(head + "[" + env + R"(,{"kind":"robot","kind":"robot","action":"kitchen"}]})",
                      domain) == "obsels[1].kind" + twice);
    // Keys are compared as the strings they spell.
    CHECK(first_error(head + "[" + env + R"(,{"kind":"robot","action":"kitchen","action":"x"}]})",
                      domain) == "obsels[1].action" + twice);
    // The same key in two objects is no duplicate; arrays inside arrays keep their indices.
    CHECK(first_error(head + "[" + env + "," + env + "]}", domain) == "");
    CHECK(first_error(head + R"([[1,[2,3]],{"kind":"x","kind":"y"}]})", domain) ==
          "obsels[1].kind" + twice);
}

TEST_CASE("times (at) are dates and times that exist") {
    const Domain domain = the_domain();
    const std::string head =
        R"({"trace":"t","user":"u","activity":"watch","profile":{"age":"child"},"obsels":[{"kind":"robot","action":"kitchen","at":")";
    auto error_of = [&](const std::string& at) {
        const std::string e = first_error(head + at + R"("}]})", domain);
        const std::string prefix = "obsels[0].at: not an ISO 8601 time: '" + at + "'; ";
        if (e.empty()) return e;
        REQUIRE(e.starts_with(prefix));
        return e.substr(prefix.size());
    };
    for (const char* ok : {"2024-02-29", "2000-02-29T00:00", "2023-12-31T23:59:59",
                           "2016-12-31T23:59:60Z", "2024-01-01T10:00:00.123456+02:00",
                           "2024-01-01 10:00-05:30", "0001-01-01T00:00Z", "9999-12-31"})
        CHECK(error_of(ok) == "");
    CHECK(error_of("2024-13-45T99:99") == "month 13 is not in 1..12");
    CHECK(error_of("2024-00-10") == "month 0 is not in 1..12");
    CHECK(error_of("2024-12-45") == "day 45 is not in 1..31 (month 12 of 2024)");
    CHECK(error_of("2023-02-29") == "day 29 is not in 1..28 (month 2 of 2023)");
    CHECK(error_of("1900-02-29") == "day 29 is not in 1..28 (month 2 of 1900)");
    CHECK(error_of("2024-04-31T10:00") == "day 31 is not in 1..30 (month 4 of 2024)");
    CHECK(error_of("2024-04-00") == "day 0 is not in 1..30 (month 4 of 2024)");
    CHECK(error_of("2024-01-01T24:00") == "hour 24 is not in 0..23");
    CHECK(error_of("2024-01-01T10:60") == "minute 60 is not in 0..59");
    CHECK(error_of("2024-01-01T10:00:61") == "second 61 is not in 0..60");
    CHECK(error_of("2024-01-01T10:00+25:00") == "zone hour 25 is not in 0..23");
    CHECK(error_of("2024-01-01T10:00-05:60") == "zone minute 60 is not in 0..59");
    const std::string form = "expected YYYY-MM-DD[THH:MM[:SS[.fraction]]][Z|+HH:MM|-HH:MM]";
    for (const char* bad : {"2024-1-01", "2024-01-01T10", "2024-01-01T10:00:00.", "2024-01-01Z",
                            "2024-01-01T10:00Zx", "2024-01-01T10:00+0200", "24-01-01"})
        CHECK(error_of(bad) == form);
}

TEST_CASE("a cached statement is prepared once and comes back reset") {
    kb::Database db(":memory:", kb::OpenMode::memory);
    db.exec("CREATE TABLE t (x INTEGER); INSERT INTO t VALUES (1), (2)");
    kb::Statement& first = db.cached("SELECT x FROM t ORDER BY x");
    REQUIRE(first.step());
    CHECK(first.integer(0) == 1);
    REQUIRE(first.step()); // left mid-way, on the second row
    kb::Statement& again = db.cached("SELECT x FROM t ORDER BY x");
    CHECK(&again == &first);
    REQUIRE(again.step());
    CHECK(again.integer(0) == 1);
    CHECK(&db.cached("SELECT x FROM t ORDER BY x DESC") != &first);
}

TEST_CASE("the same trace twice is a no-op, a different one under its id a conflict") {
    const Domain domain = the_domain();
    kb::KnowledgeBase kb(":memory:", kb::OpenMode::memory);
    const Trace t = watched_t1(domain);
    const auto rewards = extract_feedback_rewards(t, domain);
    CHECK(kb.add_trace(t, rewards, domain) == kb::AddOutcome::added);
    // The same trace with its keys in another order is the same trace.
    Trace reordered =
        parse(R"({"user":"u","trace":"t1","activity":"watch","profile":{"age":"adult"},"obsels":[
        {"kind":"env","attrs":{"noise":"low","light":"dim"}},
        {"at":"2026-01-02T10:00:00Z","kind":"robot","action":"kitchen"},
        {"kind":"user","subject":"u","feedback":"yes"}]})");
    kb::canonicalize(reordered, domain);
    CHECK(kb.add_trace(reordered, rewards, domain) == kb::AddOutcome::already_present);
    // Any difference is a conflict, down to an obsel's time or subject.
    for (auto change : std::vector<std::function<void(Trace&)>>{
             [](Trace& x) { x.obsels.back().feedback = "no"; },
             [](Trace& x) { x.obsels[1].at = "2026-01-02T10:00:01Z"; },
             [](Trace& x) { x.obsels[2].subject.clear(); },
             [](Trace& x) { x.obsels[0].attrs.pop_back(); },
             [](Trace& x) { x.profile.clear(); },
             [](Trace& x) { x.user = "v"; },
         }) {
        Trace other = t;
        change(other);
        CHECK(kb.add_trace(other, extract_feedback_rewards(other, domain), domain) ==
              kb::AddOutcome::conflict);
    }
    const auto stats = kb.stats();
    CHECK(stats.traces == 1);
    CHECK(stats.feedback_rewards == 1);
    CHECK(stats.positive == 1);
}

TEST_CASE("a trace keeps the profile it was made with; the stored feedback rewards read back") {
    const Domain domain = the_domain();
    kb::KnowledgeBase kb(":memory:", kb::OpenMode::memory);
    const std::string tail = R"(,"obsels":[{"kind":"env","attrs":{"noise":"high","light":"bright"}},
        {"kind":"robot","action":"drama"},{"kind":"user","feedback":"no"}]})";
    Trace young =
        parse(R"({"trace":"a","user":"sam","activity":"watch","profile":{"age":"child"})" + tail);
    Trace grown =
        parse(R"({"trace":"b","user":"sam","activity":"watch","profile":{"age":"adult"})" + tail);
    for (Trace* t : {&young, &grown})
        kb.add_trace(*t, extract_feedback_rewards(*t, domain), domain);
    std::vector<FeedbackReward> read;
    kb.for_each_feedback_reward(domain, 0, 0, kb.last_feedback_reward_id(),
                                [&](const FeedbackReward& r) { read.push_back(r); });
    REQUIRE(read.size() == 2);
    CHECK(read[0].situation == Situation{0, 1, 1});
    CHECK(read[1].situation == Situation{1, 1, 1});
    CHECK(read[0].trace == "a");
    CHECK(read[1].id > read[0].id);
    CHECK(kb.stats().users == 1);
    CHECK(kb.trace("b")->profile ==
          std::vector<std::pair<std::string, std::string>>{{"age", "adult"}});
}

TEST_CASE("late answers, named answers and silence rewards read back as they were extracted, "
          "in the situation of their action") {
    Diagnostics d;
    const auto domain = grammar::read_domain({"s.domain", R"(
profile { age: child | adult }
feedback { yes = +1  no = -1  silence = -0.2 }
activity watch {
    context { noise: low | high  light: dim | bright }
    phase room: kitchen | lounge
    phase film: comedy | drama
}
)"},
                                             d);
    REQUIRE(domain);
    Trace t = parse(R"({"trace":"late","user":"u","activity":"watch","profile":{"age":"adult"},
        "obsels":[
        {"kind":"env","at":"2026-01-02T10:00:00Z","attrs":{"noise":"low","light":"dim"}},
        {"kind":"robot","at":"2026-01-02T10:00:01Z","action":"kitchen"},
        {"kind":"env","at":"2026-01-02T10:00:02Z","attrs":{"noise":"high"}},
        {"kind":"user","at":"2026-01-02T10:00:03Z","feedback":"yes"},
        {"kind":"robot","at":"2026-01-02T10:00:04Z","action":"comedy"},
        {"kind":"robot","at":"2026-01-02T10:00:05Z","action":"drama"},
        {"kind":"env","at":"2026-01-02T10:00:06Z","attrs":{"light":"bright"}},
        {"kind":"user","at":"2026-01-02T10:00:07Z","feedback":"no","answers":4},
        {"kind":"robot","at":"2026-01-02T10:00:08Z","action":"lounge"},
        {"kind":"user","at":"2026-01-02T10:00:40Z","feedback":"no"}]})");
    REQUIRE(validate_trace(t, *domain).empty());
    kb::canonicalize(t, *domain);
    const auto extracted = extract_feedback_rewards(t, *domain, FeedbackOptions{10.0});
    // kitchen answered late (after a change of noise); comedy by name after drama and a change
    // of light; drama and lounge left unanswered for the window: silence.
    REQUIRE(extracted.size() == 4);
    kb::KnowledgeBase kb(":memory:", kb::OpenMode::memory);
    REQUIRE(kb.add_trace(t, extracted, *domain) == kb::AddOutcome::added);
    std::vector<FeedbackReward> read;
    kb.for_each_feedback_reward(*domain, 0, 0, kb.last_feedback_reward_id(),
                                [&](const FeedbackReward& r) { read.push_back(r); });
    REQUIRE(read.size() == extracted.size());
    std::size_t silences = 0;
    for (std::size_t i = 0; i < read.size(); ++i) {
        CAPTURE(i);
        FeedbackReward expected = extracted[i];
        expected.id = read[i].id;
        CHECK(read[i] == expected);
        silences += read[i].is_silence();
    }
    CHECK(silences == 2);
    // Each in the context at its action: kitchen at noise low, light dim (not the answer's high).
    const auto kitchen = std::find_if(
        read.begin(), read.end(), [](const FeedbackReward& r) { return r.action_obsel() == 1; });
    REQUIRE(kitchen != read.end());
    CHECK(kitchen->situation == Situation{1, 0, 0});
    // A domain that no longer gives silence a value cannot learn from a stored silence reward.
    const auto plain = grammar::read_domain({"p.domain", world}, d);
    REQUIRE(plain);
    CHECK_THROWS_AS(kb.for_each_feedback_reward(*plain, 0, 0, kb.last_feedback_reward_id(),
                                                [](const FeedbackReward&) {}),
                    kb::DatabaseError);
}

TEST_CASE("export then ingest into a new knowledge base gives the same content, 3000 traces") {
    const Domain domain = the_domain();
    Scratch scratch;
    std::mt19937_64 rng(3);
    kb::KnowledgeBase first(scratch.file("a.db"), kb::OpenMode::create);
    {
        kb::Transaction t(first.database());
        for (int i = 0; i < 3000; ++i) {
            Trace trace = testing::random_trace(domain, rng, "t" + std::to_string(i));
            REQUIRE(validate_trace(trace, domain).empty());
            kb::canonicalize(trace, domain);
            REQUIRE(first.add_trace(trace, extract_feedback_rewards(trace, domain), domain) ==
                    kb::AddOutcome::added);
        }
        t.commit();
    }
    std::vector<std::string> exported;
    first.for_each_trace([&](const Trace& t) { exported.push_back(kb::to_json_line(t)); });
    REQUIRE(exported.size() == 3000);
    kb::KnowledgeBase second(scratch.file("b.db"), kb::OpenMode::create);
    {
        kb::Transaction t(second.database());
        for (const auto& line : exported) {
            Trace trace = parse(line);
            kb::canonicalize(trace, domain);
            second.add_trace(trace, extract_feedback_rewards(trace, domain), domain);
        }
        t.commit();
    }
    std::vector<std::string> again;
    second.for_each_trace([&](const Trace& t) { again.push_back(kb::to_json_line(t)); });
    CHECK(again == exported);
    const auto a = first.stats();
    const auto b = second.stats();
    CHECK(a.obsels == b.obsels);
    CHECK(a.feedback_rewards == b.feedback_rewards);
    CHECK(a.positive == b.positive);
    CHECK(a.users == b.users);
    std::vector<FeedbackReward> ra, rb;
    first.for_each_feedback_reward(domain, 0, 0, first.last_feedback_reward_id(),
                                   [&](auto& r) { ra.push_back(r); });
    second.for_each_feedback_reward(domain, 0, 0, second.last_feedback_reward_id(),
                                    [&](auto& r) { rb.push_back(r); });
    CHECK(ra == rb);
    CHECK(ra.size() > 3000);
}

TEST_CASE("a version 1 knowledge base is upgraded in place, its content kept") {
    const Domain domain = the_domain();
    Scratch scratch;
    const std::string path = scratch.file("old.db");
    {
        kb::Database db(path, kb::OpenMode::create);
        kb::migrate(db, 1);
        CHECK(kb::schema_version(db) == 1);
        db.prepare("INSERT INTO users (name) VALUES (?)").bind_all("old-user").run();
    }
    kb::KnowledgeBase kb(path, kb::OpenMode::read_write);
    CHECK(kb::schema_version(kb.database()) == kb::current_schema_version());
    CHECK(kb.stats().users == 1);
    const auto state = kb.register_rule_file("/x/learned.rules", "watch", "direct");
    CHECK(state.consumed_through == 0);
}

TEST_CASE("a version 4 knowledge base with traces is upgraded: the traces kept, their JSON copy "
          "dropped") {
    const Domain domain = the_domain();
    Scratch scratch;
    const std::string path = scratch.file("v4.db");
    {
        kb::Database db(path, kb::OpenMode::create);
        kb::migrate(db, 4);
        db.exec(R"sql(
            INSERT INTO users (id, name) VALUES (1, 'u');
            INSERT INTO profiles (id, user_id, attributes) VALUES (1, 1, 'age=adult');
            INSERT INTO traces (id, name, user_id, profile_id, activity, content)
                VALUES (1, 't1', 1, 1, 'watch', '{"trace":"t1"}');
            INSERT INTO obsels (trace_id, seq, kind, at, subject, action, feedback, attrs) VALUES
                (1, 0, 'env', NULL, NULL, NULL, NULL, 'noise=low light=dim'),
                (1, 1, 'robot', '2026-01-02T10:00:00Z', NULL, 'kitchen', NULL, NULL),
                (1, 2, 'user', NULL, 'u', NULL, 'yes', NULL);
        )sql");
    }
    std::vector<std::pair<int, int>> told;
    auto notice = [&](int from, int to) { told.emplace_back(from, to); };
    kb::KnowledgeBase kb(path, kb::OpenMode::read_write, kb::Notices{notice, {}});
    CHECK(kb::schema_version(kb.database()) == kb::current_schema_version());
    // Told once, before the upgrade; neither a new file nor a current one is news.
    CHECK(told == std::vector<std::pair<int, int>>{{4, kb::current_schema_version()}});
    kb::KnowledgeBase again(path, kb::OpenMode::read_write, kb::Notices{notice, {}});
    kb::KnowledgeBase fresh(scratch.file("new.db"), kb::OpenMode::create, kb::Notices{notice, {}});
    CHECK(told.size() == 1);
    const Trace t = watched_t1(domain);
    CHECK(kb.trace("t1") == t);
    CHECK(kb.add_trace(t, extract_feedback_rewards(t, domain), domain) ==
          kb::AddOutcome::already_present);
    CHECK_THROWS_AS(kb.database().prepare("SELECT content FROM traces"), kb::DatabaseError);
    // The rewritten kind check still refuses an unknown kind.
    CHECK_THROWS_AS(kb.database()
                        .prepare("INSERT INTO obsels (trace_id, seq, kind) VALUES (1, 3, 'sky')")
                        .run(),
                    kb::DatabaseError);
}

TEST_CASE("evidence: replaced per rule file, the divided rules the most divided first") {
    Scratch scratch;
    kb::KnowledgeBase kb(scratch.file("kb.db"), kb::OpenMode::create);
    const auto a = kb.register_rule_file("/x/a.rules", "watch", "robust");
    const auto b = kb.register_rule_file("/x/b.rules", "watch", "robust");
    kb.set_evidence(a.id, {{{}, "film", "reward film when age = adult", 9, 1},
                           {{}, "film", "reward film when age = child", 0, 7},
                           {{}, "film", "reward film when age = teenage", 4, 4}});
    kb.set_evidence(b.id, {{{}, "film", "reward film", 2, 2}, {{}, "film", "reward film x", 3, 1}});
    auto order = [&](const std::string& file) {
        std::vector<std::string> rules;
        for (const auto& e : kb.divided_evidence(file))
            rules.push_back(e.rule_file + " " + e.rule);
        return rules;
    };
    // Even splits first, the larger one before the smaller; one-sided rules are not divided.
    CHECK(order("") == std::vector<std::string>{
                           "/x/a.rules reward film when age = teenage", "/x/b.rules reward film",
                           "/x/b.rules reward film x", "/x/a.rules reward film when age = adult"});
    kb.set_evidence(a.id, {{{}, "film", "reward film when age = adult", 5, 5}});
    CHECK(order("/x/a.rules") ==
          std::vector<std::string>{"/x/a.rules reward film when age = adult"});
}

TEST_CASE("a read-only open of an old knowledge base asks for an upgrade; a newer one is refused") {
    Scratch scratch;
    const std::string path = scratch.file("v1.db");
    {
        kb::Database db(path, kb::OpenMode::create);
        kb::migrate(db, 1);
    }
    CHECK_THROWS_WITH_AS(kb::KnowledgeBase(path, kb::OpenMode::read_only),
                         doctest::Contains("must be upgraded"), kb::DatabaseError);
    {
        kb::Database db(path, kb::OpenMode::read_write);
        db.exec("PRAGMA user_version = 99");
    }
    CHECK_THROWS_WITH_AS(kb::KnowledgeBase(path, kb::OpenMode::read_write),
                         doctest::Contains("this rapport knows up to"), kb::DatabaseError);
}

TEST_CASE("corrupt files, missing folders and missing knowledge bases are clear errors") {
    Scratch scratch;
    const std::string junk = scratch.file("junk.db");
    std::ofstream(junk) << std::string(4096, 'x');
    CHECK_THROWS_WITH_AS(kb::KnowledgeBase(junk, kb::OpenMode::read_write),
                         doctest::Contains("not a Rapport knowledge base, or damaged"),
                         kb::DatabaseError);
    CHECK_THROWS_AS(kb::KnowledgeBase(scratch.file("no/such/dir/kb.db"), kb::OpenMode::create),
                    kb::DatabaseError);
    CHECK_THROWS_AS(kb::KnowledgeBase(scratch.file("absent.db"), kb::OpenMode::read_only),
                    kb::DatabaseError);
    CHECK_FALSE(fs::exists(scratch.file("absent.db")));
}

TEST_CASE("names that are no file, and paths that are no regular file, are refused; nothing is "
          "created") {
    Scratch scratch;
    const auto refused = [](const std::string& path, kb::OpenMode mode) {
        try {
            kb::KnowledgeBase kb(path, mode);
        } catch (const kb::DatabaseError& e) {
            return std::string(e.what());
        }
        return std::string("opened");
    };
    for (const auto mode : {kb::OpenMode::create, kb::OpenMode::read_write}) {
        CHECK(refused("", mode) == "the knowledge base path is empty; give a file name");
        CHECK(refused(":memory:", mode) ==
              "':memory:' is not a knowledge base file (a database in memory would keep "
              "nothing); give a file name");
        CHECK(refused("file:x?mode=memory", mode) ==
              "'file:x?mode=memory': a URI is not a knowledge base path; give a file name "
              "(./file:x?mode=memory for a file named so)");
    }
    CHECK(refused(scratch.dir.string(), kb::OpenMode::create) ==
          scratch.dir.string() + ": is a folder, not a knowledge base file; give a file name");
    fs::create_symlink(scratch.file("elsewhere.db"), scratch.file("link.db"));
    CHECK(refused(scratch.file("link.db"), kb::OpenMode::create) ==
          scratch.file("link.db") + ": a symbolic link to '" + scratch.file("elsewhere.db") +
              "', which does not exist; remove the link or make it point at a knowledge base");
    CHECK_FALSE(fs::exists(scratch.file("elsewhere.db")));
    REQUIRE(::mkfifo(scratch.file("fifo").c_str(), 0600) == 0);
    CHECK(refused(scratch.file("fifo"), kb::OpenMode::create) ==
          scratch.file("fifo") +
              ": is not a regular file (a device, pipe or socket), not a knowledge base");
    CHECK(refused(scratch.file("no/kb.db"), kb::OpenMode::create) ==
          scratch.file("no/kb.db") + ": folder '" + scratch.file("no") + "' does not exist");
    std::ofstream(scratch.file("plain")) << "x";
    CHECK(refused(scratch.file("plain/kb.db"), kb::OpenMode::create) ==
          scratch.file("plain/kb.db") + ": '" + scratch.file("plain") + "' is not a folder");
    CHECK(refused(scratch.file("absent.db"), kb::OpenMode::read_write) ==
          scratch.file("absent.db") + ": no knowledge base there (rapport ingest creates one)");
    // Only what was made on purpose is there.
    std::vector<std::string> names;
    for (const auto& entry : fs::directory_iterator(scratch.dir))
        names.push_back(entry.path().filename().string());
    std::sort(names.begin(), names.end());
    CHECK(names == std::vector<std::string>{"fifo", "link.db", "plain"});
    // A link to a knowledge base is one.
    kb::KnowledgeBase(scratch.file("real.db"), kb::OpenMode::create);
    fs::create_symlink(scratch.file("real.db"), scratch.file("good-link.db"));
    CHECK_NOTHROW(kb::KnowledgeBase(scratch.file("good-link.db"), kb::OpenMode::read_write));
}

TEST_CASE("a second writer waits, then fails clearly; a reader reads while a writer writes") {
    const Domain domain = the_domain();
    Scratch scratch;
    const std::string path = scratch.file("shared.db");
    ::setenv("RAPPORT_BUSY_TIMEOUT_MS", "200", 1);
    kb::KnowledgeBase writer(path, kb::OpenMode::create);
    {
        kb::Transaction t(writer.database());
        std::mt19937_64 rng(1);
        Trace trace = testing::random_trace(domain, rng, "committed");
        writer.add_trace(trace, extract_feedback_rewards(trace, domain), domain);
        t.commit();
    }
    kb::Transaction holding(writer.database());
    std::mt19937_64 rng(2);
    Trace pending = testing::random_trace(domain, rng, "pending");
    writer.add_trace(pending, extract_feedback_rewards(pending, domain), domain);
    kb::KnowledgeBase reader(path, kb::OpenMode::read_only);
    CHECK(reader.stats().traces == 1); // sees what was committed, not the pending trace
    kb::KnowledgeBase second(path, kb::OpenMode::read_write);
    // The message names the file and what to do, not the statement that waited.
    CHECK_THROWS_WITH_AS(kb::Transaction(second.database()),
                         (path + ": the knowledge base is locked by another writer (waited 0.2 s); "
                                 "try again when it finishes")
                             .c_str(),
                         kb::DatabaseError);
    // A wait past a second is told, once, before it ends.
    ::setenv("RAPPORT_BUSY_TIMEOUT_MS", "1300", 1);
    std::vector<std::pair<std::string, int>> told;
    kb::KnowledgeBase patient(
        path, kb::OpenMode::read_write,
        {{}, [&](const std::string& p, int ms) { told.emplace_back(p, ms); }});
    CHECK_THROWS_AS(kb::Transaction(patient.database()), kb::DatabaseError);
    CHECK_THROWS_AS(kb::Transaction(patient.database()), kb::DatabaseError);
    CHECK(told == std::vector<std::pair<std::string, int>>{{path, 1300}});
    ::unsetenv("RAPPORT_BUSY_TIMEOUT_MS");
}

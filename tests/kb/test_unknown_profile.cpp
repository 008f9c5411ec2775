// Profiles that are not fully known (issue 21): a trace may give a profile attribute as null or
// leave it out; the knowledge base stores it as unknown and keeps what was inferred of it.
#include "kb/knowledge_base.hpp"
#include "kb/schema.hpp"
#include "kb/trace_json.hpp"
#include "tests/support/read_models.hpp"
#include "tests/support/scratch.hpp"

#include <doctest/doctest.h>

using namespace rapport;

namespace {

Domain two_attributes() {
    return testing::read_domain(R"(profile { age: child | adult  gender: female | male }
feedback { yes = +1  no = -1 }
activity watch {
    context { noise: low | high }
    phase room: kitchen | lounge
}
)");
}

std::variant<Trace, TraceError> line_of(const std::string& profile) {
    return kb::parse_trace_line(R"({"trace":"t1","user":"u","activity":"watch","profile":)" +
                                profile +
                                R"(,"obsels":[{"kind":"env","attrs":{"noise":"low"}},)"
                                R"({"kind":"robot","action":"kitchen"},)"
                                R"({"kind":"user","feedback":"yes"}]})");
}

Trace trace_of(const std::string& profile) {
    auto parsed = line_of(profile);
    if (auto* e = std::get_if<TraceError>(&parsed)) FAIL(e->field, ": ", e->message);
    return std::get<Trace>(parsed);
}

std::string first_error(const std::string& profile, const Domain& domain) {
    auto parsed = line_of(profile);
    if (auto* e = std::get_if<TraceError>(&parsed)) return e->field + ": " + e->message;
    const auto errors = validate_trace(std::get<Trace>(parsed), domain);
    return errors.empty() ? "" : errors.front().field + ": " + errors.front().message;
}

// Every reward the knowledge base gives learners.
std::vector<FeedbackReward> fed(kb::KnowledgeBase& kb, const Domain& domain) {
    std::vector<FeedbackReward> out;
    kb.for_each_feedback_reward(domain, 0, 0, kb.last_feedback_reward_id(),
                                [&](const FeedbackReward& r) { out.push_back(r); });
    return out;
}

} // namespace

TEST_CASE("a profile attribute given as null or left out is unknown; a wrong name or value "
          "is still an error") {
    const Domain domain = two_attributes();
    CHECK(first_error(R"({"age":"adult"})", domain).empty());
    CHECK(first_error(R"({"age":"adult","gender":null})", domain).empty());
    CHECK(first_error(R"({})", domain).empty());
    CHECK(first_error(R"({"gendr":null})", domain) ==
          "profile: unknown profile attribute 'gendr'; did you mean 'gender'?");
    CHECK(first_error(R"({"gendr":"male"})", domain) ==
          "profile: unknown profile attribute 'gendr'; did you mean 'gender'?");
    CHECK(first_error(R"({"gender":"mal"})", domain) ==
          "profile.gender: unknown value 'mal' for attribute 'gender'; did you mean 'male'?");
    CHECK(first_error(R"({"gender":""})", domain) ==
          "profile.gender: unknown value '' for attribute 'gender'");
    CHECK(first_error(R"({"gender":1})", domain) ==
          "profile.gender: expected a string, found number");
    CHECK(first_error(R"({"gender":null,"gender":"male"})", domain) ==
          "profile.gender: key given twice; each key of an object goes once");

    const Trace t = trace_of(R"({"gender":null,"age":"adult"})");
    CHECK(t.null_profile == std::vector<std::string>{"gender"});
    const auto rewards = extract_feedback_rewards(t, domain);
    REQUIRE(rewards.size() == 1);
    // age = adult, gender unknown, noise = low.
    CHECK(rewards[0].situation == Situation{1, unknown_value, 0});
    CHECK(has_unknown(rewards[0].situation));
    CHECK_FALSE(has_unknown(Situation{1, 0, 0}));
    // A null says no more than leaving the attribute out.
    Trace a = t, b = trace_of(R"({"age":"adult"})");
    kb::canonicalize(a, domain);
    kb::canonicalize(b, domain);
    CHECK(a == b);
    CHECK(kb::to_json_line(a).find(R"("profile":{"age":"adult"})") != std::string::npos);
}

TEST_CASE("the knowledge base stores an unknown value as unknown, passes its rewards over until "
          "it is inferred with 0.95, and lists users with what was inferred") {
    const Domain domain = two_attributes();
    testing::Scratch scratch;
    kb::KnowledgeBase kb(scratch.file("kb.db"), kb::OpenMode::create);
    Trace t = trace_of(R"({"age":"adult","gender":null})");
    kb::canonicalize(t, domain);
    Trace whole = trace_of(R"({"age":"child","gender":"female"})");
    whole.id = "t2";
    whole.user = "w";
    kb::canonicalize(whole, domain);
    {
        kb::Transaction tx(kb.database());
        CHECK(kb.add_trace(t, extract_feedback_rewards(t, domain), domain) ==
              kb::AddOutcome::added);
        CHECK(kb.add_trace(whole, extract_feedback_rewards(whole, domain), domain) ==
              kb::AddOutcome::added);
        tx.commit();
    }
    // Read back as it was given, and the same line with a null again is already there.
    const auto back = kb.trace("t1");
    REQUIRE(back);
    CHECK(back->profile == std::vector<std::pair<std::string, std::string>>{{"age", "adult"}});
    Trace again = trace_of(R"({"gender":null,"age":"adult"})");
    kb::canonicalize(again, domain);
    {
        kb::Transaction tx(kb.database());
        CHECK(kb.add_trace(again, extract_feedback_rewards(again, domain), domain) ==
              kb::AddOutcome::already_present);
        tx.commit();
    }
    // Learners see whole situations only: u's reward is passed over, w's is fed.
    auto rewards = fed(kb, domain);
    REQUIRE(rewards.size() == 1);
    CHECK(rewards[0].trace == "t2");

    // Inferred, but not enough: still passed over.
    {
        kb::Transaction tx(kb.database());
        kb.set_inferred("u", {{"gender", "male", 0.9}, {"gender", "female", 0.1}});
        kb.set_inferred("nobody", {{"gender", "male", 1.0}}); // not a user: nothing stored
        tx.commit();
    }
    CHECK(fed(kb, domain).size() == 1);
    CHECK(kb.inferred("nobody").empty());
    // Inferred with at least 0.95: read as known.
    {
        kb::Transaction tx(kb.database());
        kb.set_inferred("u", {{"gender", "male", 0.96}, {"gender", "female", 0.04}});
        tx.commit();
    }
    rewards = fed(kb, domain);
    REQUIRE(rewards.size() == 2);
    CHECK(rewards[0].trace == "t1");
    CHECK(rewards[0].situation == Situation{1, 1, 0});
    CHECK(kb.inferred("u") ==
          std::vector<kb::InferredValue>{{"gender", "male", 0.96}, {"gender", "female", 0.04}});

    const auto users = kb.users();
    REQUIRE(users.size() == 2);
    CHECK(users[0].name == "u");
    CHECK(users[0].traces == 1);
    CHECK(users[0].profile == std::vector<std::pair<std::string, std::string>>{{"age", "adult"}});
    CHECK(users[0].inferred.size() == 2);
    CHECK(users[1].name == "w");
    CHECK(users[1].profile.size() == 2);
    CHECK(users[1].inferred.empty());
    // Replaced whole.
    {
        kb::Transaction tx(kb.database());
        kb.set_inferred("u", {});
        tx.commit();
    }
    CHECK(kb.inferred("u").empty());
    CHECK(fed(kb, domain).size() == 1);
}

TEST_CASE(
    "a version 7 knowledge base is upgraded (schema 8 and on), its traces kept, nothing inferred") {
    const Domain domain = two_attributes();
    testing::Scratch scratch;
    const std::string path = scratch.file("old.db");
    Trace t = trace_of(R"({"age":"adult","gender":"male"})");
    kb::canonicalize(t, domain);
    {
        kb::Database db(path, kb::OpenMode::create);
        kb::migrate(db, 7);
        CHECK(kb::schema_version(db) == 7);
        CHECK_THROWS_AS(db.prepare("SELECT * FROM inferred_values"), kb::DatabaseError);
    }
    {
        // A schema 7 file holds traces as this build writes them: add one through the
        // knowledge base, then take the file back to version 7 without the new tables.
        kb::KnowledgeBase kb(path, kb::OpenMode::read_write);
        kb::Transaction tx(kb.database());
        kb.add_trace(t, extract_feedback_rewards(t, domain), domain);
        tx.commit();
        kb.database().prepare("DROP TABLE inferred_values").run();
        kb.database().prepare("DROP TABLE passed_over").run(); // schema 10
        kb.database().prepare("PRAGMA user_version = 7").run();
    }
    std::vector<std::pair<int, int>> told;
    kb::KnowledgeBase kb(path, kb::OpenMode::read_write,
                         {[&](int from, int to) { told.emplace_back(from, to); }, {}});
    CHECK(told == std::vector<std::pair<int, int>>{{7, kb::current_schema_version()}});
    CHECK(kb::schema_version(kb.database()) == kb::current_schema_version());
    CHECK(kb.trace("t1") == t);
    CHECK(fed(kb, domain).size() == 1);
    CHECK(kb.inferred("u").empty());
    const auto users = kb.users();
    REQUIRE(users.size() == 1);
    CHECK(users[0].profile.size() == 2);
}

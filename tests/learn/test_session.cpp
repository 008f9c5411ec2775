// The learning session as a library call, against a temporary knowledge base: batches, experts'
// resolutions, and a crash between recording the pending state and making it current.
#include "grammar/reader.hpp"
#include "kb/knowledge_base.hpp"
#include "kb/trace_json.hpp"
#include "learn/session.hpp"
#include "tests/support/random_traces.hpp"
#include "tests/support/read_models.hpp"

#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <unistd.h>

using namespace rapport;
namespace fs = std::filesystem;

namespace {

struct Scratch {
    fs::path dir;
    explicit Scratch(const std::string& name)
        : dir(fs::temp_directory_path() /
              ("rapport-session-" + name + "-" + std::to_string(::getpid()))) {
        fs::remove_all(dir);
        fs::create_directories(dir);
    }
    ~Scratch() { fs::remove_all(dir); }
    std::string operator/(const std::string& name) const { return (dir / name).string(); }
};

const Domain& example_domain() {
    static const Domain domain =
        testing::read_domain_file(RAPPORT_SOURCE_DIR "/examples/video_projection/video.domain");
    return domain;
}

// Traces [from, to) of one seeded sequence: the same ids and answers whatever the batches.
std::vector<Trace> traces(std::size_t from, std::size_t to) {
    std::mt19937_64 rng(7);
    std::vector<Trace> out;
    for (std::size_t i = 0; i < to; ++i) {
        Trace t = testing::random_trace(example_domain(), rng, "t" + std::to_string(i));
        if (i >= from) out.push_back(std::move(t));
    }
    return out;
}

void ingest(kb::KnowledgeBase& kb, const std::vector<Trace>& batch) {
    kb::Transaction t(kb.database());
    for (const auto& trace : batch)
        REQUIRE(kb.add_trace(trace, extract_feedback_rewards(trace, example_domain()),
                             example_domain()) == kb::AddOutcome::added);
    t.commit();
}

// One trace of `user` (profile as JSON, where a left-out attribute is unknown): a yes to
// move_kitchen at noon, in low brightness, at the given noise.
Trace kitchen_yes(const std::string& id, const std::string& user, const std::string& profile,
                  const std::string& noise) {
    auto parsed = kb::parse_trace_line(
        R"({"trace":")" + id + R"(","user":")" + user +
        R"(","activity":"video_projection","profile":)" + profile +
        R"(,"obsels":[{"kind":"env","attrs":{"noise":")" + noise +
        R"(","daytime":"noon","brightness":"low"}},)"
        R"({"kind":"robot","action":"move_kitchen"},{"kind":"user","feedback":"yes"}]})");
    REQUIRE(std::holds_alternative<Trace>(parsed));
    return std::get<Trace>(parsed);
}

learn::LearnReport learn_file(kb::KnowledgeBase& kb, const std::string& rules,
                              std::optional<learn::Algorithm> algorithm, bool rebuild = false,
                              learn::KeptLearner* kept = nullptr,
                              std::optional<bool> exceptions = std::nullopt) {
    learn::LearnRequest request;
    request.exceptions = exceptions;
    request.rules = rules;
    request.algorithm = algorithm;
    request.rebuild = rebuild;
    request.kept = kept;
    Diagnostics diagnostics;
    const auto result = learn::learn_rule_file(kb, example_domain(), request, diagnostics);
    for (const auto& d : diagnostics.items())
        INFO(render(d));
    REQUIRE(result.refusal == learn::Refusal::none);
    return result.report;
}

std::string read_file(const std::string& path) {
    std::ifstream in(path);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
}

// The contradictions found are the same ones, with the same support.
void check_same_contradictions(kb::KnowledgeBase& one, kb::KnowledgeBase& two) {
    const auto a = one.contradictions();
    const auto b = two.contradictions();
    REQUIRE(a.size() == b.size());
    for (std::size_t i = 0; i < a.size(); ++i) {
        CHECK(a[i].feedback_reward_id == b[i].feedback_reward_id);
        CHECK(a[i].rule == b[i].rule);
        CHECK(a[i].support == b[i].support);
    }
}

} // namespace

TEST_CASE("the same feedback in two batches learns what it learns in one") {
    for (const bool exceptions : {false, true})
        for (const auto algorithm :
             {learn::Algorithm::direct, learn::Algorithm::generalised, learn::Algorithm::robust}) {
            const std::string what = std::string(learn::algorithm_name(algorithm)) +
                                     (exceptions ? " with exceptions" : "");
            INFO(what);
            Scratch s(std::string("batches-") + learn::algorithm_name(algorithm));
            kb::KnowledgeBase one(s / "one.kb", kb::OpenMode::create);
            ingest(one, traces(0, 400));
            const auto whole =
                learn_file(one, s / "one.rules", algorithm, false, nullptr, exceptions);
            CHECK(whole.consumed > 0);
            // The random answers disagree with the group here and there: for the robust
            // learner, whose cells are widest, some user has a rule.
            if (exceptions) {
                if (algorithm == learn::Algorithm::robust)
                    CHECK(read_file(s / "one.rules").find(" for user ") != std::string::npos);
                CHECK(read_file(s / "one.rules")
                          .find("learned by " + std::string(learn::algorithm_name(algorithm)) +
                                " with exceptions\n") != std::string::npos);
            }

            kb::KnowledgeBase two(s / "two.kb", kb::OpenMode::create);
            ingest(two, traces(0, 150));
            const auto first =
                learn_file(two, s / "two.rules", algorithm, false, nullptr, exceptions);
            ingest(two, traces(150, 400));
            // The file's `learned by` line keeps the layer on.
            const auto second = learn_file(two, s / "two.rules", algorithm);
            CHECK_FALSE(second.from_scratch);
            CHECK(first.consumed + second.consumed == whole.consumed);
            CHECK(read_file(s / "two.rules") == read_file(s / "one.rules"));
            check_same_contradictions(one, two);
            // Nothing new: nothing fed, nothing written.
            const auto again = learn_file(two, s / "two.rules", std::nullopt);
            CHECK(again.consumed == 0);
            CHECK_FALSE(again.written);
            CHECK(again.algorithm == algorithm);
        }
}

TEST_CASE("a kept learner learns what a restored one does, and is dropped when its file changes") {
    for (const bool exceptions : {false, true})
        for (const auto algorithm :
             {learn::Algorithm::direct, learn::Algorithm::generalised, learn::Algorithm::robust}) {
            const std::string what = std::string(learn::algorithm_name(algorithm)) +
                                     (exceptions ? " with exceptions" : "");
            INFO(what);
            Scratch s(std::string("kept-") + learn::algorithm_name(algorithm));
            // Two knowledge bases fed alike: one learned with a kept learner, one restored each
            // time.
            kb::KnowledgeBase kept_kb(s / "kept.kb", kb::OpenMode::create);
            kb::KnowledgeBase fresh_kb(s / "fresh.kb", kb::OpenMode::create);
            const std::string kept_rules = s / "kept.rules", fresh_rules = s / "fresh.rules";
            learn::KeptLearner kept;
            auto step = [&](std::size_t from, std::size_t to, bool continued) {
                ingest(kept_kb, traces(from, to));
                ingest(fresh_kb, traces(from, to));
                const auto a = learn_file(kept_kb, kept_rules, algorithm, false, &kept, exceptions);
                const auto b =
                    learn_file(fresh_kb, fresh_rules, algorithm, false, nullptr, exceptions);
                CHECK(kept.holds());
                CHECK(a.consumed == b.consumed);
                CHECK(a.changes == b.changes);
                CHECK(read_file(kept_rules) == read_file(fresh_rules));
                // What it holds as written is what reading the file back gives, origins included.
                Diagnostics d;
                const auto source = grammar::load_source(kept_rules, d);
                REQUIRE(source);
                const auto read = grammar::read_rules(*source, example_domain(), d);
                REQUIRE(read);
                REQUIRE(kept.written());
                const RuleBase& held = *kept.written();
                REQUIRE(held.statements.size() == read->statements.size());
                for (std::size_t i = 0; i < held.statements.size(); ++i) {
                    CHECK(held.statements[i] == read->statements[i]);
                    CHECK(held.statements[i].origin.file == read->statements[i].origin.file);
                    CHECK(held.statements[i].origin.line == read->statements[i].origin.line);
                }
                CHECK(held.learned_by.learner == read->learned_by.learner);
                if (continued)
                    CHECK(a.restored == 0);
                else
                    CHECK(a.restored == b.restored);
                check_same_contradictions(kept_kb, fresh_kb);
            };
            step(0, 100, false);
            step(100, 200, true);
            step(200, 250, true);
            CHECK(learn_file(fresh_kb, fresh_rules, algorithm).restored > 0); // what keeping saves
            // An expert deletes a learned line from both files: the file is the learner's state
            // again, so the kept learner, which still holds the line, is not continued.
            for (const auto& path : {kept_rules, fresh_rules}) {
                std::string text = read_file(path);
                const auto at = text.find(
                    algorithm == learn::Algorithm::generalised ? "\nimportant " : "\nreward ");
                REQUIRE(at != std::string::npos);
                text.erase(at, text.find('\n', at + 1) - at);
                std::ofstream(path) << text;
            }
            step(250, 300, false);
            // A resolution replays everything: the kept learner is not continued either.
            const auto found = kept_kb.contradictions();
            if (!found.empty()) {
                REQUIRE(kept_kb.resolve(found.front().id, kb::Resolution::keep_feedback, "", "t",
                                        "") == kb::ResolveOutcome::resolved);
                REQUIRE(fresh_kb.resolve(fresh_kb.contradictions().front().id,
                                         kb::Resolution::keep_feedback, "", "t",
                                         "") == kb::ResolveOutcome::resolved);
                step(300, 310, false);
            }
            step(310, 330, true);
        }
}

TEST_CASE("experts' resolutions are applied: every feedback reward fed again with them") {
    Scratch s("resolutions");
    kb::KnowledgeBase kb(s / "kb", kb::OpenMode::create);
    ingest(kb, traces(0, 300));
    const std::string rules = s / "direct.rules";
    learn_file(kb, rules, learn::Algorithm::direct);
    const std::string before = read_file(rules);
    const auto found = kb.contradictions();
    REQUIRE(found.size() >= 2);

    // keep-feedback: the contradicted rule goes, the feedback counts, so the file now has a
    // reward for that very situation with the feedback's sign.
    const auto& c = found.front();
    REQUIRE(kb.resolve(c.id, kb::Resolution::keep_feedback, "", "tester", "") ==
            kb::ResolveOutcome::resolved);
    const auto replayed = learn_file(kb, rules, std::nullopt);
    CHECK(replayed.from_scratch);
    const std::string after = read_file(rules);
    CHECK(after != before);
    Diagnostics d;
    const auto source = grammar::load_source(rules, d);
    const auto learned = grammar::read_rules(*source, example_domain(), d);
    REQUIRE(learned);
    const Schema schema(example_domain(), learned->activity);
    const auto action = *schema.activity().action_index(c.rule.action);
    Situation situation(schema.size());
    for (const auto& [name, value] : c.profile)
        situation[*schema.find(name)] =
            static_cast<std::uint8_t>(*schema.attribute(*schema.find(name)).value_index(value));
    for (const auto& [name, value] : c.context)
        situation[*schema.find(name)] =
            static_cast<std::uint8_t>(*schema.attribute(*schema.find(name)).value_index(value));
    std::size_t agreeing = 0, opposing = 0;
    for (const auto& st : learned->statements)
        if (st.kind == StatementKind::reward && st.action == action &&
            st.condition.matches(situation))
            ++((st.value >= 0) == (c.value >= 0) ? agreeing : opposing);
    CHECK(agreeing >= 1);
    CHECK(opposing == 0);

    // Applied once: the next learn feeds nothing again.
    const auto next = learn_file(kb, rules, std::nullopt);
    CHECK_FALSE(next.from_scratch);
    CHECK(next.consumed == 0);
    CHECK(read_file(rules) == after);
    // Taking the resolution back replays again, to the file learned without it.
    REQUIRE(kb.unresolve(c.id, "tester", kb.contradiction(c.id)->resolved_at));
    CHECK(learn_file(kb, rules, std::nullopt).from_scratch);
    CHECK(read_file(rules) == before);
}

TEST_CASE("a crash between the pending state and the current one is recovered from the file") {
    Scratch s("crash");
    const std::string reference_rules = s / "reference.rules";
    {
        kb::KnowledgeBase reference(s / "reference.kb", kb::OpenMode::create);
        ingest(reference, traces(0, 300));
        learn_file(reference, reference_rules, learn::Algorithm::direct);
    }
    const std::string rules = s / "learned.rules";
    const std::string key = fs::weakly_canonical(rules).string();
    kb::KnowledgeBase kb(s / "kb", kb::OpenMode::create);
    ingest(kb, traces(0, 100));
    learn_file(kb, rules, learn::Algorithm::direct);
    const auto first = *kb.rule_file(key);
    ingest(kb, traces(100, 300));

    SUBCASE("the new state recorded, the file not replaced") {
        {
            kb::Transaction t(kb.database());
            kb.set_pending(first.id, "0123456789abcdef", kb.last_feedback_reward_id(), "direct",
                           "");
            t.commit();
        }
        const auto report = learn_file(kb, rules, std::nullopt);
        CHECK(report.consumed > 0); // the pending state was dropped: the feedback is fed now
    }
    SUBCASE("the file replaced, the new state not made current") {
        learn_file(kb, rules, std::nullopt);
        const auto done = *kb.rule_file(key);
        // Back to the moment before the confirmation: the old state current, the new pending.
        {
            kb::Transaction t(kb.database());
            kb.set_pending(done.id, done.content_hash, done.consumed_through, "direct", "");
            auto rewind = kb.database().prepare(
                "UPDATE rule_files SET consumed_through = ?, content_hash = ? WHERE id = ?");
            rewind.bind_all(first.consumed_through, first.content_hash, first.id).run();
            t.commit();
        }
        const auto report = learn_file(kb, rules, std::nullopt);
        CHECK(report.consumed == 0); // the file holds it already: nothing fed twice
        CHECK_FALSE(report.written);
    }
    CHECK(read_file(rules) == read_file(reference_rules));
    CHECK(kb.rule_file(key)->pending_hash.empty());
}

TEST_CASE("refusals are diagnostics: another learner without --rebuild, another activity") {
    Scratch s("refusals");
    kb::KnowledgeBase kb(s / "kb", kb::OpenMode::create);
    ingest(kb, traces(0, 50));
    const std::string rules = s / "learned.rules";
    learn_file(kb, rules, learn::Algorithm::direct);
    learn::LearnRequest request;
    request.rules = rules;
    request.algorithm = learn::Algorithm::generalised;
    Diagnostics diagnostics;
    const std::string before = read_file(rules);
    CHECK(learn::learn_rule_file(kb, example_domain(), request, diagnostics).refusal ==
          learn::Refusal::request);
    REQUIRE(diagnostics.has_errors());
    CHECK(diagnostics.items().front().message.find("--rebuild") != std::string::npos);
    CHECK(read_file(rules) == before);
    request.rebuild = true;
    Diagnostics none;
    CHECK(learn::learn_rule_file(kb, example_domain(), request, none).refusal ==
          learn::Refusal::none);
    CHECK(learn_file(kb, rules, std::nullopt).algorithm == learn::Algorithm::generalised);
}

TEST_CASE("an incremental learn comes back to the rewards it passed over for unknown profile "
          "values once the knowledge base holds them as known") {
    for (const bool keep : {false, true}) {
        INFO(std::string(keep ? "a kept learner" : "a learner restored each time"));
        Scratch s(keep ? "passed-over-kept" : "passed-over");
        kb::KnowledgeBase kb(s / "robot.kb", kb::OpenMode::create);
        // ann is known; hal and ivy leave their gender out.
        ingest(kb, {kitchen_yes("a1", "ann", R"({"age":"adult","gender":"male"})", "low"),
                    kitchen_yes("h1", "hal", R"({"age":"adult"})", "high"),
                    kitchen_yes("i1", "ivy", R"({"age":"child"})", "medium")});
        learn::KeptLearner kept;
        const auto learn = [&] {
            return learn_file(kb, s / "learned.rules", learn::Algorithm::direct, false,
                              keep ? &kept : nullptr);
        };
        const auto has = [&](const std::string& text) {
            return read_file(s / "learned.rules").find(text) != std::string::npos;
        };
        CHECK(learn().consumed == 1); // ann's only
        CHECK_FALSE(has("noise = high"));
        const auto infer = [&](const std::string& user, const std::string& gender) {
            kb::Transaction t(kb.database());
            kb.set_inferred(user, {{"gender", gender, 0.97},
                                   {"gender", gender == "male" ? "female" : "male", 0.03}});
            t.commit();
        };
        infer("hal", "male");
        // Nothing new since, but hal's reward is whole now: learned from; ivy's still waits.
        CHECK(learn().consumed == 1);
        CHECK(has("reward move_kitchen when age = adult and gender = male and noise = high"));
        CHECK_FALSE(has("noise = medium"));
        CHECK(learn().consumed == 0);
        infer("ivy", "female");
        CHECK(learn().consumed == 1);
        CHECK(has("reward move_kitchen when age = child and gender = female and noise = medium"));
        CHECK(learn().consumed == 0);
        // A rebuild over the same feedback, in the same order here, writes the same file.
        const std::string incremental = read_file(s / "learned.rules");
        learn_file(kb, s / "learned.rules", learn::Algorithm::direct, true);
        CHECK(read_file(s / "learned.rules") == incremental);
    }
}

TEST_CASE("a crash between the pending state and the current one keeps the rewards the state in "
          "place passed over") {
    Scratch s("crash-passed-over");
    kb::KnowledgeBase kb(s / "robot.kb", kb::OpenMode::create);
    // hal leaves his gender out: the first learn passes his reward over.
    ingest(kb, {kitchen_yes("a1", "ann", R"({"age":"adult","gender":"male"})", "low"),
                kitchen_yes("h1", "hal", R"({"age":"adult"})", "high")});
    const std::string rules = s / "learned.rules";
    const std::string key = fs::weakly_canonical(rules).string();
    CHECK(learn_file(kb, rules, learn::Algorithm::direct).consumed == 1);
    const auto first = *kb.rule_file(key);
    const std::int64_t hal = kb.last_feedback_reward_id();
    REQUIRE(kb.passed_over(first.id) == std::vector<std::int64_t>{hal});
    {
        kb::Transaction t(kb.database());
        kb.set_inferred("hal", {{"gender", "male", 0.97}, {"gender", "female", 0.03}});
        t.commit();
    }
    const auto has_hal = [&] {
        return read_file(rules).find("gender = male and noise = high") != std::string::npos;
    };

    SUBCASE("the new state recorded, the file not replaced: hal's reward still waits") {
        {
            kb::Transaction t(kb.database());
            kb.set_pending(first.id, "0123456789abcdef", first.consumed_through, "direct", "", {});
            t.commit();
        }
        CHECK(kb.passed_over(first.id) == std::vector<std::int64_t>{hal});
        CHECK(learn_file(kb, rules, std::nullopt).consumed == 1);
        CHECK(has_hal());
    }
    SUBCASE("the file replaced, the new state not made current: hal's reward is not fed twice") {
        CHECK(learn_file(kb, rules, std::nullopt).consumed == 1);
        const auto done = *kb.rule_file(key);
        REQUIRE(kb.passed_over(done.id).empty());
        // Back to the moment before the confirmation: the old state current (hal's reward
        // passed over), the new one pending (nothing passed over).
        {
            kb::Transaction t(kb.database());
            kb.set_pending(done.id, done.content_hash, done.consumed_through, "direct", "", {});
            kb.database()
                .prepare("UPDATE rule_files SET content_hash = ? WHERE id = ?")
                .bind_all(first.content_hash, first.id)
                .run();
            kb.database()
                .prepare("INSERT INTO passed_over (rule_file_id, pending, feedback_reward_id) "
                         "VALUES (?, 0, ?)")
                .bind_all(first.id, hal)
                .run();
            t.commit();
        }
        const auto report = learn_file(kb, rules, std::nullopt);
        CHECK(report.consumed == 0);
        CHECK_FALSE(report.written);
        CHECK(has_hal());
    }
    CHECK(kb.passed_over(first.id).empty());
    CHECK(learn_file(kb, rules, std::nullopt).consumed == 0);
    CHECK(kb.rule_file(key)->pending_hash.empty());
}

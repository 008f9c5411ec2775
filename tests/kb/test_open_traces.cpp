// Schema 7: the probability and answers columns of obsels, and traces being recorded (open
// traces) as a service keeps them: one committed transaction per obsel, read back after a
// restart, closed into exactly what add_trace stores; two connections of one process on one
// file, from two threads.
#include "kb/knowledge_base.hpp"
#include "kb/schema.hpp"
#include "kb/trace_json.hpp"
#include "tests/support/random_traces.hpp"
#include "tests/support/read_models.hpp"
#include "tests/support/scratch.hpp"

#include <doctest/doctest.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <functional>
#include <thread>
#include <unistd.h>

using namespace rapport;
namespace fs = std::filesystem;

namespace {

const std::string domain_path = RAPPORT_SOURCE_DIR "/examples/video_projection/video.domain";

Domain video() {
    return testing::read_domain_file(domain_path);
}

using testing::Scratch;

// A valid canonical trace whose robot obsels carry probabilities and whose user obsels name
// the robot obsel they answer.
Trace logged_trace(const Domain& domain, std::mt19937_64& rng, const std::string& id) {
    Trace t = testing::random_trace(domain, rng, id);
    REQUIRE(validate_trace(t, domain).empty());
    kb::canonicalize(t, domain);
    std::optional<std::size_t> last_robot;
    for (std::size_t k = 0; k < t.obsels.size(); ++k) {
        Obsel& o = t.obsels[k];
        if (o.kind == ObselKind::robot) {
            o.probability = 1.0 / static_cast<double>(2 + k % 5);
            last_robot = k;
        } else if (o.kind == ObselKind::user && last_robot) {
            o.answers = *last_robot;
        }
    }
    return t;
}

std::vector<Trace> all_traces(kb::KnowledgeBase& kb) {
    std::vector<Trace> out;
    kb.for_each_trace([&](const Trace& t) { out.push_back(t); });
    return out;
}

// `kb export` as it prints each trace.
std::vector<std::string> exported(kb::KnowledgeBase& kb) {
    std::vector<std::string> out;
    kb.for_each_trace([&](const Trace& t) { out.push_back(kb::to_json_line(t)); });
    return out;
}

std::vector<FeedbackReward> rewards_of(kb::KnowledgeBase& kb, const Domain& domain) {
    std::vector<FeedbackReward> out;
    kb.for_each_feedback_reward(domain, 0, 0, kb.last_feedback_reward_id(),
                                [&](const FeedbackReward& r) { out.push_back(r); });
    return out;
}

std::int64_t count(kb::KnowledgeBase& kb, kb::Sql sql) {
    auto s = kb.database().prepare(sql);
    REQUIRE(s.step());
    return s.integer(0);
}

} // namespace

TEST_CASE("schema 7: an obsel's probability and answers round-trip, and are part of its "
          "identity") {
    const Domain domain = video();
    Scratch scratch;
    std::mt19937_64 rng(7);
    const Trace t = logged_trace(domain, rng, "t1");
    REQUIRE(t.obsels.size() > 3);
    {
        kb::KnowledgeBase kb(scratch.file("kb.db"), kb::OpenMode::create);
        CHECK(kb::schema_version(kb.database()) == kb::current_schema_version());
        kb::Transaction tx(kb.database());
        CHECK(kb.add_trace(t, extract_feedback_rewards(t, domain), domain) ==
              kb::AddOutcome::added);
        tx.commit();
    }
    kb::KnowledgeBase kb(scratch.file("kb.db"), kb::OpenMode::read_write);
    const auto back = kb.trace("t1");
    REQUIRE(back);
    CHECK(*back == t);
    CHECK(back->obsels[1].probability.has_value());
    CHECK(all_traces(kb) == std::vector<Trace>{t});
    // Stored as typed values, NULL where the trace said nothing.
    CHECK(count(kb, "SELECT count(*) FROM obsels WHERE typeof(probability) = 'real'") ==
          count(kb, "SELECT count(*) FROM obsels WHERE kind = 'robot'"));
    CHECK(count(kb, "SELECT count(*) FROM obsels WHERE kind = 'env' AND probability IS NULL AND "
                    "answers IS NULL") > 0);
    CHECK(count(kb, "SELECT count(*) FROM obsels WHERE typeof(answers) = 'integer'") > 0);
    // The same trace but for a probability or an answered index is another trace.
    kb::Transaction tx(kb.database());
    CHECK(kb.add_trace(t, extract_feedback_rewards(t, domain), domain) ==
          kb::AddOutcome::already_present);
    for (auto change : std::vector<std::function<void(Trace&)>>{
             [](Trace& x) { x.obsels[1].probability = 0.99; },
             [](Trace& x) { x.obsels[1].probability.reset(); },
             [](Trace& x) {
                 for (auto& o : x.obsels)
                     if (o.answers) o.answers = *o.answers + 1;
             },
             [](Trace& x) {
                 for (auto& o : x.obsels)
                     o.answers.reset();
             },
         }) {
        Trace other = t;
        change(other);
        CHECK(kb.add_trace(other, extract_feedback_rewards(other, domain), domain) ==
              kb::AddOutcome::conflict);
    }
}

TEST_CASE("schema 7: the probability and answers columns refuse what is no probability or index") {
    kb::KnowledgeBase kb(":memory:", kb::OpenMode::memory);
    auto& db = kb.database();
    db.exec("INSERT INTO users (id, name) VALUES (1, 'u'); INSERT INTO profiles (id, user_id) "
            "VALUES (1, 1); INSERT INTO traces (id, name, user_id, profile_id, activity) VALUES "
            "(1, 't', 1, 1, 'a'); INSERT INTO open_traces (id, name, user, activity) VALUES (1, "
            "'o', 'u', 'a')");
    for (kb::Sql insert : {kb::Sql("INSERT INTO obsels (trace_id, seq, kind, probability, "
                                   "answers) VALUES (1, ?, 'robot', ?, ?)"),
                           kb::Sql("INSERT INTO open_obsels (open_trace_id, seq, kind, "
                                   "probability, answers) VALUES (1, ?, 'robot', ?, ?)")}) {
        auto s = db.prepare(insert);
        std::int64_t seq = 0;
        // Accepted: NULL, the bounds, an integer 1 stored as the REAL 1.0.
        s.bind_all(seq++, std::nullopt, std::nullopt).run();
        s.bind_all(seq++, 0.0, std::int64_t{0}).run();
        s.bind_all(seq++, 1.0, std::int64_t{12}).run();
        s.bind_all(seq++, std::int64_t{1}, std::nullopt).run();
        // Refused: out of range, negative, or of another type (a text that reads as a number
        // is that number, by the column's affinity, before the check).
        CHECK_THROWS_AS(s.bind_all(seq, 1.5, std::nullopt).run(), kb::DatabaseError);
        CHECK_THROWS_AS(s.bind_all(seq, -0.1, std::nullopt).run(), kb::DatabaseError);
        CHECK_THROWS_AS(s.bind_all(seq, "likely", std::nullopt).run(), kb::DatabaseError);
        CHECK_THROWS_AS(s.bind_all(seq, std::nullopt, std::int64_t{-1}).run(), kb::DatabaseError);
        CHECK_THROWS_AS(s.bind_all(seq, std::nullopt, 2.5).run(), kb::DatabaseError);
        s.reset();
    }
    CHECK(count(kb, "SELECT count(*) FROM obsels") == 4);
    CHECK(count(kb, "SELECT count(*) FROM open_obsels") == 4);
    // A NaN would be stored as NULL (no probability): add_trace refuses it.
    const Domain domain = video();
    std::mt19937_64 rng(1);
    Trace t = logged_trace(domain, rng, "nan");
    t.obsels[1].probability = std::nan("");
    kb::Transaction tx(db);
    CHECK_THROWS_AS(kb.add_trace(t, {}, domain), kb::DatabaseError);
}

TEST_CASE("an open trace: opened, appended to, recovered after a reopen, closed into what "
          "add_trace stores") {
    const Domain domain = video();
    Scratch scratch;
    std::mt19937_64 rng(11);
    const Trace finished = logged_trace(domain, rng, "live");
    const Trace other = logged_trace(domain, rng, "other");
    Trace header = finished;
    header.obsels.resize(1); // opened with its first obsel (the context)
    {
        kb::KnowledgeBase kb(scratch.file("kb.db"), kb::OpenMode::create);
        CHECK(kb.open_trace(header) == kb::OpenOutcome::opened);
        for (std::size_t k = 1; k < finished.obsels.size() / 2; ++k)
            CHECK(kb.append_open_obsel("live", finished.obsels[k]) == k);
        Trace empty = other;
        empty.obsels.clear();
        CHECK(kb.open_trace(empty) == kb::OpenOutcome::opened);
        CHECK(kb.append_open_obsel("nobody", finished.obsels[1]) == std::nullopt);
        CHECK(kb.stats().open_traces == 2);
        // Nothing of an open trace is a finished one's.
        CHECK(kb.stats().traces == 0);
        CHECK(kb.stats().obsels == 0);
        CHECK(exported(kb).empty());
        CHECK_FALSE(kb.trace("live"));
    } // closed without a word, as a killed server leaves it: every call was committed
    kb::KnowledgeBase kb(scratch.file("kb.db"), kb::OpenMode::read_write);
    auto open = kb.open_traces();
    REQUIRE(open.size() == 2);
    Trace half = finished;
    half.obsels.resize(finished.obsels.size() / 2);
    CHECK(open[0] == half);
    CHECK(open[1].id == "other");
    CHECK(open[1].obsels.empty());
    CHECK(open[1].profile == other.profile);
    // Continued after the restart where it stopped.
    for (std::size_t k = half.obsels.size(); k < finished.obsels.size(); ++k)
        CHECK(kb.append_open_obsel("live", finished.obsels[k]) == k);
    CHECK(kb.open_traces()[0] == finished);

    const auto rewards = extract_feedback_rewards(finished, domain);
    CHECK(kb.close_open_trace(finished, rewards, domain) == kb::AddOutcome::added);
    CHECK(kb.open_traces().size() == 1);
    CHECK(count(kb, "SELECT count(*) FROM open_obsels WHERE open_trace_id NOT IN (SELECT id FROM "
                    "open_traces)") == 0);
    // A close repeated (its answer lost in a crash) finds the trace stored.
    CHECK(kb.close_open_trace(finished, rewards, domain) == kb::AddOutcome::already_present);
    CHECK(kb.discard_open_trace("other"));
    CHECK_FALSE(kb.discard_open_trace("other"));
    CHECK(kb.open_traces().empty());
    CHECK(count(kb,
                "SELECT (SELECT count(*) FROM open_obsels) + (SELECT count(*) FROM "
                "open_obsel_attributes) + (SELECT count(*) FROM open_profile_attributes)") == 0);

    // The same trace ingested into a new knowledge base: the same rows, the same export.
    kb::KnowledgeBase ingested(scratch.file("ingested.db"), kb::OpenMode::create);
    {
        kb::Transaction tx(ingested.database());
        CHECK(ingested.add_trace(finished, rewards, domain) == kb::AddOutcome::added);
        tx.commit();
    }
    CHECK(all_traces(kb) == std::vector<Trace>{finished});
    CHECK(all_traces(kb) == all_traces(ingested));
    CHECK(exported(kb) == exported(ingested));
    CHECK(rewards_of(kb, domain) == rewards_of(ingested, domain));
    CHECK(rewards_of(kb, domain).size() == rewards.size());
    const auto a = kb.stats(), b = ingested.stats();
    CHECK(a.users == b.users);
    CHECK(a.obsels == b.obsels);
    CHECK(a.feedback_rewards == b.feedback_rewards);
    CHECK(a.open_traces == 0);
}

TEST_CASE("an open trace's id is taken while it is open or once it is stored; a conflicting "
          "close keeps it open") {
    const Domain domain = video();
    kb::KnowledgeBase kb(":memory:", kb::OpenMode::memory);
    std::mt19937_64 rng(5);
    const Trace stored = logged_trace(domain, rng, "stored");
    const Trace live = logged_trace(domain, rng, "live");
    {
        kb::Transaction tx(kb.database());
        kb.add_trace(stored, extract_feedback_rewards(stored, domain), domain);
        tx.commit();
    }
    CHECK(kb.open_trace(stored) == kb::OpenOutcome::conflict);
    CHECK(kb.open_trace(live) == kb::OpenOutcome::opened);
    CHECK(kb.open_trace(live) == kb::OpenOutcome::conflict);
    CHECK(kb.open_traces() == std::vector<Trace>{live});
    // Closing under the stored trace's id with other content: a conflict, nothing changes.
    Trace clash = live;
    clash.id = "stored";
    REQUIRE(kb.open_trace(clash) == kb::OpenOutcome::conflict);
    CHECK(kb.close_open_trace(clash, extract_feedback_rewards(clash, domain), domain) ==
          kb::AddOutcome::conflict);
    CHECK(kb.trace("stored") == stored);
    CHECK(kb.open_traces() == std::vector<Trace>{live});
    // Once discarded, the id is free again.
    CHECK(kb.discard_open_trace("live"));
    CHECK(kb.open_trace(live) == kb::OpenOutcome::opened);
}

TEST_CASE("two connections of one process on one file, from two threads: nothing is lost") {
    const Domain domain = video();
    Scratch scratch;
    const std::string path = scratch.file("kb.db");
    kb::KnowledgeBase server(path, kb::OpenMode::create);
    kb::KnowledgeBase learner(path, kb::OpenMode::read_write);
    constexpr int traces_each = 40;
    std::vector<Trace> recorded, ingested;
    std::mt19937_64 rng(13);
    for (int i = 0; i < traces_each; ++i) {
        recorded.push_back(logged_trace(domain, rng, "served" + std::to_string(i)));
        ingested.push_back(logged_trace(domain, rng, "batch" + std::to_string(i)));
    }
    std::atomic<int> failures{0};
    std::string first_failure;
    auto guarded = [&](auto work) {
        return [&, work] {
            try {
                work();
            } catch (const std::exception& e) {
                if (failures++ == 0) first_failure = e.what();
            }
        };
    };
    // The service: each trace opened, its obsels appended one transaction each, then closed.
    std::thread service(guarded([&] {
        for (const auto& t : recorded) {
            Trace header = t;
            header.obsels.clear();
            if (server.open_trace(header) != kb::OpenOutcome::opened) ++failures;
            for (std::size_t k = 0; k < t.obsels.size(); ++k)
                if (server.append_open_obsel(t.id, t.obsels[k]) != k) ++failures;
            if (server.close_open_trace(t, extract_feedback_rewards(t, domain), domain) !=
                kb::AddOutcome::added)
                ++failures;
        }
    }));
    // The learner's connection: traces added in small transactions, and reads between them.
    std::thread batch(guarded([&] {
        for (std::size_t i = 0; i < ingested.size(); i += 4) {
            {
                kb::Transaction tx(learner.database());
                for (std::size_t j = i; j < i + 4 && j < ingested.size(); ++j)
                    if (learner.add_trace(ingested[j],
                                          extract_feedback_rewards(ingested[j], domain),
                                          domain) != kb::AddOutcome::added)
                        ++failures;
                tx.commit();
            }
            rewards_of(learner, domain);
            learner.open_traces();
        }
    }));
    service.join();
    batch.join();
    CHECK_MESSAGE(failures.load() == 0, first_failure);
    kb::KnowledgeBase check(path, kb::OpenMode::read_only);
    CHECK(check.open_traces().empty());
    std::size_t obsels = 0, rewards = 0;
    for (const auto* set : {&recorded, &ingested})
        for (const auto& t : *set) {
            CAPTURE(t.id);
            CHECK(check.trace(t.id) == t);
            obsels += t.obsels.size();
            rewards += extract_feedback_rewards(t, domain).size();
        }
    const auto stats = check.stats();
    CHECK(stats.traces == 2 * traces_each);
    CHECK(stats.obsels == static_cast<std::int64_t>(obsels));
    CHECK(stats.feedback_rewards == static_cast<std::int64_t>(rewards));
    auto integrity = check.database().prepare("PRAGMA integrity_check");
    REQUIRE(integrity.step());
    CHECK(integrity.text(0) == "ok");
}

TEST_CASE("durability: FULL by default, NORMAL (process crashes only) when asked, per "
          "connection") {
    Scratch scratch;
    kb::KnowledgeBase server(scratch.file("kb.db"), kb::OpenMode::create);
    kb::KnowledgeBase other(scratch.file("kb.db"), kb::OpenMode::read_write);
    auto synchronous = [](kb::KnowledgeBase& kb) { return count(kb, "PRAGMA synchronous"); };
    CHECK(synchronous(server) == 2); // FULL
    server.set_durability(kb::Durability::process_crash);
    CHECK(synchronous(server) == 1); // NORMAL
    CHECK(synchronous(other) == 2);
    auto journal = server.database().prepare("PRAGMA journal_mode");
    REQUIRE(journal.step());
    CHECK(journal.text(0) == "wal"); // NORMAL is safe against kill -9 in WAL mode only
    server.set_durability(kb::Durability::full);
    CHECK(synchronous(server) == 2);
}

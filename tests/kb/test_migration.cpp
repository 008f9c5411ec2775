// Schema 6 on a real schema-5 knowledge base (tests/kb/data/schema5, made by make.sh with the
// rapport that wrote schema 5): upgraded in place, every record reads back as it was, and a
// learn afterwards has nothing to redo. Also the typed records themselves: long names, rule
// tests, the closed sets of statuses and resolutions, and the keys of rule files.
#include "grammar/file_io.hpp"
#include "grammar/reader.hpp"
#include "kb/knowledge_base.hpp"
#include "kb/schema.hpp"
#include "kb/trace_json.hpp"
#include "tests/support/process.hpp"
#include "tests/support/read_models.hpp"
#include "tests/support/scratch.hpp"

#include <doctest/doctest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

using namespace rapport;
namespace fs = std::filesystem;

namespace {

const fs::path data = fs::path(RAPPORT_SOURCE_DIR) / "tests/kb/data/schema5";
const std::string made_in = "/tmp/rapport-schema5/proj"; // where make.sh made it
const std::string domain_path = RAPPORT_SOURCE_DIR "/examples/video_projection/video.domain";

std::string read(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
}

Domain video() {
    return testing::read_domain_file(domain_path);
}

using testing::Scratch;

// The fixture copied to `dir`, with its rule files' paths moved there too (still schema 5):
// as if make.sh had been run in `dir`.
void install_fixture(const fs::path& dir) {
    fs::copy(data / "robot.kb", dir / "robot.kb");
    fs::create_directories(dir / "rules");
    fs::copy(data / "rules", dir / "rules", fs::copy_options::recursive);
    kb::Database db((dir / "robot.kb").string(), kb::OpenMode::read_write);
    REQUIRE(kb::schema_version(db) == 5);
    db.prepare("UPDATE rule_files SET path = ? || substr(path, ?)")
        .bind_all(fs::weakly_canonical(dir).string(), static_cast<std::int64_t>(made_in.size() + 1))
        .run();
}

std::string run_capturing(const std::vector<std::string>& argv, const fs::path& output) {
    const int code = testing::wait_for(testing::spawn(argv, output.string()));
    CHECK(code == 0);
    return read(output);
}

} // namespace

TEST_CASE("a real schema-5 knowledge base is upgraded in place and keeps every record") {
    const Domain domain = video();
    Scratch scratch;
    install_fixture(scratch.dir);
    const std::string path = (scratch.dir / "robot.kb").string();
    std::vector<std::pair<int, int>> told;
    {
        kb::KnowledgeBase kb(
            path, kb::OpenMode::read_write,
            kb::Notices{[&](int from, int to) { told.emplace_back(from, to); }, {}});
        CHECK(told == std::vector<std::pair<int, int>>{{5, kb::current_schema_version()}});
        CHECK(kb::schema_version(kb.database()) == kb::current_schema_version());
        auto check = kb.database().prepare("PRAGMA integrity_check");
        REQUIRE(check.step());
        CHECK(check.text(0) == "ok");
        CHECK_FALSE(kb.database().prepare("PRAGMA foreign_key_check").step());
        // The old text columns are gone.
        CHECK_THROWS_AS(kb.database().prepare("SELECT attributes FROM profiles"),
                        kb::DatabaseError);
        CHECK_THROWS_AS(kb.database().prepare("SELECT attrs FROM obsels"), kb::DatabaseError);
        CHECK_THROWS_AS(kb.database().prepare("SELECT situation FROM feedback_rewards"),
                        kb::DatabaseError);
        CHECK_THROWS_AS(kb.database().prepare("SELECT rule FROM contradictions"),
                        kb::DatabaseError);

        // Every trace, in order, equal to the JSON it was ingested from; and its feedback
        // rewards with their situations, in order.
        std::vector<Trace> ingested;
        std::ifstream in(data / "traces.jsonl");
        for (std::string line; std::getline(in, line);) {
            Trace t = std::get<Trace>(kb::parse_trace_line(line));
            kb::canonicalize(t, domain);
            ingested.push_back(t);
        }
        std::vector<Trace> stored;
        kb.for_each_trace([&](const Trace& t) { stored.push_back(t); });
        REQUIRE(stored.size() == 30);
        CHECK(stored == ingested);
        std::vector<FeedbackReward> expected, read_back;
        std::int64_t id = 0;
        for (const auto& t : ingested)
            for (auto r : extract_feedback_rewards(t, domain)) {
                r.id = ++id;
                r.trace = t.id;
                expected.push_back(r);
            }
        kb.for_each_feedback_reward(domain, 0, 0, kb.last_feedback_reward_id(),
                                    [&](const FeedbackReward& r) { read_back.push_back(r); });
        CHECK(read_back.size() == 322);
        CHECK(read_back == expected);

        // Rule files keyed relative to the knowledge base's folder, their state kept.
        auto keys = kb.database().prepare("SELECT path FROM rule_files ORDER BY id");
        std::vector<std::string> paths;
        while (keys.step())
            paths.push_back(keys.text(0));
        CHECK(paths == std::vector<std::string>{"rules/general.rules", "rules/robust.rules"});
        const auto general = kb.rule_file((scratch.dir / "rules/general.rules").string());
        REQUIRE(general);
        CHECK(general->algorithm == "generalised");
        CHECK(general->content_hash ==
              grammar::content_hash(read(scratch.dir / "rules/general.rules")));
        CHECK(kb.resolutions_applied(general->id) ==
              "234 split age\n237 keep-rule \n238 keep-feedback \n");

        // Contradictions and their resolutions, as the rapport that wrote schema 5 listed them
        // (the printed rule is compared by the golden case kt_migrate).
        const auto list = nlohmann::json::parse(read(data / "list.json"));
        const auto records = kb.contradictions();
        REQUIRE(records.size() == list.size());
        for (std::size_t i = 0; i < records.size(); ++i) {
            const auto& c = records[i];
            const auto& j = list[i];
            CAPTURE(c.id);
            CHECK(c.id == j["id"]);
            CHECK(kb::status_name(c.status) == j["status"]);
            CHECK(c.rule.action == j["action"]);
            CHECK(c.support == j["support"]);
            CHECK(c.found_at == j["found_at"]);
            CHECK(c.trace == j["feedback"]["trace"]);
            CHECK(c.value == j["feedback"]["value"]);
            CHECK(c.feedback == j["feedback"]["feedback"]);
            CHECK(c.profile.size() == j["feedback"]["profile"].size());
            CHECK(c.context.size() == j["feedback"]["context"].size());
            CHECK(c.resolution.has_value() == j.contains("resolution"));
            if (c.resolution) {
                CHECK(kb::resolution_name(*c.resolution) == j["resolution"]);
                CHECK(c.reviewer == j["reviewer"]);
                CHECK(c.resolved_at == j["at"]);
                CHECK(c.note == j["note"]);
                CHECK(c.argument == j.value("argument", ""));
            }
        }
        CHECK(records[0].resolution == kb::Resolution::split);
        CHECK(records[0].argument == "age");
        CHECK(records[0].rule.value == 1);
        CHECK(records[0].rule.condition ==
              std::vector<kb::AttributeTest>{
                  {"gender", {"male"}, {}}, {"noise", {"low"}, {}}, {"daytime", {"noon"}, {}}});
        CHECK(records[4].resolution == kb::Resolution::skip);
        const auto divided = nlohmann::json::parse(read(data / "divided.json"));
        CHECK(kb.divided_evidence().size() == divided.size());
        CHECK(kb.stats().suggestions == std::vector<std::string>{"weather: rainy mornings"});
    }

    // learn afterwards: nothing new to consume, no resolution to replay, no contradiction
    // reopened or found again, the rule files as they were.
    const std::string before = read(scratch.dir / "rules/general.rules");
    for (const char* file : {"rules/general.rules", "rules/robust.rules"}) {
        const std::string out =
            run_capturing({RAPPORT_BINARY, "learn", "--kb", path, "--domain", domain_path,
                           "--rules", (scratch.dir / file).string()},
                          scratch.dir / "learn.out");
        CAPTURE(out);
        CHECK(out.find("0 new feedback rewards consumed") != std::string::npos);
        CHECK(out.find("applying") == std::string::npos);
        CHECK(out.find("contradiction") == std::string::npos);
        CHECK(out.find("edited since") == std::string::npos);
    }
    // A file learned before `learned by` existed gains the line, and nothing else.
    const auto header_end = before.find('\n') + 1;
    CHECK(read(scratch.dir / "rules/general.rules") ==
          before.substr(0, header_end) + "learned by generalised\n" + before.substr(header_end));
    kb::KnowledgeBase kb(path, kb::OpenMode::read_only);
    CHECK(kb.stats().open_contradictions == 6);
    CHECK(kb.stats().resolved_contradictions == 5);
}

TEST_CASE("schema 6: the status and resolution columns take only their closed sets") {
    Scratch scratch;
    kb::KnowledgeBase kb((scratch.dir / "kb.db").string(), kb::OpenMode::create);
    auto& db = kb.database();
    db.exec(R"sql(
        INSERT INTO users (id, name) VALUES (1, 'u');
        INSERT INTO profiles (id, user_id) VALUES (1, 1);
        INSERT INTO traces (id, name, user_id, profile_id, activity) VALUES (1, 't', 1, 1, 'a');
        INSERT INTO feedback_rewards (id, trace_id, obsel_seq, activity, action, feedback, value)
            VALUES (1, 1, 1, 'a', 'x', 'no', -1);
        INSERT INTO rule_files (id, path, activity, algorithm) VALUES (1, 'r.rules', 'a', 'direct');
        INSERT INTO contradictions (id, rule_file_id, action, rule_value, support,
            feedback_reward_id, found_at) VALUES (1, 1, 'x', 1, 1, 1, 'now');
    )sql");
    auto set = [&](const char* status, const char* resolution) {
        return [&db, status, resolution] {
            db.prepare("UPDATE contradictions SET status = ?, resolution = ? WHERE id = 1")
                .bind_all(std::string(status),
                          resolution ? std::optional<std::string>(resolution) : std::nullopt)
                .run();
        };
    };
    CHECK_THROWS_AS(set("closed", nullptr)(), kb::DatabaseError);
    CHECK_THROWS_AS(set("resolved", "keep-both")(), kb::DatabaseError);
    CHECK_THROWS_AS(set("resolved", nullptr)(), kb::DatabaseError);
    CHECK_THROWS_AS(set("open", "skip")(), kb::DatabaseError);
    for (const auto r :
         {kb::Resolution::keep_rule, kb::Resolution::keep_feedback, kb::Resolution::split,
          kb::Resolution::missing_attribute, kb::Resolution::skip, kb::Resolution::exception}) {
        CHECK(kb::resolution_named(kb::resolution_name(r)) == r);
        CHECK_NOTHROW(set("resolved", kb::resolution_name(r))());
    }
    // Schema 9: an exception (the last one set) changes learning, as keep-rule, keep-feedback
    // and split do.
    const auto verdicts = kb.verdicts(1);
    REQUIRE(verdicts.size() == 1);
    CHECK(verdicts[0].resolution == kb::Resolution::exception);
    CHECK_FALSE(kb::resolution_named("keep_rule"));
}

TEST_CASE("schema 6: names of 256 bytes, the longest the grammar takes, round-trip") {
    // The grammar's identifiers have no `=` or space (grammar/common_def.hpp), and a trace
    // names only what its domain declares, so no stored name can hold them.
    const std::string attribute(256, 'a'), value(256, 'v'), action(256, 'x');
    const std::string source = "profile { " + attribute + ": " + value +
                               " | other }\nfeedback { yes = +1 no = -1 }\nactivity watch {\n"
                               "    context { " +
                               std::string(255, 'c') + "b: " + value +
                               " | low }\n    phase p: " + action + " | y\n}\n";
    Diagnostics d;
    const auto domain = grammar::read_domain({"long.domain", source}, d);
    REQUIRE(domain);
    Trace t;
    t.id = std::string(256, 't');
    t.user = "u";
    t.activity = "watch";
    t.profile = {{attribute, value}};
    t.obsels = {{ObselKind::env, "", "", "", "", {{std::string(255, 'c') + "b", value}}, {}, {}},
                {ObselKind::robot, "", "", action, "", {}, {}, {}},
                {ObselKind::user, "", "", "", "no", {}, {}, {}}};
    REQUIRE(validate_trace(t, *domain).empty());
    Scratch scratch;
    const std::string path = (scratch.dir / "kb.db").string();
    {
        kb::KnowledgeBase kb(path, kb::OpenMode::create);
        kb::Transaction tx(kb.database());
        CHECK(kb.add_trace(t, extract_feedback_rewards(t, *domain), *domain) ==
              kb::AddOutcome::added);
        tx.commit();
    }
    kb::KnowledgeBase kb(path, kb::OpenMode::read_only);
    CHECK(kb.trace(t.id) == t);
    std::vector<FeedbackReward> rewards;
    kb.for_each_feedback_reward(*domain, 0, 0, 10,
                                [&](const FeedbackReward& r) { rewards.push_back(r); });
    REQUIRE(rewards.size() == 1);
    CHECK(rewards[0].situation == Situation{0, 0});
}

TEST_CASE("schema 6: a profile is stored once per user and distinct attribute list") {
    Diagnostics d;
    const auto domain = grammar::read_domain(
        {"w.domain", "profile { age: child | adult }\nfeedback { yes = +1 }\nactivity watch {\n"
                     "    phase p: a | b\n}\n"},
        d);
    REQUIRE(domain);
    Scratch scratch;
    kb::KnowledgeBase kb((scratch.dir / "kb.db").string(), kb::OpenMode::create);
    auto trace = [](const std::string& id, const std::string& user, const std::string& age) {
        Trace t;
        t.id = id;
        t.user = user;
        t.activity = "watch";
        t.profile = {{"age", age}};
        return t;
    };
    for (const auto& t :
         {trace("1", "u", "child"), trace("2", "u", "child"), trace("3", "u", "adult"),
          trace("4", "v", "child"), trace("5", "u", "adult")})
        kb.add_trace(t, {}, *domain);
    auto count = kb.database().prepare("SELECT count(*) FROM profiles");
    REQUIRE(count.step());
    CHECK(count.integer(0) == 3);
    CHECK(kb.trace("5")->profile ==
          std::vector<std::pair<std::string, std::string>>{{"age", "adult"}});
}

TEST_CASE("rule files are keyed relative to the knowledge base's folder, or else absolutely") {
    const fs::path kb_folder = "/p/project";
    CHECK(kb::rule_file_key(kb_folder, "/p/project/rules/learned.rules") == "rules/learned.rules");
    CHECK(kb::rule_file_key(kb_folder, "/p/project/x.rules") == "x.rules");
    CHECK(kb::rule_file_key(kb_folder, "/p/project/rules/../y.rules") == "y.rules");
    CHECK(kb::rule_file_key(kb_folder, "/p/x.rules") == "../x.rules");
    CHECK(kb::rule_file_key(kb_folder, "/p/other/x.rules") == "../other/x.rules");
    // Further up is another tree: moving the project would not carry it along.
    CHECK(kb::rule_file_key(kb_folder, "/q/x.rules") == "/q/x.rules");
    CHECK(kb::rule_file_key(kb_folder, "/x.rules") == "/x.rules");
    CHECK(kb::rule_file_key("/", "/x.rules") == "x.rules");
    CHECK(kb::rule_file_key({}, "/p/x.rules") == "/p/x.rules");

    // Through a knowledge base: a relative path given is taken from the working folder, and the
    // key reads back as the file's absolute path.
    Scratch scratch;
    fs::create_directories(scratch.dir / "kb");
    const fs::path real = fs::weakly_canonical(scratch.dir);
    kb::KnowledgeBase kb((scratch.dir / "kb/robot.kb").string(), kb::OpenMode::create);
    CHECK(kb.rule_file_key((scratch.dir / "kb/rules/a.rules").string()) == "rules/a.rules");
    CHECK(kb.rule_file_key((scratch.dir / "b.rules").string()) == "../b.rules");
    CHECK(kb.rule_file_path("../b.rules") == (real / "b.rules").string());
    CHECK(kb.rule_file_path("/q/x.rules") == "/q/x.rules");
    const auto registered =
        kb.register_rule_file((scratch.dir / "kb/rules/a.rules").string(), "watch", "direct");
    const auto found = kb.rule_file((real / "kb/./rules/a.rules").string());
    REQUIRE(found);
    CHECK(found->id == registered.id);
}

namespace {
// A schema-5 file with one contradiction whose printed rule is `rule`.
void schema5_with_rule(const std::string& path, const std::string& rule) {
    kb::Database db(path, kb::OpenMode::create);
    kb::migrate(db, 5);
    db.exec(R"sql(
        INSERT INTO users (id, name) VALUES (1, 'u');
        INSERT INTO profiles (id, user_id, attributes) VALUES (1, 1, 'age=adult');
        INSERT INTO traces (id, name, user_id, profile_id, activity) VALUES (1, 't', 1, 1, 'a');
        INSERT INTO obsels (trace_id, seq, kind, action, feedback, attrs) VALUES
            (1, 0, 'env', NULL, NULL, 'noise=low light=dim'), (1, 1, 'robot', 'x', NULL, NULL),
            (1, 2, 'user', NULL, 'no', NULL);
        INSERT INTO feedback_rewards (id, trace_id, obsel_seq, activity, action, feedback, value,
            situation) VALUES (1, 1, 2, 'a', 'x', 'no', -1, 'age=adult noise=low light=dim');
        INSERT INTO rule_files (id, path, activity, algorithm) VALUES (1, '/x/r.rules', 'a',
            'generalised');
    )sql");
    db.prepare("INSERT INTO contradictions (rule_file_id, action, rule, support, "
               "feedback_reward_id, found_at, status, resolution, argument, reviewer, "
               "resolved_at, note) VALUES (1, 'x', ?, 2, 1, 'then', 'resolved', 'keep-rule', "
               "NULL, 'bob', 'later', '')")
        .bind_all(rule)
        .run();
}
} // namespace

TEST_CASE("migration 6 reads every printed test form of a rule, and refuses one it cannot read") {
    Scratch scratch;
    const std::string path = (scratch.dir / "old.db").string();
    schema5_with_rule(path,
                      "reward x when age != child and noise in {low, high} and light = dim => "
                      "-0.5");
    {
        kb::KnowledgeBase kb(path, kb::OpenMode::read_write);
        const auto c = kb.contradiction(1);
        REQUIRE(c);
        CHECK(c->rule ==
              kb::LearnedRule{
                  "x",
                  {{"age", {}, {"child"}}, {"noise", {"low", "high"}, {}}, {"light", {"dim"}, {}}},
                  -0.5});
        CHECK(c->support == 2);
        CHECK(c->status == kb::Status::resolved);
        CHECK(c->resolution == kb::Resolution::keep_rule);
        CHECK(c->reviewer == "bob");
        CHECK(c->profile == std::vector<std::pair<std::string, std::string>>{{"age", "adult"}});
        CHECK(c->context ==
              std::vector<std::pair<std::string, std::string>>{{"noise", "low"}, {"light", "dim"}});
        // A file on another tree keeps its absolute key.
        CHECK(c->rule_file == "/x/r.rules");
        // `age != child`, read against a domain: every value but child.
        Diagnostics d;
        const auto domain = grammar::read_domain(
            {"a.domain", "profile { age: child | teen | adult }\nfeedback { no = -1 }\n"
                         "activity a {\n    context { noise: low | mid | high  light: dim | lit }\n"
                         "    phase p: x | y\n}\n"},
            d);
        REQUIRE(domain);
        const Schema schema(*domain, 0);
        const auto condition = kb::condition_of(c->rule.condition, schema);
        REQUIRE(condition);
        CHECK(condition->mask(0) == 0b110);
        CHECK(condition->mask(1) == 0b101);
        CHECK(condition->mask(2) == 0b01);
        CHECK(kb::tests_of(*condition, schema) ==
              std::vector<kb::AttributeTest>{{"age", {"teen", "adult"}, {"child"}},
                                             {"noise", {"low", "high"}, {"mid"}},
                                             {"light", {"dim"}, {"lit"}}});
        CHECK_FALSE(kb::condition_of({{"colour", {"red"}, {}}}, schema));
    }
    for (const std::string bad :
         {"reward x when age ~ child => +1", "reward y => +1", "reward x => 1e999x", "forbid x"}) {
        CAPTURE(bad);
        const std::string broken = (scratch.dir / "broken.db").string();
        fs::remove(broken);
        schema5_with_rule(broken, bad);
        CHECK_THROWS_WITH_AS(kb::KnowledgeBase(broken, kb::OpenMode::read_write),
                             doctest::Contains("contradiction 1 has the rule"), kb::DatabaseError);
        kb::Database db(broken, kb::OpenMode::read_only);
        CHECK(kb::schema_version(db) == 5); // nothing changed
    }
}

TEST_CASE("a real schema-6 knowledge base is upgraded to 7 once, its traces read back as "
          "ingested") {
    const fs::path data6 = fs::path(RAPPORT_SOURCE_DIR) / "tests/kb/data/schema6";
    const Domain domain = video();
    Scratch scratch;
    const std::string path = (scratch.dir / "robot.kb").string();
    fs::copy(data6 / "robot.kb", path);
    {
        kb::Database db(path, kb::OpenMode::read_write);
        REQUIRE(kb::schema_version(db) == 6);
        CHECK_THROWS_AS(db.prepare("SELECT probability, answers FROM obsels"), kb::DatabaseError);
    }
    // A reader asks for the upgrade and changes nothing.
    CHECK_THROWS_WITH_AS(kb::KnowledgeBase(path, kb::OpenMode::read_only),
                         doctest::Contains("has schema version 6 and must be upgraded"),
                         kb::DatabaseError);
    std::vector<std::pair<int, int>> told;
    const kb::Notices notices{[&](int from, int to) { told.emplace_back(from, to); }, {}};
    std::vector<Trace> ingested;
    std::ifstream in(data6 / "traces.jsonl");
    for (std::string line; std::getline(in, line);) {
        Trace t = std::get<Trace>(kb::parse_trace_line(line));
        kb::canonicalize(t, domain);
        ingested.push_back(t);
    }
    REQUIRE(ingested.size() == 12);
    {
        kb::KnowledgeBase kb(path, kb::OpenMode::read_write, notices);
        CHECK(told == std::vector<std::pair<int, int>>{{6, kb::current_schema_version()}});
        CHECK(kb::schema_version(kb.database()) == kb::current_schema_version());
        auto check = kb.database().prepare("PRAGMA integrity_check");
        REQUIRE(check.step());
        CHECK(check.text(0) == "ok");
        CHECK_FALSE(kb.database().prepare("PRAGMA foreign_key_check").step());
        // The old rows gain NULLs: no probability, no answered obsel named.
        auto nulls = kb.database().prepare(
            "SELECT count(*), count(probability), count(answers) FROM obsels");
        REQUIRE(nulls.step());
        CHECK(nulls.integer(0) == 300);
        CHECK(nulls.integer(1) == 0);
        CHECK(nulls.integer(2) == 0);
        std::vector<Trace> stored;
        kb.for_each_trace([&](const Trace& t) { stored.push_back(t); });
        CHECK(stored == ingested);
        CHECK(kb.open_traces().empty());
        CHECK(kb.stats().open_traces == 0);
        // The same traces again are already there (their identity includes the new columns).
        kb::Transaction tx(kb.database());
        for (const auto& t : ingested)
            CHECK(kb.add_trace(t, extract_feedback_rewards(t, domain), domain) ==
                  kb::AddOutcome::already_present);
    }
    // Upgraded once: the next open has nothing to do.
    kb::KnowledgeBase again(path, kb::OpenMode::read_write, notices);
    CHECK(told.size() == 1);
    // `kb stats` as schema 6 printed it, and a row for the open traces.
    std::string expected = read(data6 / "stats.txt");
    const auto traces_line = expected.find("obsels");
    expected.insert(traces_line, "open traces       0\n");
    CHECK(run_capturing({RAPPORT_BINARY, "kb", "stats", "--kb", path}, scratch.dir / "stats") ==
          expected);
}

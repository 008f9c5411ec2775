#include "kb/schema.hpp"

#include "kb/knowledge_base.hpp"

#include <array>
#include <charconv>
#include <string>

namespace rapport::kb {

namespace {

void to_schema_6(Database& db);

// Each step moves the schema from version i to i + 1 and ends by setting user_version (a
// pragma takes no bound parameter, so the number is part of the step's text). A step that SQL
// alone cannot do has C++ work (`convert`) between its two parts. Never edit a released step:
// add one.
struct Step {
    Sql sql;
    void (*convert)(Database&) = nullptr;
    Sql finish = "";
};

constexpr std::array<Step, 10> migrations = {

    // 1: what the robot observed. A profile row is kept per distinct profile of a user, so a
    // trace keeps the profile it was made with; a user's current profile is its latest trace's.
    Step{R"sql(
    CREATE TABLE users (
        id INTEGER PRIMARY KEY,
        name TEXT NOT NULL UNIQUE);
    CREATE TABLE profiles (
        id INTEGER PRIMARY KEY,
        user_id INTEGER NOT NULL REFERENCES users(id),
        attributes TEXT NOT NULL,
        UNIQUE (user_id, attributes));
    CREATE TABLE traces (
        id INTEGER PRIMARY KEY,
        name TEXT NOT NULL UNIQUE,
        user_id INTEGER NOT NULL REFERENCES users(id),
        profile_id INTEGER NOT NULL REFERENCES profiles(id),
        activity TEXT NOT NULL,
        content TEXT NOT NULL);
    CREATE TABLE obsels (
        trace_id INTEGER NOT NULL REFERENCES traces(id),
        seq INTEGER NOT NULL,
        kind TEXT NOT NULL CHECK (kind IN ('env', 'robot', 'user')),
        at TEXT,
        subject TEXT,
        action TEXT,
        feedback TEXT,
        attrs TEXT,
        PRIMARY KEY (trace_id, seq)) WITHOUT ROWID;
    CREATE TABLE feedback_rewards (
        id INTEGER PRIMARY KEY,
        trace_id INTEGER NOT NULL REFERENCES traces(id),
        obsel_seq INTEGER NOT NULL,
        activity TEXT NOT NULL,
        action TEXT NOT NULL,
        feedback TEXT NOT NULL,
        value REAL NOT NULL,
        situation TEXT NOT NULL);
    CREATE INDEX feedback_rewards_by_activity ON feedback_rewards (activity, id);
    PRAGMA user_version = 1;
    )sql"},
    // 2: what the learners did with it: per rule file, how far it has consumed the feedback
    // rewards and the hash of the file that state belongs to (with a pending state while the
    // file is being replaced), and the contradictions it found (the set EC) with their review.

    Step{R"sql(
    CREATE TABLE rule_files (
        id INTEGER PRIMARY KEY,
        path TEXT NOT NULL UNIQUE,
        activity TEXT NOT NULL,
        algorithm TEXT NOT NULL,
        consumed_through INTEGER NOT NULL DEFAULT 0,
        content_hash TEXT,
        pending_hash TEXT,
        pending_through INTEGER);

    CREATE TABLE contradictions (
        id INTEGER PRIMARY KEY,
        rule_file_id INTEGER NOT NULL REFERENCES rule_files(id),
        action TEXT NOT NULL,
        rule TEXT NOT NULL,
        support INTEGER NOT NULL,
        feedback_reward_id INTEGER NOT NULL REFERENCES feedback_rewards(id),
        found_at TEXT NOT NULL,
        status TEXT NOT NULL DEFAULT 'open' CHECK (status IN ('open', 'resolved')),
        resolution TEXT,
        argument TEXT,
        reviewer TEXT,
        resolved_at TEXT,
        note TEXT,
        UNIQUE (rule_file_id, feedback_reward_id));
    CREATE INDEX contradictions_by_status ON contradictions (status, id);
    PRAGMA user_version = 2;
    )sql"},
    // 3: which experts' resolutions a rule file's state reflects, so that learn replays the
    // feedback when they change.
    Step{R"sql(
    ALTER TABLE rule_files ADD COLUMN resolutions_applied TEXT NOT NULL DEFAULT '';
    ALTER TABLE rule_files ADD COLUMN pending_algorithm TEXT;
    ALTER TABLE rule_files ADD COLUMN pending_resolutions TEXT;
    PRAGMA user_version = 3;
    )sql"},
    // 4: the answers behind each reward rule of a robust learner's file, for review.
    Step{R"sql(
    CREATE TABLE evidence (
        rule_file_id INTEGER NOT NULL REFERENCES rule_files(id),
        action TEXT NOT NULL,
        rule TEXT NOT NULL,
        yes INTEGER NOT NULL,
        no INTEGER NOT NULL,
        PRIMARY KEY (rule_file_id, rule));
    PRAGMA user_version = 4;
    )sql"},
    // 5: faster ingest. A trace's JSON is no longer kept beside its rows (the rows hold all of
    // it; the copy was a third of the file); the kind check compares with each kind in turn,
    // since SQLite evaluates an IN list of three or more through a temporary index, every row.
    Step{R"sql(
    CREATE TABLE obsels_5 (
        trace_id INTEGER NOT NULL REFERENCES traces(id),
        seq INTEGER NOT NULL,
        kind TEXT NOT NULL CHECK (kind = 'env' OR kind = 'robot' OR kind = 'user'),
        at TEXT,
        subject TEXT,
        action TEXT,
        feedback TEXT,
        attrs TEXT,
        PRIMARY KEY (trace_id, seq)) WITHOUT ROWID;
    INSERT INTO obsels_5 SELECT trace_id, seq, kind, at, subject, action, feedback, attrs
        FROM obsels;
    DROP TABLE obsels;
    ALTER TABLE obsels_5 RENAME TO obsels;
    ALTER TABLE traces DROP COLUMN content;
    PRAGMA user_version = 5;
    )sql"},

    // 6: typed records. Profiles and env obsels' attributes become rows of (owner, attribute,
    // value, seq), seq keeping the order a trace gave. A feedback reward's situation is no
    // longer stored: it is its trace's profile and the context its env obsels set before it
    // (as extract_feedback_rewards takes it), read from those rows. A contradiction's
    // learned rule becomes its value and rows of the values each attribute test allows (and
    // excludes); status and resolution are checked against their closed sets. Rule files are
    // keyed by their path relative to the knowledge base's folder (rule_file_key). The C++
    // part (to_schema_6) decodes the old `k=v` texts and printed rules into the new tables.
    Step{R"sql(
    CREATE TABLE profiles_6 (
        id INTEGER PRIMARY KEY,
        user_id INTEGER NOT NULL REFERENCES users(id));
    INSERT INTO profiles_6 SELECT id, user_id FROM profiles;
    CREATE TABLE profile_attributes (
        profile_id INTEGER NOT NULL REFERENCES profiles(id),
        attribute TEXT NOT NULL,
        value TEXT NOT NULL,
        seq INTEGER NOT NULL,
        PRIMARY KEY (profile_id, attribute)) WITHOUT ROWID;
    CREATE TABLE obsel_attributes (
        trace_id INTEGER NOT NULL,
        obsel_seq INTEGER NOT NULL,
        attribute TEXT NOT NULL,
        value TEXT NOT NULL,
        seq INTEGER NOT NULL,
        PRIMARY KEY (trace_id, obsel_seq, attribute),
        FOREIGN KEY (trace_id, obsel_seq) REFERENCES obsels(trace_id, seq)) WITHOUT ROWID;
    CREATE TABLE contradictions_6 (
        id INTEGER PRIMARY KEY,
        rule_file_id INTEGER NOT NULL REFERENCES rule_files(id),
        action TEXT NOT NULL,
        rule_value REAL NOT NULL,
        support INTEGER NOT NULL,
        feedback_reward_id INTEGER NOT NULL REFERENCES feedback_rewards(id),
        found_at TEXT NOT NULL,
        status TEXT NOT NULL DEFAULT 'open' CHECK (status IN ('open', 'resolved')),
        resolution TEXT CHECK (resolution IN
            ('keep-rule', 'keep-feedback', 'split', 'missing-attribute', 'skip')),
        argument TEXT,
        reviewer TEXT,
        resolved_at TEXT,
        note TEXT,
        CHECK ((status = 'open') = (resolution IS NULL)),
        UNIQUE (rule_file_id, feedback_reward_id));
    INSERT INTO contradictions_6 (id, rule_file_id, action, rule_value, support,
            feedback_reward_id, found_at, status, resolution, argument, reviewer, resolved_at,
            note)
        SELECT id, rule_file_id, action, 0, support, feedback_reward_id, found_at, status,
            resolution, argument, reviewer, resolved_at, note FROM contradictions;
    CREATE TABLE rule_tests (
        contradiction_id INTEGER NOT NULL REFERENCES contradictions(id),
        attribute TEXT NOT NULL,
        value TEXT NOT NULL,
        allowed INTEGER NOT NULL CHECK (allowed IN (0, 1)),
        seq INTEGER NOT NULL,
        PRIMARY KEY (contradiction_id, attribute, value)) WITHOUT ROWID;
    )sql",
         to_schema_6, R"sql(
    DROP TABLE profiles;
    ALTER TABLE profiles_6 RENAME TO profiles;
    CREATE INDEX profiles_by_user ON profiles (user_id);
    ALTER TABLE obsels DROP COLUMN attrs;
    ALTER TABLE feedback_rewards DROP COLUMN situation;
    DROP TABLE contradictions;
    ALTER TABLE contradictions_6 RENAME TO contradictions;
    CREATE INDEX contradictions_by_status ON contradictions (status, id);
    PRAGMA user_version = 6;
    )sql"},

    // 7: what a service needs (issue 20). A robot obsel keeps the probability that the deciding
    // policy chose its action (for off-policy evaluation), a user obsel the index of the robot
    // obsel it answers; both NULL when the trace did not say. Traces still being recorded live
    // in open_* tables, one small transaction per obsel, until they are closed into the tables
    // above (as ingest would store them) or discarded: a finished trace's tables never hold
    // half a trace, and `kb export` does not see open ones. An open trace keeps its user's
    // name (no users row until it is closed) and its profile as rows of its own. A feedback
    // reward keeps the index of the robot obsel it counts for (action_seq), whose context is its
    // situation: an answer may come after other obsels (`answers`), and a silence reward (feedback
    // `silence`) counts for its own robot obsel (action_seq = obsel_seq). Rewards stored before
    // came from answers directly after their action.
    Step{R"sql(
    ALTER TABLE feedback_rewards ADD COLUMN action_seq INTEGER NOT NULL DEFAULT 0;
    UPDATE feedback_rewards SET action_seq = obsel_seq - 1;
    ALTER TABLE obsels ADD COLUMN probability REAL CHECK (probability IS NULL OR
        (typeof(probability) = 'real' AND probability >= 0 AND probability <= 1));
    ALTER TABLE obsels ADD COLUMN answers INTEGER CHECK (answers IS NULL OR
        (typeof(answers) = 'integer' AND answers >= 0));
    CREATE TABLE open_traces (
        id INTEGER PRIMARY KEY,
        name TEXT NOT NULL UNIQUE,
        user TEXT NOT NULL,
        activity TEXT NOT NULL);
    CREATE TABLE open_profile_attributes (
        open_trace_id INTEGER NOT NULL REFERENCES open_traces(id),
        attribute TEXT NOT NULL,
        value TEXT NOT NULL,
        seq INTEGER NOT NULL,
        PRIMARY KEY (open_trace_id, attribute)) WITHOUT ROWID;
    CREATE TABLE open_obsels (
        open_trace_id INTEGER NOT NULL REFERENCES open_traces(id),
        seq INTEGER NOT NULL,
        kind TEXT NOT NULL CHECK (kind = 'env' OR kind = 'robot' OR kind = 'user'),
        at TEXT,
        subject TEXT,
        action TEXT,
        feedback TEXT,
        probability REAL CHECK (probability IS NULL OR
            (typeof(probability) = 'real' AND probability >= 0 AND probability <= 1)),
        answers INTEGER CHECK (answers IS NULL OR (typeof(answers) = 'integer' AND answers >= 0)),
        PRIMARY KEY (open_trace_id, seq)) WITHOUT ROWID;
    CREATE TABLE open_obsel_attributes (
        open_trace_id INTEGER NOT NULL,
        obsel_seq INTEGER NOT NULL,
        attribute TEXT NOT NULL,
        value TEXT NOT NULL,
        seq INTEGER NOT NULL,
        PRIMARY KEY (open_trace_id, obsel_seq, attribute),
        FOREIGN KEY (open_trace_id, obsel_seq) REFERENCES open_obsels(open_trace_id, seq))
        WITHOUT ROWID;
    PRAGMA user_version = 7;
    )sql"},

    // 8: profiles that are not fully known (issue 21). A trace's profile already could leave an
    // attribute out (it has no profile_attributes row then): nothing changes for traces. What
    // profile completion inferred of a user's unknown values is kept, one row per value with
    // its probability, replaced whole at each inference.
    Step{R"sql(
    CREATE TABLE inferred_values (
        user_id INTEGER NOT NULL REFERENCES users(id),
        attribute TEXT NOT NULL,
        value TEXT NOT NULL,
        probability REAL NOT NULL CHECK (typeof(probability) = 'real' AND probability >= 0 AND
            probability <= 1),
        seq INTEGER NOT NULL,
        PRIMARY KEY (user_id, attribute, value)) WITHOUT ROWID;
    PRAGMA user_version = 8;
    )sql"},

    // 9: an expert may keep a contradiction as its user's exception (issue 21): the resolution
    // column's closed set takes `exception`, which SQLite can only change by rebuilding the table.
    Step{R"sql(
    CREATE TABLE contradictions_9 (
        id INTEGER PRIMARY KEY,
        rule_file_id INTEGER NOT NULL REFERENCES rule_files(id),
        action TEXT NOT NULL,
        rule_value REAL NOT NULL,
        support INTEGER NOT NULL,
        feedback_reward_id INTEGER NOT NULL REFERENCES feedback_rewards(id),
        found_at TEXT NOT NULL,
        status TEXT NOT NULL DEFAULT 'open' CHECK (status IN ('open', 'resolved')),
        resolution TEXT CHECK (resolution IN
            ('keep-rule', 'keep-feedback', 'split', 'missing-attribute', 'skip', 'exception')),
        argument TEXT,
        reviewer TEXT,
        resolved_at TEXT,
        note TEXT,
        CHECK ((status = 'open') = (resolution IS NULL)),
        UNIQUE (rule_file_id, feedback_reward_id));
    INSERT INTO contradictions_9 SELECT id, rule_file_id, action, rule_value, support,
        feedback_reward_id, found_at, status, resolution, argument, reviewer, resolved_at, note
        FROM contradictions;
    DROP TABLE contradictions;
    ALTER TABLE contradictions_9 RENAME TO contradictions;
    CREATE INDEX contradictions_by_status ON contradictions (status, id);
    PRAGMA user_version = 9;
    )sql"},

    // 10: the feedback rewards a rule file's learner passed over because their profile values
    // were still unknown (issue 21), so that an incremental learn comes back to them once the
    // values are inferred. Kept as the rest of a rule file's state: `pending` rows are the state
    // being put in place (set_pending), the others the current one.
    Step{R"sql(
    CREATE TABLE passed_over (
        rule_file_id INTEGER NOT NULL REFERENCES rule_files(id),
        pending INTEGER NOT NULL CHECK (pending IN (0, 1)),
        feedback_reward_id INTEGER NOT NULL REFERENCES feedback_rewards(id),
        PRIMARY KEY (rule_file_id, pending, feedback_reward_id)) WITHOUT ROWID;
    PRAGMA user_version = 10;
    )sql"},
};

// The `k=v k=v` text schema 5 kept profiles, env attributes and situations in (names and
// values are identifiers: no space, no `=`).
std::vector<std::pair<std::string, std::string>> decode_pairs(const std::string& s) {
    std::vector<std::pair<std::string, std::string>> out;
    std::size_t at = 0;
    while (at < s.size()) {
        std::size_t end = s.find(' ', at);
        if (end == std::string::npos) end = s.size();
        const std::size_t eq = s.find('=', at);
        if (eq != std::string::npos && eq < end)
            out.emplace_back(s.substr(at, eq - at), s.substr(eq + 1, end - eq - 1));
        at = end + 1;
    }
    return out;
}

// A learned rule as schema 5 kept it, printed: `reward ACTION[ when TEST and TEST...] =>
// VALUE`, each test `a = v`, `a != v` or `a in {v, w}` (grammar::print_statement).
std::optional<LearnedRule> parse_printed_rule(const std::string& text) {
    constexpr std::string_view reward = "reward ", arrow = " => ", when = " when ";
    if (!text.starts_with(reward)) return std::nullopt;
    const std::size_t at = text.rfind(arrow);
    if (at == std::string::npos || at < reward.size()) return std::nullopt;
    LearnedRule rule;
    const std::string number = text.substr(at + arrow.size());
    const char* first = number.data() + (number.starts_with('+') ? 1 : 0);
    const auto [end, ec] = std::from_chars(first, number.data() + number.size(), rule.value);
    if (ec != std::errc() || end != number.data() + number.size()) return std::nullopt;
    std::string head = text.substr(reward.size(), at - reward.size());
    const std::size_t w = head.find(when);
    rule.action = head.substr(0, w);
    if (rule.action.empty()) return std::nullopt;
    if (w == std::string::npos) return rule;
    std::string rest = head.substr(w + when.size());
    while (!rest.empty()) {
        std::size_t next = rest.find(" and ");
        const std::string test = rest.substr(0, next);
        rest = next == std::string::npos ? "" : rest.substr(next + 5);
        AttributeTest t;
        if (const auto eq = test.find(" = "); eq != std::string::npos) {
            t = {test.substr(0, eq), {test.substr(eq + 3)}, {}};
        } else if (const auto ne = test.find(" != "); ne != std::string::npos) {
            t = {test.substr(0, ne), {}, {test.substr(ne + 4)}};
        } else if (const auto in = test.find(" in {");
                   in != std::string::npos && test.ends_with('}')) {
            t.attribute = test.substr(0, in);
            std::string values = test.substr(in + 5, test.size() - in - 6);
            for (std::size_t p = 0; p <= values.size();) {
                std::size_t comma = values.find(", ", p);
                if (comma == std::string::npos) comma = values.size();
                t.allowed.push_back(values.substr(p, comma - p));
                p = comma + 2;
            }
        } else {
            return std::nullopt;
        }
        if (t.attribute.empty()) return std::nullopt;
        for (const auto& v : t.allowed)
            if (v.empty()) return std::nullopt;
        rule.condition.push_back(std::move(t));
    }
    return rule;
}

void to_schema_6(Database& db) {
    auto pairs_into = [&](Sql select, Sql insert_sql, int keys) {
        auto rows = db.prepare(select);
        auto insert = db.prepare(insert_sql);
        while (rows.step()) {
            std::int64_t seq = 0;
            for (const auto& [attribute, value] : decode_pairs(rows.text(keys))) {
                if (keys == 1)
                    insert.bind_all(rows.integer(0), attribute, value, seq++).run();
                else
                    insert.bind_all(rows.integer(0), rows.integer(1), attribute, value, seq++)
                        .run();
            }
        }
    };
    pairs_into("SELECT id, attributes FROM profiles",
               "INSERT INTO profile_attributes (profile_id, attribute, value, seq) VALUES (?, ?, "
               "?, ?)",
               1);
    pairs_into("SELECT trace_id, seq, attrs FROM obsels WHERE attrs IS NOT NULL",
               "INSERT INTO obsel_attributes (trace_id, obsel_seq, attribute, value, seq) VALUES "
               "(?, ?, ?, ?, ?)",
               2);

    auto rules = db.prepare("SELECT id, action, rule FROM contradictions ORDER BY id");
    auto value = db.prepare("UPDATE contradictions_6 SET rule_value = ? WHERE id = ?");
    auto test = db.prepare("INSERT INTO rule_tests (contradiction_id, attribute, value, allowed, "
                           "seq) VALUES (?, ?, ?, ?, ?)");
    while (rules.step()) {
        const std::int64_t id = rules.integer(0);
        const auto rule = parse_printed_rule(rules.text(2));
        if (!rule || rule->action != rules.text(1))
            throw DatabaseError(0, db.path() + ": contradiction " + std::to_string(id) +
                                       " has the rule '" + rules.text(2) +
                                       "', which does not read as a learned reward rule of "
                                       "its action; the file was not upgraded");
        value.bind_all(rule->value, id).run();
        std::int64_t seq = 0;
        for (const auto& t : rule->condition) {
            for (const auto& v : t.allowed)
                test.bind_all(id, t.attribute, v, std::int64_t{1}, seq++).run();
            for (const auto& v : t.excluded)
                test.bind_all(id, t.attribute, v, std::int64_t{0}, seq++).run();
        }
    }

    // Absolute keys become relative where rule_file_key says so (a file moved before the
    // upgrade keeps its absolute key: it is on no path relative to this folder any more).
    const auto folder = folder_of(db);
    auto files = db.prepare("SELECT id, path FROM rule_files");
    auto rekey = db.prepare("UPDATE rule_files SET path = ? WHERE id = ?");
    while (files.step()) {
        const std::string path = files.text(1);
        if (!std::filesystem::path(path).is_absolute()) continue;
        const std::string key = rule_file_key(folder, path);
        if (key != path) rekey.bind_all(key, files.integer(0)).run();
    }
}

} // namespace

std::filesystem::path folder_of(const Database& db) {
    if (db.path() == ":memory:") return {};
    return std::filesystem::weakly_canonical(std::filesystem::absolute(db.path())).parent_path();
}

int current_schema_version() {
    return static_cast<int>(migrations.size());
}

int schema_version(Database& db) {
    auto s = db.prepare("PRAGMA user_version");
    s.step();
    return static_cast<int>(s.integer(0));
}

namespace {

void refuse_newer(Database& db, int version) {
    if (version > current_schema_version())
        throw DatabaseError(0, db.path() + ": knowledge base has schema version " +
                                   std::to_string(version) + "; this rapport knows up to " +
                                   std::to_string(current_schema_version()));
}

} // namespace

void migrate(Database& db, int target, const UpgradeNotice& notice) {
    if (target < 0) target = current_schema_version();
    // A first look without a lock: an up-to-date file (the usual case) needs no write.
    int version = schema_version(db);
    refuse_newer(db, version);
    if (version >= target) return;
    if (db.read_only() && version == 0)
        throw DatabaseError(0, db.path() + ": not a Rapport knowledge base (an empty file, or "
                                           "an SQLite database of something else)");
    if (db.read_only())
        throw DatabaseError(
            0, db.path() + ": knowledge base has schema version " + std::to_string(version) +
                   " and must be upgraded: run a writing command (such as ingest) on it first");
    // Tables are rebuilt with foreign keys off (SQLite's procedure for schema changes: dropping
    // a table others refer to would otherwise fail), then checked before the commit. The pragma
    // is a no-op inside a transaction, so it is set before and restored after.
    db.exec("PRAGMA foreign_keys = OFF");
    struct ForeignKeysBack {
        Database& db;
        ~ForeignKeysBack() {
            try {
                db.exec("PRAGMA foreign_keys = ON");
            } catch (const DatabaseError&) {
                // Only fails when the connection itself is broken; the next query says so.
            }
        }
    } back{db};
    // Every step in one write transaction, taken before the version is read again: a second
    // process creating or upgrading the same file waits here (the busy timeout), then finds
    // the work done, instead of both reading version 0 and both creating the tables.
    Transaction t(db);
    version = schema_version(db);
    refuse_newer(db, version);
    if (version >= target) return;                      // another process did it meanwhile
    if (version > 0 && notice) notice(version, target); // a new file has nothing to upgrade
    while (version < target) {
        const Step& step = migrations[static_cast<std::size_t>(version)];
        db.exec(step.sql);
        if (step.convert) {
            step.convert(db);
            db.exec(step.finish);
        }
        version = schema_version(db);
    }
    auto broken = db.prepare("PRAGMA foreign_key_check");
    if (broken.step())
        throw DatabaseError(0, db.path() + ": the upgrade to schema " + std::to_string(target) +
                                   " found rows of table " + broken.text(0) +
                                   " that refer to missing ones (a damaged file); it was not "
                                   "upgraded");
    t.commit();
}

} // namespace rapport::kb

#include "kb/knowledge_base.hpp"

#include "kb/schema.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdlib>
#include <ctime>

namespace rapport::kb {

namespace {

// Now, or SOURCE_DATE_EPOCH when set (the reproducible-builds convention), so that transcripts
// of recorded decisions can be compared byte for byte.
std::string now_iso8601() {
    std::time_t t = std::time(nullptr);
    if (const char* fixed = std::getenv("SOURCE_DATE_EPOCH"))
        t = static_cast<std::time_t>(std::atoll(fixed));
    std::tm tm{};
    gmtime_r(&t, &tm);
    char buffer[32];
    std::strftime(buffer, sizeof buffer, "%Y-%m-%dT%H:%M:%SZ", &tm);
    return buffer;
}

std::optional<std::string> optional_text(const std::string& s) {
    return s.empty() ? std::nullopt : std::optional<std::string>(s);
}

// The id of the row that `find` finds, or else of the row that `insert` adds, both bound to
// the same key. Not an upsert: that rewrites the existing row (a B-tree delete and insert)
// every time, though most traces come from users and profiles already known.
template <typename... Key>
std::int64_t find_or_insert(Database& db, Statement& find, Statement& insert, const Key&... key) {
    find.bind_all(key...);
    const bool found = find.step();
    const std::int64_t id = found ? find.integer(0) : 0;
    find.reset();
    if (found) return id;
    insert.bind_all(key...).run();
    return db.last_insert_id();
}

} // namespace

namespace fs = std::filesystem;

const char* status_name(Status status) {
    return status == Status::open ? "open" : "resolved";
}

namespace {
constexpr std::array<std::pair<Resolution, const char*>, 6> resolution_names = {{
    {Resolution::keep_rule, "keep-rule"},
    {Resolution::keep_feedback, "keep-feedback"},
    {Resolution::split, "split"},
    {Resolution::missing_attribute, "missing-attribute"},
    {Resolution::skip, "skip"},
    {Resolution::exception, "exception"},
}};

Status status_of(Database& db, const std::string& text) {
    if (text == "open") return Status::open;
    if (text == "resolved") return Status::resolved;
    // The CHECK constraint keeps anything else out; a file written without it is damaged.
    throw DatabaseError(0, db.path() + ": contradiction status '" + text +
                               "' is not open or resolved");
}
} // namespace

const char* resolution_name(Resolution resolution) {
    for (const auto& [r, name] : resolution_names)
        if (r == resolution) return name;
    return "";
}

std::optional<Resolution> resolution_named(std::string_view name) {
    for (const auto& [r, n] : resolution_names)
        if (name == n) return r;
    return std::nullopt;
}

std::vector<AttributeTest> tests_of(const Condition& condition, const Schema& schema) {
    std::vector<AttributeTest> out;
    for (std::size_t i = 0; i < schema.size(); ++i) {
        if (condition.is_any(schema, i)) continue;
        const Attribute& a = schema.attribute(i);
        AttributeTest test{a.name, {}, {}};
        for (std::size_t v = 0; v < a.values.size(); ++v)
            (condition.allows(i, v) ? test.allowed : test.excluded).push_back(a.values[v]);
        out.push_back(std::move(test));
    }
    return out;
}

std::optional<Condition> condition_of(const std::vector<AttributeTest>& tests,
                                      const Schema& schema) {
    Condition c = Condition::any(schema);
    for (const auto& test : tests) {
        const auto i = schema.find(test.attribute);
        if (!i) return std::nullopt;
        const Attribute& a = schema.attribute(*i);
        auto mask_of = [&](const std::vector<std::string>& values) -> std::optional<ValueMask> {
            ValueMask m = 0;
            for (const auto& v : values) {
                const auto k = a.value_index(v);
                if (!k) return std::nullopt;
                m |= ValueMask{1} << *k;
            }
            return m;
        };
        const auto allowed = mask_of(test.allowed);
        const auto excluded = mask_of(test.excluded);
        if (!allowed || !excluded) return std::nullopt;
        c.set_mask(*i, test.allowed.empty() ? full_mask(a.values.size()) & ~*excluded : *allowed);
    }
    return c;
}

std::string rule_file_key(const fs::path& kb_folder, const fs::path& rule_file) {
    const fs::path file = fs::weakly_canonical(fs::absolute(rule_file));
    if (kb_folder.empty()) return file.string();
    const fs::path relative = file.lexically_relative(kb_folder);
    // Under the folder (`rules/x.rules`) or beside it (`../rules/x.rules`): at most one `..`,
    // and only first. Anything further up is another tree, where the absolute path is safer.
    if (relative.empty()) return file.string();
    int up = 0;
    for (const auto& part : relative)
        if (part == "..") ++up;
    if (up > 1 || (up == 1 && *relative.begin() != "..")) return file.string();
    // The parent of `/` is `/`: a knowledge base at the root keys `..` paths absolutely.
    if (up == 1 && kb_folder.parent_path() == kb_folder) return file.string();
    return relative.string();
}

KnowledgeBase::KnowledgeBase(const std::string& path, OpenMode mode, const Notices& notices)
    : db_(path, mode, notices.wait) {
    folder_ = folder_of(db_);
    migrate(db_, -1, notices.upgrade);
}

void KnowledgeBase::set_durability(Durability durability) {
    if (db_.read_only() || folder_.empty()) return;
    if (durability == Durability::full)
        db_.exec("PRAGMA synchronous = FULL");
    else
        db_.exec("PRAGMA synchronous = NORMAL");
}

std::string KnowledgeBase::rule_file_key(const std::string& path) const {
    return kb::rule_file_key(folder_, path);
}

std::string KnowledgeBase::rule_file_path(const std::string& key) const {
    const fs::path p(key);
    return p.is_absolute() || folder_.empty() ? key : (folder_ / p).lexically_normal().string();
}

namespace {

using Pairs = std::vector<std::pair<std::string, std::string>>;

// (attribute, value) rows of one owner, in the order given (seq).
template <typename... Owner>
void insert_pairs(Statement& insert, const Pairs& pairs, const Owner&... owner) {
    std::int64_t seq = 0;
    for (const auto& [attribute, value] : pairs)
        insert.bind_all(owner..., attribute, value, seq++).run();
}

// The user's stored profile equal to `profile` (the same attributes in the same order, as a
// trace holds them), or 0. A user has few profiles: one query reads them all.
std::int64_t find_profile(Database& db, std::int64_t user_id, const Pairs& profile) {
    auto& s = db.cached("SELECT p.id, a.attribute, a.value FROM profiles p LEFT JOIN "
                        "profile_attributes a ON a.profile_id = p.id WHERE p.user_id = ? "
                        "ORDER BY p.id, a.seq");
    s.bind(1, user_id);
    std::int64_t found = 0, current = 0;
    Pairs pairs;
    auto check = [&] {
        if (current != 0 && !found && pairs == profile) found = current;
    };
    while (s.step()) {
        const std::int64_t id = s.integer(0);
        if (id != current) {
            check();
            current = id;
            pairs.clear();
        }
        if (!s.is_null(1)) pairs.emplace_back(s.text(1), s.text(2));
    }
    check();
    s.reset();
    return found;
}

// One obsel's row and its attributes' rows, by statements of the same parameters for the
// finished tables (obsels, obsel_attributes) and the open ones: (owner, seq, kind, at, subject,
// action, feedback, probability, answers) and (owner, obsel seq, attribute, value, seq).
void insert_obsel(Database& db, Statement& obsel, Statement& attributes, std::int64_t owner,
                  std::int64_t seq, const Obsel& o) {
    // SQLite stores a NaN bound as a REAL as NULL: it would read back as no probability.
    if (o.probability && std::isnan(*o.probability))
        throw DatabaseError(0, db.path() + ": obsel " + std::to_string(seq) +
                                   " has a probability that is not a number");
    const std::optional<std::int64_t> answers =
        o.answers ? std::optional<std::int64_t>(static_cast<std::int64_t>(*o.answers))
                  : std::nullopt;
    obsel.bind_all(owner, seq, obsel_kind_name(o.kind), optional_text(o.at),
                   optional_text(o.subject), optional_text(o.action), optional_text(o.feedback),
                   o.probability, answers);
    obsel.run();
    if (o.kind == ObselKind::env) insert_pairs(attributes, o.attrs, owner, seq);
}

// A macro, so that each query is one string literal (kb::Sql).
#define RAPPORT_OBSEL_VALUES "(?, ?, ?, ?, ?, ?, ?, ?, ?)"
#define RAPPORT_OBSEL_COLUMNS "seq, kind, at, subject, action, feedback, probability, answers"

} // namespace

AddOutcome KnowledgeBase::add_trace(const Trace& trace, const std::vector<FeedbackReward>& rewards,
                                    const Domain& domain) {
    // A trace met again is rebuilt from its rows and compared: one lookup by name either way.
    if (const auto stored = this->trace(trace.id))
        return *stored == trace ? AddOutcome::already_present : AddOutcome::conflict;
    const std::int64_t user_id =
        find_or_insert(db_, db_.cached("SELECT id FROM users WHERE name = ?"),
                       db_.cached("INSERT INTO users (name) VALUES (?)"), trace.user);
    std::int64_t profile_id = find_profile(db_, user_id, trace.profile);
    if (profile_id == 0) {
        db_.cached("INSERT INTO profiles (user_id) VALUES (?)").bind_all(user_id).run();
        profile_id = db_.last_insert_id();
        insert_pairs(db_.cached("INSERT INTO profile_attributes (profile_id, attribute, value, "
                                "seq) VALUES (?, ?, ?, ?)"),
                     trace.profile, profile_id);
    }
    db_.cached("INSERT INTO traces (name, user_id, profile_id, activity) VALUES (?, ?, ?, ?)")
        .bind_all(trace.id, user_id, profile_id, trace.activity)
        .run();
    const std::int64_t trace_id = db_.last_insert_id();
    auto& obsel = db_.cached("INSERT INTO obsels (trace_id, " RAPPORT_OBSEL_COLUMNS ")"
                             " VALUES " RAPPORT_OBSEL_VALUES);
    auto& attribute = db_.cached("INSERT INTO obsel_attributes (trace_id, obsel_seq, attribute, "
                                 "value, seq) VALUES (?, ?, ?, ?, ?)");
    for (std::size_t k = 0; k < trace.obsels.size(); ++k)
        insert_obsel(db_, obsel, attribute, trace_id, static_cast<std::int64_t>(k),
                     trace.obsels[k]);
    auto& reward = db_.cached(
        "INSERT INTO feedback_rewards (trace_id, obsel_seq, action_seq, activity, action, "
        "feedback, value) VALUES (?, ?, ?, ?, ?, ?, ?)");
    // Each feedback reward with the obsel it came from and the robot obsel it counts for
    // (extract_feedback_rewards says which; a silence reward is named `silence`); its situation
    // is read back from the trace's rows, at that robot obsel.
    for (const auto& r : rewards) {
        const Activity& activity = domain.activities[r.activity];
        reward.bind_all(trace_id, static_cast<std::int64_t>(r.obsel),
                        static_cast<std::int64_t>(r.action_obsel()), activity.name,
                        activity.actions[r.action].name, std::string(feedback_name(r, domain)),
                        r.value);
        reward.run();
    }
    return AddOutcome::added;
}

namespace {
Pairs profile_of(Database& db, std::int64_t profile_id) {
    auto& s = db.cached(
        "SELECT attribute, value FROM profile_attributes WHERE profile_id = ? ORDER BY seq");
    s.bind(1, profile_id);
    Pairs out;
    while (s.step())
        out.emplace_back(s.text(0), s.text(1));
    s.reset();
    return out;
}

// The obsels of one trace, finished or open, into `t`: `obsels` selects (kind, at, subject,
// action, feedback, probability, answers) by owner in seq order, `attrs` (obsel seq,
// attribute, value) by owner in obsel and attribute order.
void read_obsels(Statement& obsels, Statement& attrs, std::int64_t owner, Trace& t) {
    obsels.bind(1, owner);
    while (obsels.step()) {
        Obsel o;
        // The CHECK constraint admits the kinds only.
        o.kind = obsel_kind_named(obsels.text(0)).value_or(ObselKind::user);
        o.at = obsels.text(1);
        o.subject = obsels.text(2);
        o.action = obsels.text(3);
        o.feedback = obsels.text(4);
        if (!obsels.is_null(5)) o.probability = obsels.real(5);
        if (!obsels.is_null(6)) o.answers = static_cast<std::size_t>(obsels.integer(6));
        t.obsels.push_back(std::move(o));
    }
    obsels.reset();
    // The attributes of every obsel of the trace, in one query; seq numbers the obsels 0, 1...
    attrs.bind(1, owner);
    while (attrs.step()) {
        const auto k = static_cast<std::size_t>(attrs.integer(0));
        if (k < t.obsels.size()) t.obsels[k].attrs.emplace_back(attrs.text(1), attrs.text(2));
    }
    attrs.reset();
}

Trace trace_from_rows(Database& db, std::int64_t id, const std::string& name,
                      const std::string& user, const std::string& activity,
                      std::int64_t profile_id) {
    Trace t;
    t.id = name;
    t.user = user;
    t.activity = activity;
    t.profile = profile_of(db, profile_id);
    // Cached: ingest rebuilds every trace it meets again, to compare it with the new one.
    read_obsels(db.cached("SELECT kind, at, subject, action, feedback, probability, answers FROM "
                          "obsels WHERE trace_id = ? ORDER BY seq"),
                db.cached("SELECT obsel_seq, attribute, value FROM obsel_attributes WHERE "
                          "trace_id = ? ORDER BY obsel_seq, seq"),
                id, t);
    return t;
}

// A macro, so that each query is one string literal (kb::Sql).
#define RAPPORT_TRACE_COLUMNS                                                                      \
    "SELECT t.id, t.name, u.name, t.activity, t.profile_id FROM "                                  \
    "traces t JOIN users u ON u.id = t.user_id "
} // namespace

OpenOutcome KnowledgeBase::open_trace(const Trace& trace) {
    Transaction transaction(db_);
    auto& finished = db_.cached("SELECT 1 FROM traces WHERE name = ?");
    finished.bind(1, trace.id);
    const bool taken = finished.step();
    finished.reset();
    if (taken) return OpenOutcome::conflict;
    auto& insert = db_.cached("INSERT INTO open_traces (name, user, activity) VALUES (?, ?, ?) "
                              "ON CONFLICT (name) DO NOTHING RETURNING id");
    insert.bind_all(trace.id, trace.user, trace.activity);
    const bool opened = insert.step();
    const std::int64_t id = opened ? insert.integer(0) : 0;
    insert.reset();
    if (!opened) return OpenOutcome::conflict;
    insert_pairs(db_.cached("INSERT INTO open_profile_attributes (open_trace_id, attribute, "
                            "value, seq) VALUES (?, ?, ?, ?)"),
                 trace.profile, id);
    auto& obsel = db_.cached("INSERT INTO open_obsels (open_trace_id, " RAPPORT_OBSEL_COLUMNS ")"
                             " VALUES " RAPPORT_OBSEL_VALUES);
    auto& attribute = db_.cached("INSERT INTO open_obsel_attributes (open_trace_id, obsel_seq, "
                                 "attribute, value, seq) VALUES (?, ?, ?, ?, ?)");
    for (std::size_t k = 0; k < trace.obsels.size(); ++k)
        insert_obsel(db_, obsel, attribute, id, static_cast<std::int64_t>(k), trace.obsels[k]);
    transaction.commit();
    return OpenOutcome::opened;
}

std::optional<std::size_t> KnowledgeBase::append_open_obsel(const std::string& id, const Obsel& o) {
    Transaction transaction(db_);
    // The open trace and its next seq, in one lookup (the primary key's last entry).
    auto& find = db_.cached("SELECT t.id, coalesce((SELECT max(seq) + 1 FROM open_obsels WHERE "
                            "open_trace_id = t.id), 0) FROM open_traces t WHERE t.name = ?");
    find.bind(1, id);
    const bool open = find.step();
    const std::int64_t owner = open ? find.integer(0) : 0, seq = open ? find.integer(1) : 0;
    find.reset();
    if (!open) return std::nullopt;
    insert_obsel(db_,
                 db_.cached("INSERT INTO open_obsels (open_trace_id, " RAPPORT_OBSEL_COLUMNS ")"
                            " VALUES " RAPPORT_OBSEL_VALUES),
                 db_.cached("INSERT INTO open_obsel_attributes (open_trace_id, obsel_seq, "
                            "attribute, value, seq) VALUES (?, ?, ?, ?, ?)"),
                 owner, seq, o);
    transaction.commit();
    return static_cast<std::size_t>(seq);
}

std::vector<Trace> KnowledgeBase::open_traces() {
    auto traces = db_.prepare("SELECT id, name, user, activity FROM open_traces ORDER BY id");
    auto profile = db_.prepare("SELECT attribute, value FROM open_profile_attributes WHERE "
                               "open_trace_id = ? ORDER BY seq");
    auto obsels = db_.prepare("SELECT kind, at, subject, action, feedback, probability, answers "
                              "FROM open_obsels WHERE open_trace_id = ? ORDER BY seq");
    auto attrs = db_.prepare("SELECT obsel_seq, attribute, value FROM open_obsel_attributes "
                             "WHERE open_trace_id = ? ORDER BY obsel_seq, seq");
    std::vector<Trace> out;
    while (traces.step()) {
        Trace t;
        const std::int64_t id = traces.integer(0);
        t.id = traces.text(1);
        t.user = traces.text(2);
        t.activity = traces.text(3);
        profile.bind(1, id);
        while (profile.step())
            t.profile.emplace_back(profile.text(0), profile.text(1));
        profile.reset();
        read_obsels(obsels, attrs, id, t);
        out.push_back(std::move(t));
    }
    return out;
}

bool KnowledgeBase::remove_open_trace(const std::string& id) {
    auto& find = db_.cached("SELECT id FROM open_traces WHERE name = ?");
    find.bind(1, id);
    const bool open = find.step();
    const std::int64_t owner = open ? find.integer(0) : 0;
    find.reset();
    if (!open) return false;
    // Children first: the foreign keys are checked at each statement.
    db_.cached("DELETE FROM open_obsel_attributes WHERE open_trace_id = ?").bind(1, owner).run();
    db_.cached("DELETE FROM open_obsels WHERE open_trace_id = ?").bind(1, owner).run();
    db_.cached("DELETE FROM open_profile_attributes WHERE open_trace_id = ?").bind(1, owner).run();
    db_.cached("DELETE FROM open_traces WHERE id = ?").bind(1, owner).run();
    return true;
}

AddOutcome KnowledgeBase::close_open_trace(const Trace& finished,
                                           const std::vector<FeedbackReward>& rewards,
                                           const Domain& domain) {
    Transaction transaction(db_);
    const AddOutcome outcome = add_trace(finished, rewards, domain);
    if (outcome == AddOutcome::conflict) return outcome; // rolled back: the open trace stays
    remove_open_trace(finished.id);
    transaction.commit();
    return outcome;
}

bool KnowledgeBase::discard_open_trace(const std::string& id) {
    Transaction transaction(db_);
    const bool removed = remove_open_trace(id);
    transaction.commit();
    return removed;
}

void KnowledgeBase::for_each_trace(const std::function<void(const Trace&)>& visit) {
    auto s = db_.prepare(RAPPORT_TRACE_COLUMNS "ORDER BY t.id");
    while (s.step())
        visit(trace_from_rows(db_, s.integer(0), s.text(1), s.text(2), s.text(3), s.integer(4)));
}

void KnowledgeBase::for_each_trace_of(const std::string& user,
                                      const std::function<void(const Trace&)>& visit) {
    auto s = db_.prepare(RAPPORT_TRACE_COLUMNS "WHERE u.name = ? ORDER BY t.id");
    s.bind(1, user);
    while (s.step())
        visit(trace_from_rows(db_, s.integer(0), s.text(1), s.text(2), s.text(3), s.integer(4)));
}

std::optional<Trace> KnowledgeBase::trace(const std::string& id) {
    auto& s = db_.cached(RAPPORT_TRACE_COLUMNS "WHERE t.name = ?");
    s.bind(1, id);
    if (!s.step()) {
        s.reset();
        return std::nullopt;
    }
    const std::int64_t trace_id = s.integer(0);
    const std::string name = s.text(1), user = s.text(2), activity = s.text(3);
    const std::int64_t profile_id = s.integer(4);
    s.reset();
    return trace_from_rows(db_, trace_id, name, user, activity, profile_id);
}

namespace {
// The env obsels' attributes of a trace, in obsel order.
struct EnvRow {
    std::int64_t obsel_seq;
    std::string attribute, value;
};
std::vector<EnvRow> env_rows(Database& db, std::int64_t trace_id) {
    auto& s = db.cached("SELECT obsel_seq, attribute, value FROM obsel_attributes WHERE "
                        "trace_id = ? ORDER BY obsel_seq, seq");
    s.bind(1, trace_id);
    std::vector<EnvRow> out;
    while (s.step())
        out.push_back({s.integer(0), s.text(1), s.text(2)});
    s.reset();
    return out;
}

// The context of a feedback reward whose action is obsel `obsel_seq`, as
// extract_feedback_rewards takes it: each attribute's last value set by an env obsel before
// it, in the order they were first set; the profile's attributes are not context.
Pairs context_at(const std::vector<EnvRow>& env, std::int64_t obsel_seq, const Pairs& profile) {
    Pairs context;
    for (const auto& e : env) {
        if (e.obsel_seq >= obsel_seq) break;
        if (std::any_of(profile.begin(), profile.end(),
                        [&](const auto& p) { return p.first == e.attribute; }))
            continue;
        const auto it = std::find_if(context.begin(), context.end(),
                                     [&](const auto& c) { return c.first == e.attribute; });
        if (it == context.end())
            context.emplace_back(e.attribute, e.value);
        else
            it->second = e.value;
    }
    return context;
}
} // namespace

void KnowledgeBase::for_each_feedback_reward(
    const Domain& domain, std::size_t activity, std::int64_t after, std::int64_t through,
    const std::function<void(const FeedbackReward&)>& visit,
    const std::function<void(std::int64_t)>& passed) {
    const Schema schema(domain, activity);
    const Activity& act = schema.activity();
    auto s = db_.prepare(
        "SELECT r.id, t.name, r.action, r.feedback, r.value, r.trace_id, r.obsel_seq, "
        "t.profile_id, r.action_seq, t.user_id, u.name FROM feedback_rewards r JOIN traces t "
        "ON t.id = r.trace_id JOIN users u ON u.id = t.user_id WHERE r.activity = ? AND "
        "r.id > ? AND r.id <= ? ORDER BY r.id");
    s.bind_all(act.name, after, through);
    auto unknown = [&](const std::string& what, std::int64_t id) {
        throw DatabaseError(0, db_.path() + ": feedback reward " + std::to_string(id) + " names " +
                                   what +
                                   ", which the domain does not declare (was the domain changed?)");
    };
    FeedbackReward r;
    r.activity = activity;
    // A trace's rewards come one after the other, mostly in the order of their actions: its
    // rows are read once, and the situation is carried from one reward to the next (read again
    // from the start when a reward's action comes before the last one's).
    std::int64_t trace_id = 0, applied_through = 0;
    std::vector<EnvRow> env;
    std::size_t next_env = 0;
    std::vector<bool> seen;
    auto set = [&](const std::string& name, const std::string& value, bool profile) {
        const auto i = schema.find(name);
        if (!i) unknown("attribute '" + name + "'", r.id);
        if (!profile && schema.is_profile(*i)) return; // as extract_feedback_rewards
        const auto v = schema.attribute(*i).value_index(value);
        if (!v) unknown("value '" + value + "' of attribute '" + name + "'", r.id);
        r.situation[*i] = static_cast<std::uint8_t>(*v);
        seen[*i] = true;
    };
    while (s.step()) {
        r.id = s.integer(0);
        const std::int64_t this_trace = s.integer(5), obsel_seq = s.integer(6),
                           action_seq = s.integer(8);
        const std::string feedback = s.text(3);
        const bool silence = feedback == "silence"; // reserved: no feedback value is so named
        // Its situation is the context at its action: the robot obsel before its answer, or for
        // a silence reward its own.
        if (silence ? action_seq != obsel_seq : action_seq < 0 || action_seq >= obsel_seq)
            throw DatabaseError(0, db_.path() + ": feedback reward " + std::to_string(r.id) +
                                       " counts for obsel " + std::to_string(action_seq) +
                                       ", which cannot be its action (a damaged file)");
        if (this_trace != trace_id || action_seq < applied_through) {
            trace_id = this_trace;
            r.trace = s.text(1);
            r.user = s.text(10);
            r.situation.assign(schema.size(), 0);
            seen.assign(schema.size(), false);
            for (const auto& [name, value] : profile_of(db_, s.integer(7)))
                set(name, value, true);
            // What the trace left unknown, as inferred, where it counts as known.
            auto& inferred = db_.cached("SELECT attribute, value FROM inferred_values WHERE "
                                        "user_id = ? AND probability >= ?");
            inferred.bind_all(s.integer(9), known_probability);
            while (inferred.step()) {
                const auto i = schema.find(inferred.text(0));
                if (i && schema.is_profile(*i) && !seen[*i])
                    set(inferred.text(0), inferred.text(1), true);
            }
            inferred.reset();
            env = env_rows(db_, trace_id);
            next_env = 0;
        }
        for (; next_env < env.size() && env[next_env].obsel_seq < action_seq; ++next_env)
            set(env[next_env].attribute, env[next_env].value, false);
        applied_through = action_seq;
        r.obsel = static_cast<std::size_t>(obsel_seq);
        r.obsels_between = silence ? 0 : static_cast<std::size_t>(obsel_seq - 1 - action_seq);
        const std::string action = s.text(2);
        const auto a = act.action_index(action);
        if (!a) unknown("action '" + action + "'", r.id);
        r.action = *a;
        if (silence) {
            // Learning from it needs the domain to still give silence a value.
            if (!domain.silence) unknown("feedback 'silence' (a silence value)", r.id);
            r.feedback = FeedbackReward::silence;
        } else {
            const auto f = domain.feedback_index(feedback);
            if (!f) unknown("feedback '" + feedback + "'", r.id);
            r.feedback = *f;
        }
        // The value it was stored with, as for any feedback value.
        r.value = s.real(4);
        bool whole = true;
        for (std::size_t i = 0; i < schema.size(); ++i)
            if (!seen[i] && schema.is_profile(i))
                whole = false; // a value the trace left unknown, not inferred enough
            else if (!seen[i])
                unknown("no value for attribute '" + schema.attribute(i).name + "'", r.id);
        if (whole)
            visit(r);
        else if (passed)
            passed(r.id);
    }
}

std::int64_t KnowledgeBase::last_feedback_reward_id() {
    auto s = db_.prepare("SELECT coalesce(max(id), 0) FROM feedback_rewards");
    s.step();
    return s.integer(0);
}

std::optional<RuleFileState> KnowledgeBase::rule_file(const std::string& path) {
    // By its key, or else by its absolute path: a file recorded while it was on another tree
    // than the knowledge base, which a move of the knowledge base alone brought into its tree
    // (register_rule_file then re-keys it).
    auto s = db_.prepare(
        "SELECT id, algorithm, consumed_through, coalesce(content_hash, ''), "
        "coalesce(pending_hash, ''), coalesce(pending_through, 0) FROM rule_files WHERE path = ? "
        "OR path = ? ORDER BY path = ? DESC LIMIT 1");
    const std::string key = rule_file_key(path);
    const std::string absolute = fs::weakly_canonical(fs::absolute(path)).string();
    s.bind_all(key, absolute, key);
    if (!s.step()) return std::nullopt;
    return RuleFileState{s.integer(0), s.text(1), s.integer(2), s.text(3), s.text(4), s.integer(5)};
}

RuleFileState KnowledgeBase::register_rule_file(const std::string& path,
                                                const std::string& activity,
                                                const std::string& algorithm) {
    // A known file keeps its algorithm until a new state is made current (make_pending_current).
    const std::string key = rule_file_key(path);
    if (const auto known = rule_file(path)) {
        db_.prepare("UPDATE rule_files SET path = ? WHERE id = ? AND path != ?")
            .bind_all(key, known->id, key)
            .run();
        return *known;
    }
    db_.prepare("INSERT INTO rule_files (path, activity, algorithm) VALUES (?, ?, ?)")
        .bind_all(key, activity, algorithm)
        .run();
    return *rule_file(path);
}

void KnowledgeBase::set_pending(std::int64_t rule_file_id, const std::string& hash,
                                std::int64_t through, const std::string& algorithm,
                                const std::string& resolutions,
                                const std::vector<std::int64_t>& passed_over) {
    db_.prepare(
           "UPDATE rule_files SET pending_hash = ?, pending_through = ?, pending_algorithm = ?, "
           "pending_resolutions = ? WHERE id = ?")
        .bind_all(hash, through, algorithm, resolutions, rule_file_id)
        .run();
    db_.prepare("DELETE FROM passed_over WHERE rule_file_id = ? AND pending = 1")
        .bind(1, rule_file_id)
        .run();
    auto insert = db_.prepare(
        "INSERT INTO passed_over (rule_file_id, pending, feedback_reward_id) VALUES (?, 1, ?)");
    for (const std::int64_t id : passed_over)
        insert.bind_all(rule_file_id, id).run();
}

std::vector<std::int64_t> KnowledgeBase::passed_over(std::int64_t rule_file_id) {
    auto s = db_.prepare("SELECT feedback_reward_id FROM passed_over WHERE rule_file_id = ? AND "
                         "pending = 0 ORDER BY feedback_reward_id");
    s.bind(1, rule_file_id);
    std::vector<std::int64_t> out;
    while (s.step())
        out.push_back(s.integer(0));
    return out;
}

void KnowledgeBase::make_pending_current(std::int64_t rule_file_id) {
    // The pending passed-over rewards replace the current ones, when a state is pending.
    db_.prepare("DELETE FROM passed_over WHERE rule_file_id = ?1 AND pending = 0 AND EXISTS "
                "(SELECT 1 FROM rule_files WHERE id = ?1 AND pending_hash IS NOT NULL)")
        .bind(1, rule_file_id)
        .run();
    db_.prepare("UPDATE passed_over SET pending = 0 WHERE rule_file_id = ?1 AND EXISTS "
                "(SELECT 1 FROM rule_files WHERE id = ?1 AND pending_hash IS NOT NULL)")
        .bind(1, rule_file_id)
        .run();
    db_.prepare(
           "UPDATE rule_files SET consumed_through = pending_through, content_hash = pending_hash, "
           "algorithm = pending_algorithm, resolutions_applied = pending_resolutions, pending_hash "
           "= NULL, "
           "pending_through = NULL, pending_algorithm = NULL, pending_resolutions = NULL "
           "WHERE id = ? AND pending_hash IS NOT NULL")
        .bind(1, rule_file_id)
        .run();
}

void KnowledgeBase::set_evidence(std::int64_t rule_file_id,
                                 const std::vector<EvidenceRecord>& evidence) {
    db_.prepare("DELETE FROM evidence WHERE rule_file_id = ?").bind(1, rule_file_id).run();
    auto insert =
        db_.prepare("INSERT INTO evidence (rule_file_id, action, rule, yes, no) VALUES (?, ?, ?, "
                    "?, ?)");
    for (const auto& e : evidence) {
        insert.bind_all(rule_file_id, e.action, e.rule, e.yes, e.no).run();
    }
}

std::vector<EvidenceRecord> KnowledgeBase::divided_evidence(const std::string& rule_file) {
    auto s = db_.prepare(
        "SELECT f.path, e.action, e.rule, e.yes, e.no FROM evidence e JOIN rule_files f ON "
        "f.id = e.rule_file_id WHERE e.yes > 0 AND e.no > 0 AND (? = '' OR f.path = ?) ORDER BY "
        "MIN(e.yes, e.no) * 1.0 / (e.yes + e.no) DESC, e.yes + e.no DESC, f.path, e.rule");
    const std::string key = rule_file.empty() ? "" : rule_file_key(rule_file);
    s.bind_all(key, key);
    std::vector<EvidenceRecord> out;
    while (s.step())
        out.push_back(
            {rule_file_path(s.text(0)), s.text(1), s.text(2), s.integer(3), s.integer(4)});
    return out;
}

void KnowledgeBase::resolve_pending(std::int64_t rule_file_id, const std::string& file_hash) {
    auto s = db_.prepare(
        "SELECT pending_hash FROM rule_files WHERE id = ? AND pending_hash IS NOT NULL");
    s.bind(1, rule_file_id);
    if (!s.step()) return;
    if (s.text(0) == file_hash) {
        make_pending_current(rule_file_id);
    } else {
        db_.prepare("UPDATE rule_files SET pending_hash = NULL, pending_through = NULL, "
                    "pending_algorithm = NULL, "
                    "pending_resolutions = NULL WHERE id = ?")
            .bind(1, rule_file_id)
            .run();
        db_.prepare("DELETE FROM passed_over WHERE rule_file_id = ? AND pending = 1")
            .bind(1, rule_file_id)
            .run();
    }
}

std::size_t KnowledgeBase::add_contradictions(std::int64_t rule_file_id,
                                              const std::vector<NewContradiction>& found) {
    auto s = db_.prepare(
        "INSERT INTO contradictions (rule_file_id, action, rule_value, support, "
        "feedback_reward_id, found_at) VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT (rule_file_id, "
        "feedback_reward_id) DO NOTHING RETURNING id");
    auto test = db_.prepare("INSERT INTO rule_tests (contradiction_id, attribute, value, allowed, "
                            "seq) VALUES (?, ?, ?, ?, ?)");
    const std::string now = now_iso8601();
    std::size_t added = 0;
    for (const auto& c : found) {
        s.bind_all(rule_file_id, c.rule.action, c.rule.value, c.support, c.feedback_reward_id, now);
        const bool is_new = s.step();
        const std::int64_t id = is_new ? s.integer(0) : 0;
        s.reset();
        if (!is_new) continue;
        ++added;
        std::int64_t seq = 0;
        for (const auto& t : c.rule.condition) {
            for (const auto& v : t.allowed)
                test.bind_all(id, t.attribute, v, std::int64_t{1}, seq++).run();
            for (const auto& v : t.excluded)
                test.bind_all(id, t.attribute, v, std::int64_t{0}, seq++).run();
        }
    }
    return added;
}

std::vector<UserRecord> KnowledgeBase::users() {
    std::vector<UserRecord> out;
    auto s = db_.prepare("SELECT u.id, u.name, count(t.id), max(t.id) FROM users u LEFT JOIN "
                         "traces t ON t.user_id = u.id GROUP BY u.id ORDER BY u.name");
    auto& latest = db_.cached("SELECT profile_id FROM traces WHERE id = ?");
    auto& inferred = db_.cached("SELECT attribute, value, probability FROM inferred_values "
                                "WHERE user_id = ? ORDER BY seq");
    while (s.step()) {
        UserRecord u;
        u.name = s.text(1);
        u.traces = s.integer(2);
        if (!s.is_null(3)) {
            latest.bind(1, s.integer(3));
            if (latest.step()) u.profile = profile_of(db_, latest.integer(0));
            latest.reset();
        }
        inferred.bind(1, s.integer(0));
        while (inferred.step())
            u.inferred.push_back({inferred.text(0), inferred.text(1), inferred.real(2)});
        inferred.reset();
        out.push_back(std::move(u));
    }
    return out;
}

void KnowledgeBase::set_inferred(const std::string& user,
                                 const std::vector<InferredValue>& inferred) {
    auto& find = db_.cached("SELECT id FROM users WHERE name = ?");
    find.bind(1, user);
    const bool found = find.step();
    const std::int64_t id = found ? find.integer(0) : 0;
    find.reset();
    if (!found) return;
    db_.cached("DELETE FROM inferred_values WHERE user_id = ?").bind_all(id).run();
    auto& insert = db_.cached("INSERT INTO inferred_values (user_id, attribute, value, "
                              "probability, seq) VALUES (?, ?, ?, ?, ?)");
    std::int64_t seq = 0;
    for (const auto& v : inferred)
        insert.bind_all(id, v.attribute, v.value, std::clamp(v.probability, 0.0, 1.0), seq++).run();
}

std::vector<InferredValue> KnowledgeBase::inferred(const std::string& user) {
    std::vector<InferredValue> out;
    auto& s = db_.cached("SELECT i.attribute, i.value, i.probability FROM inferred_values i JOIN "
                         "users u ON u.id = i.user_id WHERE u.name = ? ORDER BY i.seq");
    s.bind(1, user);
    while (s.step())
        out.push_back({s.text(0), s.text(1), s.real(2)});
    s.reset();
    return out;
}

Stats KnowledgeBase::stats() {
    Stats st;
    auto count = [&](Sql sql) {
        auto s = db_.prepare(sql);
        s.step();
        return s.integer(0);
    };
    st.users = count("SELECT count(*) FROM users");
    st.traces = count("SELECT count(*) FROM traces");
    st.open_traces = count("SELECT count(*) FROM open_traces");
    st.obsels = count("SELECT count(*) FROM obsels");
    st.feedback_rewards = count("SELECT count(*) FROM feedback_rewards");
    st.positive = count("SELECT count(*) FROM feedback_rewards WHERE value >= 0");
    st.negative = st.feedback_rewards - st.positive;
    st.open_contradictions = count("SELECT count(*) FROM contradictions WHERE status = 'open'");
    st.resolved_contradictions =
        count("SELECT count(*) FROM contradictions WHERE status = 'resolved'");
    auto per = db_.prepare(
        "SELECT activity, action, sum(value >= 0), sum(value < 0) FROM feedback_rewards "
        "GROUP BY activity, action ORDER BY activity, min(id)");
    while (per.step())
        st.per_action.push_back({per.text(0), per.text(1), per.integer(2), per.integer(3)});
    st.suggestions = suggestions();
    return st;
}

} // namespace rapport::kb

namespace rapport::kb {

namespace {
#define RAPPORT_CONTRADICTION_COLUMNS                                                              \
    "SELECT c.id, f.path, f.activity, c.action, c.rule_value, c.support, c.found_at, c.status, "   \
    "coalesce(c.resolution, ''), coalesce(c.argument, ''), coalesce(c.reviewer, ''), "             \
    "coalesce(c.resolved_at, ''), coalesce(c.note, ''), r.id, t.name, r.feedback, r.value, "       \
    "t.profile_id, r.trace_id, r.action_seq FROM contradictions c JOIN rule_files f ON "           \
    "f.id = c.rule_file_id "                                                                       \
    "JOIN feedback_rewards r ON r.id = c.feedback_reward_id JOIN traces t ON t.id = r.trace_id "
} // namespace

ContradictionRecord KnowledgeBase::record_of(Statement& s) {
    ContradictionRecord c;
    c.id = s.integer(0);
    c.rule_file = rule_file_path(s.text(1));
    c.activity = s.text(2);
    c.rule.action = s.text(3);
    c.rule.value = s.real(4);
    c.support = s.integer(5);
    c.found_at = s.text(6);
    c.status = status_of(db_, s.text(7));
    if (const std::string r = s.text(8); !r.empty()) {
        c.resolution = resolution_named(r);
        if (!c.resolution)
            throw DatabaseError(0, db_.path() + ": contradiction " + std::to_string(c.id) +
                                       " has resolution '" + r + "', which rapport does not know");
    }
    if ((c.status == Status::resolved) != c.resolution.has_value())
        throw DatabaseError(0, db_.path() + ": contradiction " + std::to_string(c.id) + " is " +
                                   status_name(c.status) + (c.resolution ? " with" : " without") +
                                   " a resolution (a damaged file)");
    c.argument = s.text(9);
    c.reviewer = s.text(10);
    c.resolved_at = s.text(11);
    c.note = s.text(12);
    c.feedback_reward_id = s.integer(13);
    c.trace = s.text(14);
    c.feedback = s.text(15);
    c.value = s.real(16);
    auto& tests = db_.cached("SELECT attribute, value, allowed FROM rule_tests WHERE "
                             "contradiction_id = ? ORDER BY seq");
    tests.bind(1, c.id);
    while (tests.step()) {
        const std::string attribute = tests.text(0);
        if (c.rule.condition.empty() || c.rule.condition.back().attribute != attribute)
            c.rule.condition.push_back({attribute, {}, {}});
        auto& test = c.rule.condition.back();
        (tests.integer(2) ? test.allowed : test.excluded).push_back(tests.text(1));
    }
    tests.reset();
    // The situation: the trace's profile, and the context its env obsels set before the
    // reward's action.
    c.profile = profile_of(db_, s.integer(17));
    c.context = context_at(env_rows(db_, s.integer(18)), s.integer(19), c.profile);
    return c;
}

std::vector<ContradictionRecord> KnowledgeBase::contradictions(const std::string& rule_file) {
    auto s = db_.prepare(RAPPORT_CONTRADICTION_COLUMNS "WHERE ? = '' OR f.path = ? ORDER BY c.id");
    const std::string key = rule_file.empty() ? "" : rule_file_key(rule_file);
    s.bind_all(key, key);
    std::vector<ContradictionRecord> out;
    while (s.step())
        out.push_back(record_of(s));
    return out;
}

std::optional<ContradictionRecord> KnowledgeBase::contradiction(std::int64_t id) {
    auto s = db_.prepare(RAPPORT_CONTRADICTION_COLUMNS "WHERE c.id = ?");
    s.bind(1, id);
    if (!s.step()) return std::nullopt;
    return record_of(s);
}

ResolveOutcome KnowledgeBase::resolve(std::int64_t id, Resolution resolution,
                                      const std::string& argument, const std::string& reviewer,
                                      const std::string& note) {
    auto s = db_.prepare("UPDATE contradictions SET status = 'resolved', resolution = ?, argument "
                         "= ?, reviewer = ?, "
                         "resolved_at = ?, note = ? WHERE id = ? AND status = 'open' RETURNING id");
    s.bind_all(std::string(resolution_name(resolution)), argument, reviewer, now_iso8601(), note,
               id);
    const bool changed = s.step();
    s.reset();
    if (changed) return ResolveOutcome::resolved;
    return contradiction(id) ? ResolveOutcome::already_resolved
                             : ResolveOutcome::no_such_contradiction;
}

bool KnowledgeBase::unresolve(std::int64_t id, const std::string& reviewer, const std::string& at) {
    auto s = db_.prepare(
        "UPDATE contradictions SET status = 'open', resolution = NULL, argument = NULL, "
        "reviewer = NULL, resolved_at = NULL, note = NULL WHERE id = ? AND status = 'resolved' "
        "AND reviewer = ? AND resolved_at = ? RETURNING id");
    s.bind_all(id, reviewer, at);
    const bool changed = s.step();
    s.reset();
    return changed;
}

std::vector<Verdict> KnowledgeBase::verdicts(std::int64_t rule_file_id) {
    auto s = db_.prepare(
        "SELECT feedback_reward_id, resolution, coalesce(argument, '') FROM contradictions WHERE "
        "rule_file_id = ? AND status = 'resolved' AND resolution IN ('keep-rule', 'keep-feedback', "
        "'split', 'exception') ORDER BY feedback_reward_id, id");
    s.bind(1, rule_file_id);
    std::vector<Verdict> out;
    while (s.step())
        out.push_back({s.integer(0), *resolution_named(s.text(1)), s.text(2)});
    return out;
}

std::string KnowledgeBase::resolutions_applied(std::int64_t rule_file_id) {
    auto s = db_.prepare("SELECT resolutions_applied FROM rule_files WHERE id = ?");
    s.bind(1, rule_file_id);
    return s.step() ? s.text(0) : std::string();
}

std::vector<std::string> KnowledgeBase::suggestions() {
    auto s = db_.prepare(
        "SELECT argument FROM contradictions WHERE status = 'resolved' AND resolution = "
        "'missing-attribute' ORDER BY resolved_at, id");
    std::vector<std::string> out;
    while (s.step())
        out.push_back(s.text(0));
    return out;
}

} // namespace rapport::kb

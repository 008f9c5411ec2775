// The robot's memory (paper §IV, docs/formats.md#knowledge-base): users and their profiles, traces
// and obsels, the feedback rewards taken from them, and what each rule file's learner made of them.
#pragma once

#include "kb/schema.hpp"
#include "kb/sqlite.hpp"
#include "rules/domain.hpp"
#include "rules/trace.hpp"

#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace rapport::kb {

enum class AddOutcome { added, already_present, conflict };
// Opening a trace to record: `conflict` when its id is already a finished or an open trace's.
enum class OpenOutcome { opened, conflict };

struct ActionCounts {
    std::string activity;
    std::string action;
    std::int64_t positive = 0;
    std::int64_t negative = 0;
};

struct Stats {
    std::int64_t users = 0;
    std::int64_t traces = 0;
    std::int64_t open_traces = 0; // being recorded (open_trace), not yet closed or discarded
    std::int64_t obsels = 0;
    std::int64_t feedback_rewards = 0;
    std::int64_t positive = 0;
    std::int64_t negative = 0;
    std::vector<ActionCounts> per_action;
    std::int64_t open_contradictions = 0;
    std::int64_t resolved_contradictions = 0;
    std::vector<std::string> suggestions; // attributes experts found missing
};

// One value of a profile attribute a user's traces left unknown, with the probability that
// profile completion (engine/profile_completion.hpp) gives it.
struct InferredValue {
    std::string attribute, value;
    double probability = 0;
    bool operator==(const InferredValue&) const = default;
};

// At least this probability and an inferred value counts as known (`kb users` shows it so, and
// a feedback reward's unknown value is read as it).
inline constexpr double known_probability = 0.95;

// A user as `kb users` lists them: the profile of their latest trace (the attributes it left
// unknown apart) and what was inferred of those.
struct UserRecord {
    std::string name;
    std::int64_t traces = 0;
    std::vector<std::pair<std::string, std::string>> profile; // known, in the trace's order
    std::vector<InferredValue> inferred; // by attribute, then the likeliest value first
};

// What a rule file's learner has done so far.
struct RuleFileState {
    std::int64_t id = 0;
    std::string algorithm;
    std::int64_t consumed_through = 0; // the last feedback reward id it consumed
    std::string content_hash;          // of the rule file this state belongs to
    std::string pending_hash;          // set while a new file is being put in place
    std::int64_t pending_through = 0;
};

// A contradiction's review state (the CHECK constraints of the contradictions table).
enum class Status { open, resolved };
// An expert's decision on a contradiction, as the console's commands and `review --resolve`
// name it (the closed set the resolution column accepts).
// `exception`: the contradicting answers are their user's own (learn/exceptions.hpp).
enum class Resolution { keep_rule, keep_feedback, split, missing_attribute, skip, exception };
const char* status_name(Status status);             // open, resolved
const char* resolution_name(Resolution resolution); // keep-rule, ..., missing-attribute, skip
std::optional<Resolution> resolution_named(std::string_view name);

// One attribute a learned rule tests: the values it allows and the others the attribute had
// (so that the rule prints as its rule file had it, `!=` included, without the domain). A rule
// recorded before schema 6 as `a != v` has no allowed values listed: every value but `excluded`.
struct AttributeTest {
    std::string attribute;
    std::vector<std::string> allowed, excluded; // in the domain's order
    bool operator==(const AttributeTest&) const = default;
};

// A learned reward rule as data: `reward action when condition => value`.
struct LearnedRule {
    std::string action;
    std::vector<AttributeTest> condition; // the attributes it tests, in the domain's order
    double value = 0;
    bool operator==(const LearnedRule&) const = default;
};

// The tests of a condition (the attributes it leaves open are left out), and back: nullopt
// when a name is not the schema's.
std::vector<AttributeTest> tests_of(const Condition& condition, const Schema& schema);
std::optional<Condition> condition_of(const std::vector<AttributeTest>& tests,
                                      const Schema& schema);

// A contradiction as the review console shows it.
struct ContradictionRecord {
    std::int64_t id = 0;
    std::string rule_file; // the rule file's path, absolute (see rule_file_key)
    std::string activity;
    LearnedRule rule;
    std::int64_t support = 0;
    std::string found_at;
    Status status = Status::open;
    std::optional<Resolution> resolution; // when resolved
    std::string argument, reviewer, resolved_at, note;
    // The contradicting feedback reward.
    std::int64_t feedback_reward_id = 0;
    std::string trace, feedback;
    double value = 0;
    std::vector<std::pair<std::string, std::string>> profile, context;
};

// The answers behind one learned reward rule.
struct EvidenceRecord {
    std::string rule_file, action, rule; // the rule as it reads in the rule file
    std::int64_t yes = 0, no = 0;
};

enum class ResolveOutcome { resolved, already_resolved, no_such_contradiction };

struct NewContradiction {
    LearnedRule rule;
    std::int64_t support = 0;
    std::int64_t feedback_reward_id = 0;
};

// A resolution that changes learning: keep-rule, keep-feedback, split (with its attribute) or
// exception.
struct Verdict {
    std::int64_t feedback_reward_id = 0;
    Resolution resolution = Resolution::keep_rule;
    std::string attribute; // of a split
};

// How a rule file is keyed in a knowledge base whose file is in `kb_folder` (absolute): by its
// path relative to that folder, lexically normal, when the file is in that folder's tree or in
// its parent's (`rules/learned.rules`, `../rules/x.rules`), so that moving or copying the
// folder that holds both keeps the key; else (another tree, or no folder) by its absolute path.
// Symbolic links are resolved first (weakly_canonical) in both paths.
std::string rule_file_key(const std::filesystem::path& kb_folder,
                          const std::filesystem::path& rule_file);

// What a commit survives once it returns. `full` (the default, PRAGMA synchronous = FULL): a
// power cut or system crash too. `process_crash` (synchronous = NORMAL, WAL mode): the death of
// the process (kill -9), not of the system; a commit then costs tens of microseconds instead of
// an fsync's milliseconds (docs/formats.md, Knowledge base, Connection).
enum class Durability { full, process_crash };

// What a program that writes a knowledge base may want to tell its user.
struct Notices {
    UpgradeNotice upgrade; // before an existing file is upgraded in place (it takes a while)
    WaitNotice wait;       // when a write has waited a second for another writer
};

class KnowledgeBase {
public:
    // Opens (read_only: an existing file, never written) or creates a knowledge base, and
    // brings its schema up to date. Throws DatabaseError (exit 3).
    KnowledgeBase(const std::string& path, OpenMode mode, const Notices& notices = {});

    Database& database() { return db_; }
    // For this connection's commits from now on; a read-only or in-memory one has none to make.
    void set_durability(Durability durability);

    // Adds a validated trace and its feedback rewards; the same trace again is a no-op, a
    // different one under the same id a conflict. Call inside a Transaction.
    AddOutcome add_trace(const Trace& trace, const std::vector<FeedbackReward>& rewards,
                         const Domain& domain);

    // Traces being recorded, for a service that acknowledges each obsel only once it is
    // committed: every call below is its own transaction, committed when it returns (so call
    // none of them inside a Transaction). The caller validates, as for add_trace. An open trace
    // is invisible to everything else here (export, learners, stats' trace counts) until it is
    // closed.
    //
    // Records the trace's id, user, activity, profile and obsels so far (possibly none).
    OpenOutcome open_trace(const Trace& trace);
    // Adds an obsel to an open trace; returns its index in the trace's obsels, or nullopt when
    // no open trace has that id.
    std::optional<std::size_t> append_open_obsel(const std::string& id, const Obsel& obsel);
    // Every open trace, in the order they were opened, with its obsels in order: what a
    // service restarted after a crash continues or closes.
    std::vector<Trace> open_traces();
    // In one transaction: stores `finished` exactly as add_trace does (so that `kb export` is
    // the same as after ingesting it) and removes the open trace of its id, if any. On a
    // conflict nothing changes (the open trace stays); already_present also removes it (a
    // close repeated after a crash that came before its answer).
    AddOutcome close_open_trace(const Trace& finished, const std::vector<FeedbackReward>& rewards,
                                const Domain& domain);
    // Removes an open trace; false when there was none of that id.
    bool discard_open_trace(const std::string& id);

    // Every trace, in the order they were added.
    void for_each_trace(const std::function<void(const Trace&)>& visit);
    // A user's traces, in the order they were added (none when the user is not known).
    void for_each_trace_of(const std::string& user, const std::function<void(const Trace&)>& visit);
    std::optional<Trace> trace(const std::string& id);

    // The feedback rewards of an activity with id in (after, through], in order, mapped onto
    // the domain. A stored name the domain does not know is a DatabaseError naming it. A profile
    // value the trace left unknown is the user's inferred value when its probability is at least
    // known_probability; a reward with a value still unknown is passed over (learners and the
    // review see whole situations only).
    // `passed`, when given, is called with the id of each reward passed over so.
    void for_each_feedback_reward(const Domain& domain, std::size_t activity, std::int64_t after,
                                  std::int64_t through,
                                  const std::function<void(const FeedbackReward&)>& visit,
                                  const std::function<void(std::int64_t)>& passed = {});
    std::int64_t last_feedback_reward_id();

    // The key of a rule file in this knowledge base (the free rule_file_key, from the folder
    // of this knowledge base's file), and back to an absolute path. Every method below that
    // takes a rule file's path keys it so.
    std::string rule_file_key(const std::string& path) const;
    std::string rule_file_path(const std::string& key) const;

    std::optional<RuleFileState> rule_file(const std::string& path);
    RuleFileState register_rule_file(const std::string& path, const std::string& activity,
                                     const std::string& algorithm);
    // Writing a rule file and its state without a transaction across both: first the new
    // state (hash, consumption, algorithm, resolutions applied) is recorded as pending, leaving
    // the current one as it is, then the file is replaced, then the state is made current.
    // `passed_over`: the feedback reward ids up to `through` the learner has not learned from
    // for profile values still unknown (passed_over reads the current state's).
    void set_pending(std::int64_t rule_file_id, const std::string& hash, std::int64_t through,
                     const std::string& algorithm, const std::string& resolutions,
                     const std::vector<std::int64_t>& passed_over = {});
    std::vector<std::int64_t> passed_over(std::int64_t rule_file_id);
    void make_pending_current(std::int64_t rule_file_id);
    // After a crash between the steps: the file that is there decides which state holds.
    void resolve_pending(std::int64_t rule_file_id, const std::string& file_hash);
    // Records the contradictions not recorded yet; returns how many were new.
    std::size_t add_contradictions(std::int64_t rule_file_id,
                                   const std::vector<NewContradiction>& found);

    // Replaces the evidence recorded for a rule file.
    void set_evidence(std::int64_t rule_file_id, const std::vector<EvidenceRecord>& evidence);
    // The rules with both yes and no answers, the most divided first (the smaller share
    // nearest a half, then the most answers); of one rule file when `rule_file` is not empty.
    std::vector<EvidenceRecord> divided_evidence(const std::string& rule_file = {});

    // The contradictions, oldest first; of one rule file when `rule_file` is not empty.
    std::vector<ContradictionRecord> contradictions(const std::string& rule_file = {});
    std::optional<ContradictionRecord> contradiction(std::int64_t id);
    // Records an expert's decision if the contradiction is still open (another console may
    // have resolved it meanwhile). One statement, so it is committed on its own.
    ResolveOutcome resolve(std::int64_t id, Resolution resolution, const std::string& argument,
                           const std::string& reviewer, const std::string& note);
    // Takes back a resolution, if it is still the one made by `reviewer` at `at`.
    bool unresolve(std::int64_t id, const std::string& reviewer, const std::string& at);
    // The resolutions that change learning, by feedback reward id, and (resolutions_applied)
    // the fingerprint of those a rule file's current state reflects.
    std::vector<Verdict> verdicts(std::int64_t rule_file_id);
    std::string resolutions_applied(std::int64_t rule_file_id);
    // What experts noted the domain lacks (missing-attribute resolutions).
    std::vector<std::string> suggestions();

    Stats stats();

    // Every user, by name.
    std::vector<UserRecord> users();
    // Replaces what was inferred of a user's unknown profile values (each attribute's values'
    // probabilities summing to 1); nothing when the user is not known. Call inside a Transaction.
    void set_inferred(const std::string& user, const std::vector<InferredValue>& inferred);
    // What was inferred of a user (empty when nothing was).
    std::vector<InferredValue> inferred(const std::string& user);

private:
    ContradictionRecord record_of(Statement& row);
    bool remove_open_trace(const std::string& id);
    Database db_;
    std::filesystem::path folder_; // of the file, absolute; empty for a database in memory
};

} // namespace rapport::kb

// `rapport learn`: feeds a rule file's learner the feedback rewards it has not consumed yet,
// rewrites the rule file and records what it consumed and the contradictions it found.
#include "apps/cli.hpp"

#include "grammar/file_io.hpp"
#include "grammar/printer.hpp"
#include "grammar/reader.hpp"
#include "kb/knowledge_base.hpp"
#include "rules/error.hpp"
#include "rules/learner.hpp"
#include "rules/printable.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <filesystem>
#include <map>
#include <sys/file.h>
#include <unistd.h>

namespace rapport::cli {

namespace {

namespace fs = std::filesystem;

// Serialises learners writing rule files of one folder, without leaving lock files behind: a
// second learn says so once and waits for the first. The wait is not bounded: a learn may take
// minutes on a large knowledge base, and the lock goes with the process that holds it, even
// when it is killed, so the wait ends when that learn does (Ctrl-C ends it sooner).
class FolderLock {
public:
    // `shown`: the folder as the user wrote it, for the message.
    FolderLock(const fs::path& folder, const std::string& shown) {
        fd_ = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
        if (fd_ < 0)
            throw IoError(folder.string() + ": cannot open folder: " + std::strerror(errno));
        if (::flock(fd_, LOCK_EX | LOCK_NB) == 0) return;
        if (errno == EWOULDBLOCK) {
            std::fprintf(stderr, "rapport: waiting for another learn writing in %s\n",
                         shown.c_str());
            int rc;
            while ((rc = ::flock(fd_, LOCK_EX)) != 0 && errno == EINTR) {}
            if (rc == 0) return;
        }
        const int error = errno;
        ::close(fd_);
        throw IoError(folder.string() + ": cannot lock the folder: " + std::strerror(error));
    }
    ~FolderLock() { ::close(fd_); }
    FolderLock(const FolderLock&) = delete;
    FolderLock& operator=(const FolderLock&) = delete;

private:
    int fd_ = -1;
};

bool learned(const Statement& s) {
    return s.kind == StatementKind::important || s.kind == StatementKind::reward;
}

using Key = std::tuple<StatementKind, std::size_t, std::vector<ValueMask>>;
Key key_of(const Statement& s) {
    std::vector<ValueMask> masks;
    for (std::size_t i = 0; i < s.condition.size(); ++i)
        masks.push_back(s.condition.mask(i));
    return {s.kind, s.action, masks};
}

// The learner's rules with what it does not own kept from the old file: statements of other
// kinds, and the comments of statements that are still there.
RuleBase merge(const RuleBase& old, RuleBase learned_rules, const Schema& schema) {
    std::map<Key, const Comments*> comments;
    for (const auto& s : old.statements)
        if (learned(s) && !s.comments.empty()) comments[key_of(s)] = &s.comments;
    for (auto& s : learned_rules.statements)
        if (const auto it = comments.find(key_of(s)); it != comments.end())
            s.comments = *it->second;
    for (const auto& s : old.statements)
        if (!learned(s)) learned_rules.statements.push_back(s);
    learned_rules.header_comments = old.header_comments;
    learned_rules.end_comments = old.end_comments;
    learned_rules.normalize(schema);
    return learned_rules;
}

// What changed between two rule bases, one line each.
std::vector<std::string> changes(const RuleBase& before, const RuleBase& after,
                                 const Schema& schema) {
    std::map<Key, const Statement*> old_rules, new_rules;
    std::map<std::size_t, std::vector<std::size_t>> old_important, new_important;
    for (const auto& s : before.statements) {
        if (s.kind == StatementKind::reward) old_rules[key_of(s)] = &s;
        if (s.kind == StatementKind::important) old_important[s.action] = s.attributes;
    }
    for (const auto& s : after.statements) {
        if (s.kind == StatementKind::reward) new_rules[key_of(s)] = &s;
        if (s.kind == StatementKind::important) new_important[s.action] = s.attributes;
    }
    std::vector<std::string> out;
    const auto& actions = schema.activity().actions;
    for (std::size_t a = 0; a < actions.size(); ++a) {
        const auto& was = old_important[a];
        const auto& now = new_important[a];
        for (const std::size_t x : now)
            if (std::find(was.begin(), was.end(), x) == was.end())
                out.push_back("marked important: " + schema.attribute(x).name + " for " +
                              actions[a].name);
        for (const std::size_t x : was)
            if (std::find(now.begin(), now.end(), x) == now.end())
                out.push_back("unmarked important: " + schema.attribute(x).name + " for " +
                              actions[a].name);
    }
    auto covered_by_new = [&](const Statement& s) {
        for (const auto& [k, n] : new_rules)
            if (n->action == s.action && n->condition.contains(s.condition) && !old_rules.count(k))
                return true;
        return false;
    };
    for (const auto& [k, s] : new_rules) {
        const auto it = old_rules.find(k);
        if (it == old_rules.end())
            out.push_back("added: " + grammar::print_statement(*s, schema));
        else if (it->second->value != s->value)
            out.push_back("updated: " + grammar::print_statement(*s, schema) + " (was " +
                          grammar::format_number(it->second->value) + ")");
    }
    for (const auto& [k, s] : old_rules)
        if (!new_rules.count(k))
            out.push_back((covered_by_new(*s) ? "generalised: " : "removed: ") +
                          grammar::print_statement(*s, schema));
    return out;
}

struct Options {
    std::string kb, domain, rules, algorithm, activity;
    bool rebuild = false;
};

int run_learn(const Options& o) {
    Diagnostics diagnostics;
    const auto domain = load_domain(o.domain, diagnostics);
    if (!domain) {
        print(diagnostics);
        return input_error;
    }
    std::optional<Algorithm> requested;
    if (!o.algorithm.empty()) {
        requested = algorithm_named(o.algorithm);
        if (!requested || *requested == Algorithm::oracle || *requested == Algorithm::omniscient)
            throw UsageError("unknown algorithm '" + o.algorithm +
                             "'; learn takes direct, generalised or robust");
    }
    const fs::path path = fs::weakly_canonical(fs::absolute(o.rules));
    kb::KnowledgeBase kb(o.kb, kb::OpenMode::read_write, upgrade_notice(o.kb));
    const fs::path given_folder = fs::path(o.rules).parent_path();
    FolderLock lock(path.parent_path(), given_folder.empty() ? "." : given_folder.string());

    // The rule file as it is: the learner's state. A file with errors stops everything.
    RuleBase old;
    std::string old_text;
    const bool exists = fs::exists(path);
    if (exists) {
        const auto file = grammar::load_source(o.rules, diagnostics);
        const auto rules = file ? grammar::read_rules(*file, *domain, diagnostics) : std::nullopt;
        if (!rules) {
            print(diagnostics);
            return input_error;
        }
        old = *rules;
        old_text = file->text;
    } else {
        old.activity = choose_activity(*domain, o.activity, "a new rule file needs its activity");
    }
    if (!o.activity.empty() && domain->activities[old.activity].name != o.activity)
        throw UsageError(o.rules + " holds rules for '" + domain->activities[old.activity].name +
                         "', not '" + o.activity + "'");
    const Schema schema(*domain, old.activity);
    const std::string activity_name = schema.activity().name;

    auto state = kb.rule_file(path.string());
    if (state && !state->pending_hash.empty()) {
        kb::Transaction t(kb.database());
        kb.resolve_pending(state->id, grammar::content_hash(old_text));
        t.commit();
        state = kb.rule_file(path.string());
    }
    const Algorithm algorithm =
        requested ? *requested
        : state   ? algorithm_named(state->algorithm).value_or(Algorithm::generalised)
                  : Algorithm::generalised;
    if (state && state->algorithm != algorithm_name(algorithm) && !o.rebuild)
        throw UsageError(o.rules + " was learned with " + state->algorithm +
                         "; give --rebuild to relearn it with " + algorithm_name(algorithm));
    if (state && exists && !state->content_hash.empty() &&
        state->content_hash != grammar::content_hash(old_text) && !o.rebuild)
        std::fprintf(
            stderr,
            "learn: %s was edited since it was learned; reading it as the learner's state\n",
            o.rules.c_str());

    // Experts' resolutions change what past feedback means: when they changed since this
    // file was learned, everything is replayed with them applied.
    std::map<std::int64_t, std::optional<Verdict>> verdicts; // nullopt: keep-rule, not fed at all
    std::string fingerprint;
    if (state) {
        for (const auto& v : kb.verdicts(state->id)) {
            const auto id = v.feedback_reward_id;
            fingerprint += std::to_string(id) + " " + kb::resolution_name(v.resolution) + " " +
                           v.attribute + "\n";
            if (v.resolution == kb::Resolution::keep_rule) {
                verdicts[id] = std::nullopt;
            } else if (v.resolution == kb::Resolution::keep_feedback) {
                verdicts[id] = Verdict{Verdict::Kind::keep_feedback, 0};
            } else if (const auto x = schema.find(v.attribute)) {
                verdicts[id] = Verdict{Verdict::Kind::split, *x};
            }
        }
    }
    const bool replay = state && !o.rebuild && fingerprint != kb.resolutions_applied(state->id);
    if (replay)
        std::fprintf(stderr,
                     "learn: applying %zu expert resolution%s: replaying every feedback reward\n",
                     verdicts.size(), verdicts.size() == 1 ? "" : "s");
    const bool from_scratch = o.rebuild || replay;
    const std::int64_t consumed = from_scratch || !state ? 0 : state->consumed_through;
    auto verdict_of = [&](const FeedbackReward& f) -> std::pair<bool, const Verdict*> {
        const auto v = verdicts.find(f.id);
        if (v == verdicts.end()) return {true, nullptr};
        return {v->second.has_value(), v->second ? &*v->second : nullptr}; // keep-rule: not fed
    };
    const std::int64_t last = kb.last_feedback_reward_id();
    RuleBase start = from_scratch ? RuleBase{} : old;
    start.activity = old.activity;
    auto learner = make_learner(algorithm, schema, start);

    // Feedback rewards by action, for the support of the learned rules in contradictions.
    std::vector<std::vector<FeedbackReward>> seen(schema.activity().actions.size());
    std::size_t fresh = 0;
    if (algorithm != Algorithm::direct || consumed > 0)
        kb.for_each_feedback_reward(*domain, old.activity, 0, consumed,
                                    [&](const FeedbackReward& f) {
                                        const auto [fed, verdict] = verdict_of(f);
                                        if (!fed) return;
                                        learner->restore(f, verdict);
                                        seen[f.action].push_back(f);
                                    });
    std::vector<kb::NewContradiction> found;
    kb.for_each_feedback_reward(
        *domain, old.activity, consumed, last, [&](const FeedbackReward& f) {
            const auto [fed, verdict] = verdict_of(f);
            if (!fed) return;
            learner->consume(f, verdict);
            ++fresh;
            for (const auto& c : learner->take_contradictions()) {
                std::int64_t support = 0;
                for (const auto& b : seen[c.action])
                    support += c.rule.matches(b.situation) && (b.value >= 0) == (c.rule_value >= 0);
                found.push_back({{schema.activity().actions[c.action].name,
                                  kb::tests_of(c.rule, schema), c.rule_value},
                                 support,
                                 c.feedback.id});
            }
            seen[f.action].push_back(f);
        });

    const RuleBase after = merge(
        from_scratch ? RuleBase{old.activity, {}, old.header_comments, old.end_comments} : old,
        learner->rule_base(), schema);
    const std::string text = grammar::print_rules(after, *domain);
    std::vector<kb::EvidenceRecord> evidence;
    for (const auto& e : learner->evidence()) {
        const std::string& action = schema.activity().actions[e.action].name;
        std::string rule = "reward " + action;
        if (!(e.rule == Condition::any(schema)))
            rule += " when " + grammar::print_condition(e.rule, schema);
        evidence.push_back(
            {{}, action, rule, static_cast<std::int64_t>(e.yes), static_cast<std::int64_t>(e.no)});
    }
    const std::string hash = grammar::content_hash(text);

    // Record, replace, confirm: see KnowledgeBase::set_pending.
    std::size_t new_contradictions = 0;
    {
        kb::Transaction t(kb.database());
        const auto registered =
            kb.register_rule_file(path.string(), activity_name, algorithm_name(algorithm));
        new_contradictions = kb.add_contradictions(registered.id, found);
        kb.set_pending(registered.id, hash, last, algorithm_name(algorithm), fingerprint);
        t.commit();
        state = registered;
    }
    if (text != old_text || !exists) grammar::write_file_atomically(path.string(), text);
    {
        kb::Transaction t(kb.database());
        kb.make_pending_current(state->id);
        kb.set_evidence(state->id, evidence);
        t.commit();
    }

    std::printf("learn: %s (%s): %zu %sfeedback reward%s consumed, %lld in all\n", o.rules.c_str(),
                algorithm_name(algorithm), fresh, from_scratch ? "" : "new ", fresh == 1 ? "" : "s",
                static_cast<long long>(last));
    const auto lines = changes(o.rebuild ? RuleBase{old.activity, {}, {}, {}} : old, after, schema);
    constexpr std::size_t shown = 40;
    for (std::size_t i = 0; i < lines.size() && i < shown; ++i)
        std::printf("  %s\n", lines[i].c_str());
    if (lines.size() > shown) std::printf("  ... and %zu more changes\n", lines.size() - shown);
    if (new_contradictions > 0)
        std::printf("  %zu new contradiction%s found (rapport review lists them)\n",
                    new_contradictions, new_contradictions == 1 ? "" : "s");
    return success;
}

} // namespace

void add_learn(CLI::App& app, int& exit_code) {
    auto* cmd =
        app.add_subcommand("learn", "Learn a rule file from the feedback in a knowledge base");
    auto o = std::make_shared<Options>();
    cmd->add_option("--kb", o->kb, "The knowledge base")->required();
    cmd->add_option("--domain", o->domain, "The domain file")->required();
    cmd->add_option("--rules", o->rules, "The learned rule file (created if missing)")->required();
    cmd->add_option("--algorithm", o->algorithm,
                    "direct (the paper's Algorithm 1), generalised (Algorithm 2) or robust; "
                    "default: the one the "
                    "file was learned with, else generalised");
    cmd->add_option("--activity", o->activity,
                    "The activity of a new rule file (when the domain has several)");
    cmd->add_flag("--rebuild", o->rebuild,
                  "Start from an empty rule base and replay every feedback reward");
    cmd->footer(
        "Feeds the feedback rewards of the rule file's activity that it has not consumed yet, in "
        "trace "
        "order, then replaces the file atomically. An incremental run and a rebuild over the same "
        "feedback write the same file. Hand-written rules belong in files of their own: learn "
        "never "
        "writes them.");
    cmd->callback([o, &exit_code] {
        try {
            exit_code = run_learn(*o);
        } catch (const LearnerLimitError& e) {
            // Thrown before anything is written: the rule file and the knowledge base are as
            // they were.
            std::fprintf(stderr, "rapport: error: %s: %s\n", printable(o->domain).c_str(),
                         e.what());
            exit_code = input_error;
        }
    });
}

} // namespace rapport::cli

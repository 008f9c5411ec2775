#include "learn/session.hpp"

#include "grammar/file_io.hpp"
#include "grammar/printer.hpp"
#include "grammar/reader.hpp"
#include "kb/knowledge_base.hpp"
#include "learn/exceptions.hpp"
#include "rules/error.hpp"

#include <algorithm>
#include <filesystem>
#include <map>
#include <set>
#include <tuple>

namespace rapport::learn {

Session::Session(const Schema& schema, std::unique_ptr<Learner> learner, Verdicts verdicts,
                 bool record_contradictions)
    : schema_(schema)
    , learner_(std::move(learner))
    , verdicts_(std::move(verdicts))
    , record_(record_contradictions)
    , fed_(record_contradictions ? schema.activity().actions.size() : 0) {}

std::pair<bool, const Verdict*> Session::verdict_of(const FeedbackReward& f) const {
    // The learners' tables hold whole situations: a reward with a profile value still unknown
    // (not inferred with kb::known_probability) is not fed (README, "Unknown profile values").
    if (has_unknown(f.situation)) return {false, nullptr};
    if (verdicts_.empty()) return {true, nullptr};
    const auto v = verdicts_.find(f.id);
    if (v == verdicts_.end()) return {true, nullptr};
    return {v->second.has_value(), v->second ? &*v->second : nullptr};
}

void Session::restore(const FeedbackReward& f) {
    const auto [fed, verdict] = verdict_of(f);
    if (!fed) return;
    learner_->restore(f, verdict);
    if (record_) fed_[f.action].push_back(f);
}

void Session::consume(const FeedbackReward& f) {
    const auto [fed, verdict] = verdict_of(f);
    if (!fed) return;
    learner_->consume(f, verdict);
    ++consumed_;
    auto found = learner_->take_contradictions();
    if (!record_) return;
    for (auto& c : found) {
        // The support is counted here, once, over what was fed before this feedback reward.
        std::int64_t support = 0;
        for (const auto& b : fed_[c.action])
            support += c.rule.matches(b.situation) && (b.value >= 0) == (c.rule_value >= 0);
        found_.push_back({std::move(c), support});
    }
    fed_[f.action].push_back(f);
}

void Session::consume(const Trace& trace) {
    for (const auto& f : extract_feedback_rewards(trace, schema_.domain()))
        if (f.activity == schema_.activity_index()) consume(f);
}

namespace {

namespace fs = std::filesystem;

// A rule about one user is the expert's, kept as written (the learners learn the group's),
// but for the reward rules of a file learned with exceptions: those are the exception layer's.
bool learned_kind(const Statement& s, bool exceptions) {
    if (!s.user.empty() && !(exceptions && s.kind == StatementKind::reward)) return false;
    return s.kind == StatementKind::important || s.kind == StatementKind::reward;
}

using Key = std::tuple<StatementKind, std::size_t, std::string, std::vector<ValueMask>,
                       std::vector<std::size_t>>;
Key key_of(const Statement& s) {
    std::vector<ValueMask> masks;
    for (std::size_t i = 0; i < s.condition.size(); ++i)
        masks.push_back(s.condition.mask(i));
    return {s.kind, s.action, s.user, masks,
            s.kind == StatementKind::important ? s.attributes : std::vector<std::size_t>{}};
}

// The learner's rules with what it does not own kept from the old file: statements of other
// kinds, and the comments of statements that are still there.
RuleBase merge(const RuleBase& old, RuleBase learned_rules, const Schema& schema) {
    const bool exceptions = old.learned_by.exceptions;
    std::map<Key, const Comments*> comments;
    for (const auto& s : old.statements)
        if (learned_kind(s, exceptions) && !s.comments.empty()) comments[key_of(s)] = &s.comments;
    for (auto& s : learned_rules.statements)
        if (const auto it = comments.find(key_of(s)); it != comments.end())
            s.comments = *it->second;
    for (const auto& s : old.statements)
        if (!learned_kind(s, exceptions)) learned_rules.statements.push_back(s);
    learned_rules.header_comments = old.header_comments;
    learned_rules.end_comments = old.end_comments;
    learned_rules.learned_by = old.learned_by;
    learned_rules.normalize(schema);
    return learned_rules;
}

// What changed between two rule bases, one line each.
std::vector<std::string> changes(const RuleBase& before, const RuleBase& after,
                                 const Schema& schema, bool exceptions) {
    std::map<Key, const Statement*> old_rules, new_rules;
    std::map<std::size_t, std::vector<std::size_t>> old_important, new_important;
    for (const auto& s : before.statements) {
        if (!learned_kind(s, exceptions)) continue; // kept as written, never changed by learning
        if (s.kind == StatementKind::reward) old_rules[key_of(s)] = &s;
        if (s.kind == StatementKind::important) old_important[s.action] = s.attributes;
    }
    for (const auto& s : after.statements) {
        if (!learned_kind(s, exceptions)) continue;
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
            if (n->action == s.action && n->user == s.user && n->condition.contains(s.condition) &&
                !old_rules.count(k))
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

// The resolutions that change learning, and their fingerprint: when it differs from the one
// the file was learned with, every feedback reward is fed again.
std::pair<Verdicts, std::string> resolutions(kb::KnowledgeBase& kb, std::int64_t rule_file,
                                             const Schema& schema) {
    Verdicts verdicts;
    std::string fingerprint;
    for (const auto& v : kb.verdicts(rule_file)) {
        const auto id = v.feedback_reward_id;
        // The text is that of schema 5, so that files learned before it are not replayed.
        fingerprint +=
            std::to_string(id) + " " + kb::resolution_name(v.resolution) + " " + v.attribute + "\n";
        if (v.resolution == kb::Resolution::keep_rule) {
            verdicts[id] = std::nullopt;
        } else if (v.resolution == kb::Resolution::keep_feedback) {
            verdicts[id] = Verdict{Verdict::Kind::keep_feedback, 0};
        } else if (v.resolution == kb::Resolution::exception) {
            verdicts[id] = Verdict{Verdict::Kind::exception, 0};
        } else if (const auto x = schema.find(v.attribute)) {
            verdicts[id] = Verdict{Verdict::Kind::split, *x};
        }
    }
    return {std::move(verdicts), std::move(fingerprint)};
}

} // namespace

struct KeptLearner::State {
    // What the learner was learned from: it is continued only when all of it is the same.
    const kb::KnowledgeBase* kb = nullptr;
    const Domain* domain = nullptr;
    std::string path;
    Algorithm algorithm = Algorithm::generalised;
    std::size_t activity = 0;
    std::string hash;               // of the file written
    std::int64_t consumed = 0;      // the last feedback reward id fed
    std::string fingerprint;        // of the resolutions applied
    bool exceptions = false;        // learned with the exception layer
    std::unique_ptr<Schema> schema; // the session's, which it points into
    std::unique_ptr<Session> session;
    RuleBase written; // the file written, as read_rules would read it
};

KeptLearner::KeptLearner() = default;
KeptLearner::~KeptLearner() = default;

const RuleBase* KeptLearner::written() const {
    return state_ ? &state_->written : nullptr;
}

LearnResult learn_rule_file(kb::KnowledgeBase& kb, const Domain& domain,
                            const LearnRequest& request, Diagnostics& diagnostics) {
    LearnResult result;
    // About the whole file, or about one of its lines.
    auto refuse = [&](Refusal why, std::string message, std::uint32_t line = 0) {
        if (line > 0)
            diagnostics.add_line(Severity::error, request.rules, line, std::move(message));
        else
            diagnostics.add_file(Severity::error, request.rules, std::move(message));
        result.refusal = why;
        return result;
    };
    auto notice = [&](const std::string& text) {
        if (request.notice) request.notice(text);
    };
    const fs::path path = fs::weakly_canonical(fs::absolute(request.rules));
    const fs::path given_folder = fs::path(request.rules).parent_path();
    const std::string shown_folder = given_folder.empty() ? "." : given_folder.string();
    const grammar::FolderLock lock(path.parent_path().string(), [&] {
        notice("waiting for another learn writing in " + shown_folder);
    });

    // Taken out first: a call that fails part way leaves nothing half-fed to continue.
    std::unique_ptr<KeptLearner::State> kept =
        request.kept ? std::move(request.kept->state_) : nullptr;

    // The rule file as it is: the learner's state. A file with errors stops everything.
    RuleBase old;
    std::string old_text, old_hash;
    std::optional<Algorithm> file_learner; // its `learned by` line
    const bool exists = fs::exists(path);
    if (exists) {
        auto file = grammar::load_source(request.rules, diagnostics);
        if (!file) {
            result.refusal = Refusal::input;
            return result;
        }
        old_text = file->text;
        old_hash = grammar::content_hash(old_text);
        // The file as the kept learner wrote it needs no parse.
        if (kept && kept->domain == &domain && kept->path == path.string() &&
            kept->hash == old_hash) {
            old = kept->written;
        } else {
            auto rules = grammar::read_rules(*file, domain, diagnostics);
            if (!rules) {
                result.refusal = Refusal::input;
                return result;
            }
            old = std::move(*rules);
        }
        if (const auto& named = old.learned_by.learner; !named.empty()) {
            file_learner = algorithm_named(named);
            if (!file_learner) {
                diagnostics.error(*file, old.learned_by.span,
                                  "unknown learner '" + named + "': learn takes " +
                                      algorithm_names());
                result.refusal = Refusal::input;
                return result;
            }
        }
    } else if (!request.activity.empty()) {
        const auto a = domain.activity_index(request.activity);
        if (!a) return refuse(Refusal::request, "unknown activity '" + request.activity + "'");
        old.activity = *a;
    } else if (domain.activities.size() == 1) {
        old.activity = 0;
    } else {
        return refuse(Refusal::request, "a new rule file needs its activity: give --activity NAME");
    }
    if (!request.activity.empty() && domain.activities[old.activity].name != request.activity)
        return refuse(Refusal::request, "holds rules for '" + domain.activities[old.activity].name +
                                            "', not '" + request.activity + "'");
    auto own_schema = std::make_unique<Schema>(domain, old.activity);
    const Schema& schema = *own_schema;

    auto state = kb.rule_file(path.string());
    if (state && !state->pending_hash.empty()) {
        // A crash between recording a state and making it current: the file decides.
        kb::Transaction t(kb.database());
        kb.resolve_pending(state->id, old_hash);
        t.commit();
        state = kb.rule_file(path.string());
    }
    // The learner: the one asked for, else the one the file names (git shows it, and it goes
    // with the file when it is copied), else the one recorded here. Switching needs a rebuild.
    const auto recorded = state ? algorithm_named(state->algorithm) : std::nullopt;
    if (file_learner && recorded && *file_learner != *recorded && !request.rebuild) {
        return refuse(Refusal::request,
                      std::string("the file says learned by ") + algorithm_name(*file_learner) +
                          ", but it was learned with " + algorithm_name(*recorded) +
                          "; give --rebuild to relearn it with " +
                          algorithm_name(request.algorithm.value_or(*file_learner)),
                      old.learned_by.line);
    }
    const auto known = file_learner ? file_learner : recorded;
    const Algorithm algorithm = request.algorithm ? *request.algorithm
                                : known           ? *known
                                                  : Algorithm::robust;
    result.report.algorithm = algorithm;
    if (known && *known != algorithm && !request.rebuild) {
        const std::string why = std::string("was learned with ") + algorithm_name(*known) +
                                "; give --rebuild to relearn it with " + algorithm_name(algorithm);
        if (!file_learner) return refuse(Refusal::request, why);
        return refuse(Refusal::request, "the file " + why, old.learned_by.line);
    }
    const bool edited =
        state && exists && !state->content_hash.empty() && state->content_hash != old_hash;
    // Statements the learner may not have written: the file was edited, or was never learned
    // here (written by hand, or copied in).
    const bool maybe_hand_written = exists && (!state || edited);
    if (edited && !request.rebuild)
        notice(request.rules +
               " was edited since it was learned; reading it as the learner's state");

    // Experts' resolutions change what past feedback means: when they changed since this file
    // was learned, everything is replayed with them applied.
    auto [verdicts, fingerprint] =
        state ? resolutions(kb, state->id, schema) : std::pair<Verdicts, std::string>{};
    const bool replay =
        state && !request.rebuild && fingerprint != kb.resolutions_applied(state->id);
    if (replay)
        notice("applying " + std::to_string(verdicts.size()) + " expert resolution" +
               (verdicts.size() == 1 ? "" : "s") + ": replaying every feedback reward");
    // A learned file deleted since: what it held is gone, so everything is fed again.
    const bool lost = state && !exists;
    if (lost && !request.rebuild)
        notice(request.rules + " is not there any more: relearning it from every feedback reward");
    // Each user's exceptions (learn/exceptions.hpp): as asked, else as the file says; an
    // expert's exception verdict needs them. Turning them on or off relearns everything.
    const bool was_exceptions = old.learned_by.exceptions;
    const bool exceptions = request.exceptions.value_or(was_exceptions) ||
                            std::any_of(verdicts.begin(), verdicts.end(), [](const auto& v) {
                                return v.second && v.second->kind == Verdict::Kind::exception;
                            });
    if (exceptions && !was_exceptions)
        for (const auto& st : old.statements)
            if (!st.user.empty() && st.kind == StatementKind::reward)
                return refuse(Refusal::request,
                              "this reward rule about one user would be rewritten by learning "
                              "exceptions: move it to a rule file of its own (compile and policy "
                              "take several)",
                              st.origin.line);
    const bool switched = state && exists && exceptions != was_exceptions;
    if (switched && !request.rebuild)
        notice(std::string(exceptions ? "learning" : "no longer learning") +
               " each user's exceptions: relearning " + request.rules +
               " from every feedback reward");
    const bool from_scratch = request.rebuild || replay || lost || switched;
    result.report.from_scratch = from_scratch;
    const std::int64_t consumed = from_scratch || !state ? 0 : state->consumed_through;
    const std::int64_t last = kb.last_feedback_reward_id();
    result.report.total = last;

    const bool continued =
        kept && !from_scratch && !maybe_hand_written && state && kept->kb == &kb &&
        kept->domain == &domain && kept->path == path.string() && kept->algorithm == algorithm &&
        kept->activity == old.activity && kept->consumed == consumed && kept->hash == old_hash &&
        kept->fingerprint == fingerprint && kept->exceptions == exceptions;
    if (!continued) {
        RuleBase start = from_scratch ? RuleBase{} : old;
        start.activity = old.activity;
        kept = std::make_unique<KeptLearner::State>();
        try {
            // The exception layer's state is the feedback: its group learner starts empty.
            auto learner = exceptions ? with_exceptions(schema, make_learner(algorithm, schema, {}))
                                      : make_learner(algorithm, schema, start);
            kept->session =
                std::make_unique<Session>(schema, std::move(learner), std::move(verdicts));
        } catch (const LearnerLimitError& e) {
            return refuse(Refusal::input, e.what());
        }
        kept->schema = std::move(own_schema);
    }
    Session& session = *kept->session;
    const std::size_t consumed_before = session.consumed();
    // The rewards passed over before for profile values then unknown: learned from now (the
    // oldest first, before the new ones) once the knowledge base holds the values as known.
    std::set<std::int64_t> waiting;
    if (!from_scratch && state)
        for (const std::int64_t id : kb.passed_over(state->id))
            waiting.insert(id);
    std::set<std::int64_t> passed(waiting);
    std::vector<kb::NewContradiction> found;
    std::set<Key> learners_own; // what the learner's state writes before the new feedback
    try {
        // The direct learner's state is its rules: the feedback they reflect is only needed
        // for the support of contradictions.
        if (!continued && (algorithm != Algorithm::direct || exceptions || consumed > 0))
            kb.for_each_feedback_reward(domain, old.activity, 0, consumed,
                                        [&](const FeedbackReward& f) {
                                            if (waiting.contains(f.id)) return;
                                            session.restore(f);
                                            ++result.report.restored;
                                        });
        if (maybe_hand_written && !from_scratch)
            for (const auto& st : session.learner().rule_base(Learner::Order::any).statements)
                learners_own.insert(key_of(st));
        const auto consume = [&](const FeedbackReward& f) {
            session.consume(f);
            for (const auto& c : session.take_contradictions())
                found.push_back(
                    {{schema.activity().actions[c.contradiction.action].name,
                      kb::tests_of(c.contradiction.rule, schema), c.contradiction.rule_value},
                     c.support,
                     c.contradiction.feedback.id});
        };
        if (!waiting.empty())
            kb.for_each_feedback_reward(domain, old.activity, *waiting.begin() - 1, consumed,
                                        [&](const FeedbackReward& f) {
                                            if (!waiting.contains(f.id)) return;
                                            passed.erase(f.id);
                                            consume(f);
                                        });
        kb.for_each_feedback_reward(domain, old.activity, consumed, last, consume,
                                    [&](std::int64_t id) { passed.insert(id); });
    } catch (const LearnerLimitError& e) {
        return refuse(Refusal::input, e.what());
    }
    result.report.consumed = session.consumed() - consumed_before;

    RuleBase base = old;
    if (from_scratch)
        std::erase_if(base.statements,
                      [&](const Statement& st) { return learned_kind(st, was_exceptions); });
    base.learned_by.learner = algorithm_name(algorithm);
    base.learned_by.exceptions = exceptions;
    const RuleBase after = merge(base, session.learner().rule_base(), schema);
    // A hand-written `important` or `reward` line in a learned file is the learner's to
    // rewrite: kept when the learner keeps it, never dropped without a word.
    if (maybe_hand_written) {
        std::set<Key> kept;
        for (const auto& st : after.statements)
            kept.insert(key_of(st));
        std::size_t dropped = 0;
        for (const auto& st : old.statements) {
            if (!learned_kind(st, exceptions) || learners_own.count(key_of(st)) ||
                kept.count(key_of(st)))
                continue;
            ++dropped;
            if (from_scratch) continue; // the old state is gone: whose line it was is unknown
            diagnostics.add_line(
                Severity::error, st.origin.file.empty() ? request.rules : st.origin.file,
                st.origin.line,
                std::string("this ") + (st.kind == StatementKind::reward ? "reward" : "important") +
                    " statement was not written by the " + algorithm_name(algorithm) +
                    " learner, which would drop it: move it to a rule file of its own "
                    "(compile and policy take several), or delete it");
        }
        // Refused only for lines this run reports: the caller's diagnostics may hold others.
        if (dropped > 0 && !from_scratch) {
            result.refusal = Refusal::input;
            return result;
        }
        if (dropped > 0)
            notice(request.rules + " was edited since it was learned: relearning it from the " +
                   "feedback leaves out " + std::to_string(dropped) +
                   " of its reward and important lines");
    }
    std::vector<std::uint32_t> lines;
    const std::string text = grammar::print_rules(after, domain, request.kept ? &lines : nullptr);
    std::vector<kb::EvidenceRecord> evidence;
    for (const auto& e : session.learner().evidence()) {
        // The rule as the file reads it, without its value (the evidence gives it).
        const std::string& action = schema.activity().actions[e.action].name;
        std::string rule = "reward " + action;
        if (!(e.rule == Condition::any(schema)))
            rule += " when " + grammar::print_condition(e.rule, schema);
        evidence.push_back(
            {{}, action, rule, static_cast<std::int64_t>(e.yes), static_cast<std::int64_t>(e.no)});
    }
    const std::string hash = grammar::content_hash(text);

    // Record, replace, confirm: see KnowledgeBase::set_pending.
    {
        kb::Transaction t(kb.database());
        const auto registered =
            kb.register_rule_file(path.string(), schema.activity().name, algorithm_name(algorithm));
        result.report.new_contradictions = kb.add_contradictions(registered.id, found);
        kb.set_pending(registered.id, hash, last, algorithm_name(algorithm), fingerprint,
                       {passed.begin(), passed.end()});
        t.commit();
        state = registered;
    }
    result.report.written = text != old_text || !exists;
    if (result.report.written) grammar::write_file_atomically(path.string(), text);
    {
        kb::Transaction t(kb.database());
        kb.make_pending_current(state->id);
        kb.set_evidence(state->id, evidence);
        t.commit();
    }
    RuleBase before = old;
    if (request.rebuild) before.statements.clear();
    result.report.changes = changes(before, after, schema, exceptions);
    if (request.kept) {
        kept->kb = &kb;
        kept->domain = &domain;
        kept->path = path.string();
        kept->algorithm = algorithm;
        kept->activity = old.activity;
        kept->hash = hash;
        kept->consumed = last;
        kept->fingerprint = fingerprint;
        kept->exceptions = exceptions;
        kept->written = after;
        for (std::size_t i = 0; i < lines.size(); ++i)
            kept->written.statements[i].origin = {request.rules, lines[i]};
        request.kept->state_ = std::move(kept);
    }
    return result;
}

} // namespace rapport::learn

#include "rapport/robot.hpp"

#include "engine/explore.hpp"
#include "engine/planner.hpp"
#include "engine/profile_completion.hpp"
#include "grammar/printer.hpp"
#include "grammar/reader.hpp"
#include "kb/knowledge_base.hpp"
#include "learn/learner.hpp"
#include "learn/robust.hpp"
#include "learn/session.hpp"
#include "rules/error.hpp"
#include "rules/limits.hpp"
#include "rules/suggest.hpp"
#include "rules/trace.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <limits>
#include <mutex>
#include <new>
#include <random>
#include <string_view>
#include <unordered_map>
#include <unordered_set>
#include <utility>

namespace rapport::robot {

namespace {

namespace fs = std::filesystem;

void add(rapport::Diagnostics& d, const std::string& file, const std::string& message) {
    d.add_file(rapport::Severity::error, file, message);
}

template <class Items, class Name>
std::string suggestion(const std::string& name, const Items& items, Name name_of) {
    std::vector<std::string_view> names;
    for (const auto& item : items)
        names.push_back(name_of(item));
    return did_you_mean(name, names);
}

// The index of `value` among attribute `a`'s values, or nullopt with an error that says what
// was meant.
std::optional<std::size_t> value_of(const Attribute& a, const std::string& value,
                                    rapport::Diagnostics& d) {
    const auto v = a.value_index(value);
    if (!v)
        add(d, "",
            "unknown value '" + value + "' for attribute '" + a.name + "'" +
                suggestion(value, a.values,
                           [](const std::string& s) -> std::string_view { return s; }));
    return v;
}

// The public form of the library's diagnostics.
void publish(const rapport::Diagnostics& from, Diagnostics& to) {
    for (const auto& d : from.items())
        to.push_back({d.severity == rapport::Severity::error     ? Severity::error
                      : d.severity == rapport::Severity::warning ? Severity::warning
                                                                 : Severity::note,
                      d.file, d.line, d.column, d.message, render(d)});
}

// Runs `body` with the library's diagnostics and turns every failure it throws into one: the
// caller of this API never sees an exception. On a failure the result is R{} (nullopt, false).
template <class Body>
auto guarded(Diagnostics& out, Body body) -> decltype(body(std::declval<rapport::Diagnostics&>())) {
    using R = decltype(body(std::declval<rapport::Diagnostics&>()));
    rapport::Diagnostics d;
    R result{};
    try {
        result = body(d);
    } catch (const IoError& e) { // kb::DatabaseError too: "FILE: what happened; what to do"
        const std::string what = e.what();
        const auto colon = what.find(": ");
        if (colon != std::string::npos && colon > 0 &&
            what.find_first_of(" \t\n") > colon) // a file name before the colon
            add(d, what.substr(0, colon), what.substr(colon + 2));
        else
            add(d, "", what);
        result = R{};
    } catch (const std::bad_alloc&) {
        add(d, "", "out of memory");
        result = R{};
    } catch (const std::exception& e) {
        add(d, "", e.what());
        result = R{};
    }
    publish(d, out);
    return result;
}

std::string now_iso8601() {
    const auto now = std::chrono::system_clock::now();
    const std::time_t seconds = std::chrono::system_clock::to_time_t(now);
    const auto micros =
        std::chrono::duration_cast<std::chrono::microseconds>(now.time_since_epoch()).count() %
        1000000;
    std::tm utc{};
    gmtime_r(&seconds, &utc);
    char text[64];
    std::snprintf(text, sizeof text, "%04d-%02d-%02dT%02d:%02d:%02d.%06lldZ", utc.tm_year + 1900,
                  utc.tm_mon + 1, utc.tm_mday, utc.tm_hour, utc.tm_min, utc.tm_sec,
                  static_cast<long long>(micros));
    return text;
}

} // namespace

bool has_errors(const Diagnostics& diagnostics) {
    return std::any_of(diagnostics.begin(), diagnostics.end(),
                       [](const Diagnostic& d) { return d.severity == Severity::error; });
}

struct Robot::Impl {
    Setup setup;
    std::unique_ptr<const Domain> domain; // held by pointer: the schema points into it
    std::unique_ptr<const Schema> schema;
    std::optional<learn::Algorithm> algorithm;

    // What decisions are made with: the hand-written and learned rules, replaced whole when
    // they change, so that a decision keeps the rules it started with while learning goes on.
    mutable std::mutex rules_mutex;
    std::shared_ptr<const RuleBase> rules;
    std::string learned_by; // the learned file's `learned by`, when it has one
    std::shared_ptr<const RuleBase> current_rules() const {
        const std::lock_guard lock(rules_mutex);
        return rules;
    }

    // Plans of a phase in a situation under the rules in use: planning is most of a decision's
    // work, and the same situations come back (the same users, in the same rooms). Only plans
    // of `plans_of` are kept (a plan points into its rules); emptied when full. A user with
    // rules of their own (`for user`) has plans of their own; every other user shares the
    // group's.
    std::mutex plans_mutex;
    std::shared_ptr<const RuleBase> plans_of;
    std::unordered_set<std::string> plans_users; // the users plans_of has rules about
    std::unordered_map<std::string, std::shared_ptr<const engine::PhasePlan>> plans;
    static constexpr std::size_t max_plans = 4096;

    static std::unordered_set<std::string> users_of(const RuleBase& rules) {
        std::unordered_set<std::string> users;
        for (const auto& s : rules.statements)
            if (!s.user.empty()) users.insert(s.user);
        return users;
    }

    // plan_phase's plan, made once per rules, situation, phase and user with rules.
    std::shared_ptr<const engine::PhasePlan> plan(const std::shared_ptr<const RuleBase>& rules,
                                                  const Situation& situation, std::size_t phase,
                                                  const std::string& user) {
        std::string key(situation.begin(), situation.end());
        key.append(reinterpret_cast<const char*>(&phase), sizeof phase);
        bool own = false;
        {
            const std::lock_guard lock(plans_mutex);
            if (plans_of == rules) {
                own = plans_users.count(user) > 0;
                if (own) key += user; // after the fixed-length part: no two keys collide
                if (const auto it = plans.find(key); it != plans.end()) return it->second;
            } else {
                own = engine::has_rules_for(*rules, user);
                if (own) key += user;
            }
        }
        auto made = std::make_shared<const engine::PhasePlan>(
            engine::plan_phase(*schema, *rules, situation, phase, engine::Combine::most_specific,
                               default_discount, own ? std::string_view(user) : ""));
        const std::lock_guard lock(plans_mutex);
        if (plans_of != rules) {
            plans.clear();
            plans_of = rules;
            plans_users = users_of(*rules);
        } else if (plans.size() >= max_plans) {
            plans.clear();
        }
        plans.emplace(std::move(key), made);
        return made;
    }

    // What the knowledge base holds of a user's unknown profile values (kb users), as beliefs.
    std::vector<engine::AttributeBelief> beliefs_of(const std::string& user) {
        std::vector<engine::AttributeBelief> out;
        if (!kb) return out;
        std::vector<kb::InferredValue> inferred;
        {
            const std::lock_guard lock(kb_mutex);
            inferred = kb->inferred(user);
        }
        for (const auto& i : inferred) {
            const auto x = schema->find(i.attribute);
            const auto v = x ? schema->attribute(*x).value_index(i.value) : std::nullopt;
            if (!v || !schema->is_profile(*x)) continue; // the domain changed since: uniform
            if (out.empty() || out.back().attribute != *x)
                out.push_back({*x, std::vector<double>(schema->cardinality(*x), 0.0)});
            out.back().probability[*v] = i.probability;
        }
        // Values the domain no longer has took their share with them: the rest renormalised, and
        // a belief with nothing left is no belief (uniform), so that every completion of a
        // decision cannot be of probability 0.
        std::erase_if(out, [](engine::AttributeBelief& b) {
            double total = 0;
            for (const double p : b.probability)
                total += p;
            if (!(total > 0)) return true;
            for (double& p : b.probability)
                p /= total;
            return false;
        });
        return out;
    }

    // A user's feedback rewards in the robot's activity from the traces the knowledge base
    // stores (none without one): what profile completion weighs, with the interaction's own.
    std::vector<FeedbackReward> answers_of(const std::string& user) {
        if (!kb) return {};
        const std::lock_guard lock(kb_mutex);
        return engine::user_answers(*kb, *schema, user);
    }

    // Interactions write through `kb`, one at a time; learning reads and writes through its
    // own connection, so that it does not hold up the interactions' commits.
    std::mutex kb_mutex;
    std::unique_ptr<kb::KnowledgeBase> kb;
    std::mutex learn_mutex; // one learning step or reload at a time; guards hand and learn_kb
    RuleBase hand;          // the hand-written rule files, merged
    std::unique_ptr<kb::KnowledgeBase> learn_kb;
    // The learner between steps: a step then feeds the new feedback only (guarded by
    // learn_mutex, for learn_kb).
    learn::KeptLearner kept_learner;
    // The users whose interactions were stored since the last learning step: the step
    // re-infers their unknown profile values under the rules it learned.
    std::mutex to_infer_mutex;
    std::unordered_set<std::string> to_infer;

    // How decisions are drawn (Setup::explore), from one generator for the whole robot.
    engine::Exploration exploration;
    std::mutex random_mutex; // guards random and the posterior learner
    std::mt19937_64 random;
    // Thompson: a robust learner fed every feedback reward of the knowledge base so far (its
    // posterior is the one a robust rule file would be written from).
    std::unique_ptr<learn::Learner> posterior;
    std::int64_t posterior_through = 0;

    // The choice among a decision's open actions (in `situation`); with Thompson, their
    // posteriors from the learner brought up to date with the knowledge base first.
    engine::Choice choose(std::vector<engine::OpenAction>& open, const Situation& situation) {
        if (open.empty()) return {};
        const std::lock_guard lock(random_mutex);
        if (exploration.kind == engine::Exploration::Kind::thompson) {
            if (!posterior) posterior = learn::make_robust_learner(*schema, RuleBase{});
            if (kb) {
                const std::lock_guard kb_lock(kb_mutex);
                const auto through = kb->last_feedback_reward_id();
                if (through > posterior_through)
                    kb->for_each_feedback_reward(
                        *domain, schema->activity_index(), posterior_through, through,
                        [&](const FeedbackReward& f) { posterior->consume(f); });
                posterior_through = through;
            }
            const auto posteriors = learn::robust_posteriors(*posterior, situation);
            for (auto& o : open)
                o.posterior = (*posteriors)[o.action];
        }
        return engine::choose(exploration, open, random,
                              setup.ties == Ties::random ? engine::Ties::uniform
                                                         : engine::Ties::first);
    }

    // Where the notices of the call running on this thread go.
    static thread_local rapport::Diagnostics* notes;
    struct NotesTo {
        explicit NotesTo(rapport::Diagnostics& d) { notes = &d; }
        ~NotesTo() { notes = nullptr; }
    };

    static void notice(const std::string& text) {
        if (notes) notes->add_file(rapport::Severity::note, "", text);
    }

    FeedbackOptions feedback_options() const {
        FeedbackOptions o;
        if (setup.answer_window_seconds > 0) o.answer_window_seconds = setup.answer_window_seconds;
        return o;
    }

    kb::Notices kb_notices() const {
        return {[path = setup.knowledge_base](int from, int to) {
                    notice("upgrading the knowledge base " + path + " from schema " +
                           std::to_string(from) + " to " + std::to_string(to) + " (once)");
                },
                [](const std::string& path, int timeout_ms) {
                    notice(path + " is locked by another writer; waiting for it (up to " +
                           std::to_string(timeout_ms / 1000) + " s)");
                }};
    }

    // Reads a rule file into `into`; false with diagnostics when it has errors.
    bool read(const std::string& path, std::optional<RuleBase>& into, rapport::Diagnostics& d,
              std::string* learned_by = nullptr) {
        const auto file = grammar::load_source(path, d);
        auto rules = file ? grammar::read_rules(*file, *domain, d) : std::nullopt;
        if (!rules) return false;
        if (learned_by) *learned_by = rules->learned_by.learner;
        if (into && rules->activity != into->activity) {
            add(d, path,
                "rules for activity '" + domain->activities[rules->activity].name +
                    "', but the other rule files are for '" +
                    domain->activities[into->activity].name + "'");
            return false;
        }
        if (!into) {
            into.emplace();
            into->activity = rules->activity;
        }
        for (auto& s : rules->statements)
            into->statements.push_back(std::move(s));
        return true;
    }

    // The hand-written rules and, when it exists, the learned rule file: the rules decided by.
    // `learned`: the learned file as the learner just wrote it, which saves reading it back.
    bool reload(rapport::Diagnostics& d, const RuleBase* learned = nullptr) {
        std::optional<RuleBase> merged = hand;
        std::string by;
        if (learned) {
            by = learned->learned_by.learner;
            merged->statements.insert(merged->statements.end(), learned->statements.begin(),
                                      learned->statements.end());
        } else if (!setup.learned_rules.empty() && fs::exists(setup.learned_rules) &&
                   !read(setup.learned_rules, merged, d, &by)) {
            return false;
        }
        auto next = std::make_shared<const RuleBase>(std::move(*merged));
        const std::lock_guard lock(rules_mutex);
        rules = std::move(next);
        learned_by = std::move(by);
        return true;
    }

    // Re-reads every rule file; the rules in use stay when one has errors.
    bool reread(rapport::Diagnostics& d) {
        std::optional<RuleBase> fresh;
        bool ok = true;
        for (const auto& r : setup.rules)
            ok = read(r, fresh, d) && ok;
        if (!ok) return false;
        if (fresh && fresh->activity != hand.activity) {
            add(d, setup.rules.front(),
                "is now for activity '" + domain->activities[fresh->activity].name + "', not '" +
                    schema->activity().name + "': restart the robot to change it");
            return false;
        }
        RuleBase previous = std::move(hand);
        hand = fresh ? std::move(*fresh) : RuleBase{};
        hand.activity = previous.activity;
        if (reload(d)) return true;
        hand = std::move(previous);
        return false;
    }

    // Records a new interaction's trace as open in the knowledge base, under the id given,
    // else the user and the start time (another suffix if taken).
    bool open_durably(Trace& trace, rapport::Diagnostics& d) {
        const bool given = !trace.id.empty();
        const std::string base =
            given ? trace.id
                  : (trace.user.size() <= 200 ? trace.user + "@" : "") + trace.obsels.front().at;
        const std::lock_guard lock(kb_mutex);
        for (int n = 1;; ++n) {
            trace.id = n == 1 ? base : base + "#" + std::to_string(n);
            if (kb->open_trace(trace) == kb::OpenOutcome::opened) return true;
            if (given) {
                add(d, "", "trace id '" + base + "' is taken in the knowledge base");
                return false;
            }
        }
    }

    // Profile completion (README, "Unknown profile values") for the users stored since, under
    // the rules just learned: a user's next interaction decides by what their answers so far
    // say. A user is dropped from the set only once their inference is committed.
    void infer_profiles() {
        const RuleBase* learned = kept_learner.written();
        if (!learned) return;
        std::vector<std::string> users;
        {
            const std::lock_guard lock(to_infer_mutex);
            users.assign(to_infer.begin(), to_infer.end());
        }
        if (users.empty()) return;
        kb::Transaction t(learn_kb->database());
        for (const auto& user : users)
            engine::infer_profile(*learn_kb, *schema, *learned, user);
        t.commit();
        const std::lock_guard lock(to_infer_mutex);
        for (const auto& user : users)
            to_infer.erase(user);
    }

    std::optional<Learned> learn(rapport::Diagnostics& d) {
        if (!kb || setup.learned_rules.empty()) {
            add(d, "",
                "this robot has no learned rule file to learn into (Setup::learned_rules, "
                "with Setup::knowledge_base)");
            return std::nullopt;
        }
        learn::LearnRequest request;
        request.rules = setup.learned_rules;
        request.algorithm = algorithm;
        request.activity = schema->activity().name;
        request.notice = [&](const std::string& text) {
            d.add_file(rapport::Severity::note, "", text);
        };
        request.kept = &kept_learner;
        if (!learn_kb)
            learn_kb = std::make_unique<kb::KnowledgeBase>(setup.knowledge_base,
                                                           kb::OpenMode::read_write, kb_notices());
        const auto result = learn::learn_rule_file(*learn_kb, *domain, request, d);
        if (result.refusal != learn::Refusal::none) return std::nullopt;
        if (!reload(d, kept_learner.written())) return std::nullopt;
        infer_profiles();
        const auto& r = result.report;
        return Learned{learn::algorithm_name(r.algorithm), r.consumed, r.written, r.changes,
                       r.new_contradictions};
    }
};

thread_local rapport::Diagnostics* Robot::Impl::notes = nullptr;

struct Interaction::State {
    Robot::Impl* robot = nullptr;
    Trace trace;
    // Profile values (engine's unknown_value where the start left one out), then the current
    // context (Schema order).
    Situation situation;
    // What profile completion inferred of the user's unknown values, read at the start from
    // the knowledge base (none: each unknown value uniform).
    std::vector<engine::AttributeBelief> beliefs;
    // With unknown profile values: those attributes, and the user's answers before this
    // interaction, from which each answer of it updates `beliefs`.
    std::vector<std::size_t> unknown;
    std::vector<FeedbackReward> earlier;
    std::vector<bool> refused; // per action of the activity: its latest answer was negative
    // The robot obsels (indices into trace.obsels) no answer has counted for yet, oldest first:
    // an answer counts for the one it names, else for the latest (docs/formats.md).
    std::vector<std::size_t> unanswered;
    std::optional<std::size_t> last_action; // the action of the latest robot obsel
    // The latest decision's phase, and the probability it gave each action of that phase.
    std::optional<std::size_t> decided_phase;
    std::vector<double> decided;
    std::size_t answers = 0, negative_answers = 0;
    bool ended = false;

    const Schema& schema() const { return *robot->schema; }
    const Activity& activity() const { return schema().activity(); }

    bool open(rapport::Diagnostics& d) const {
        if (ended) add(d, "", "the interaction with '" + trace.user + "' has ended");
        return !ended;
    }

    // The deciding rule(s) of an action, as printed.
    std::string rule_of(const engine::ActionReward& a) const {
        if (a.decided.empty()) return "no rule matched: the default reward 0";
        std::string out;
        for (const Statement* s : a.decided)
            out += (out.empty() ? "" : "; ") + grammar::print_statement(*s, schema());
        return out;
    }

    std::optional<std::size_t> action_named(const std::string& name,
                                            rapport::Diagnostics& d) const {
        const auto action = activity().action_index(name);
        if (!action)
            add(d, "",
                "unknown action '" + name + "' of activity '" + activity().name + "'" +
                    suggestion(name, activity().actions,
                               [](const Action& a) -> std::string_view { return a.name; }));
        return action;
    }

    std::optional<std::size_t> next_phase() const {
        if (!last_action) return 0;
        const std::size_t phase = activity().actions[*last_action].phase;
        if (refused[*last_action]) return phase;
        if (phase + 1 < activity().phases.size()) return phase + 1;
        return std::nullopt;
    }

    std::optional<Decision> decide(const Ask& ask, rapport::Diagnostics& d) {
        if (!open(d)) return std::nullopt;
        std::optional<std::size_t> phase;
        if (ask.phase.empty()) {
            phase = next_phase();
            if (!phase) {
                add(d, "",
                    "every phase of activity '" + activity().name +
                        "' has had its action; end the interaction or name a phase");
                return std::nullopt;
            }
        } else if (!(phase = activity().phase_index(ask.phase))) {
            add(d, "",
                "unknown phase '" + ask.phase + "' of activity '" + activity().name + "'" +
                    suggestion(ask.phase, activity().phases,
                               [](const Phase& p) -> std::string_view { return p.name; }));
            return std::nullopt;
        }
        std::vector<bool> excluded = refused;
        if (ask.exclude) {
            excluded.assign(activity().actions.size(), false);
            for (const auto& name : *ask.exclude) {
                const auto action = action_named(name, d);
                if (!action) return std::nullopt;
                excluded[*action] = true;
            }
        }
        // The phase in the context as it is now, not as plan_situation would predict it.
        const auto rules = robot->current_rules(); // kept alive: the plan points into it
        // With unknown profile values, the plan of each completion weighed by its probability
        // (engine::expected_open); an action's rule is the likeliest completion's.
        // A whole profile (the usual case) is its own, only completion: no copy on this path.
        const auto completions = has_unknown(situation)
                                     ? engine::completions(schema(), situation, beliefs)
                                     : std::vector<engine::Completion>{};
        std::size_t likeliest = 0;
        for (std::size_t c = 1; c < completions.size(); ++c)
            if (completions[c].probability > completions[likeliest].probability) likeliest = c;
        const Situation& decided_in =
            completions.empty() ? situation : completions[likeliest].situation;
        const auto planned = robot->plan(rules, decided_in, *phase, trace.user);
        auto open = completions.size() > 1
                        ? engine::expected_open(completions,
                                                [&](const Situation& in) {
                                                    return engine::open_actions(
                                                        *robot->plan(rules, in, *phase, trace.user),
                                                        excluded);
                                                })
                        : engine::open_actions(*planned, excluded);
        Decision decision;
        decision.phase = activity().phases[*phase].name;
        decided_phase = phase;
        decided.assign(activity().actions.size(), 0.0);
        const auto choice = robot->choose(open, decided_in);
        if (open.empty()) {
            decision.probability = 0;
            return decision;
        }
        for (const std::size_t k : engine::greedy_ties(open))
            decision.ties.push_back(activity().actions[open[k].action].name);
        // Each open action's entry in the plan, by action index.
        std::vector<const engine::ActionReward*> reward_of(activity().actions.size(), nullptr);
        for (const auto& a : planned->actions)
            reward_of[a.action] = &a;
        for (std::size_t k = 0; k < open.size(); ++k) {
            const std::size_t action = open[k].action;
            decided[action] = choice.distribution.empty()
                                  ? (k == choice.index ? choice.probability : 0)
                                  : choice.distribution[k];
            Option option{activity().actions[action].name, open[k].reward, open[k].q,
                          rule_of(*reward_of[action])};
            if (k != choice.index) {
                decision.alternatives.push_back(std::move(option));
                continue;
            }
            decision.action = option.action;
            decision.probability = choice.probability;
            decision.reward = option.reward;
            decision.value = option.value;
            decision.rule = option.rule;
        }
        std::stable_sort(decision.alternatives.begin(), decision.alternatives.end(),
                         [](const Option& x, const Option& y) { return x.value > y.value; });
        return decision;
    }

    // The internal form of a public obsel, its names checked; nullopt with the errors.
    std::optional<rapport::Obsel> to_obsel(const Obsel& given, rapport::Diagnostics& d) const {
        rapport::Obsel o;
        const auto kind = obsel_kind_named(given.kind);
        if (!kind) {
            add(d, "", "unknown obsel kind '" + given.kind + "'; expected " + obsel_kind_list());
            return std::nullopt;
        }
        o.kind = *kind;
        o.at = given.at.empty() ? now_iso8601() : given.at;
        o.subject = given.subject;
        const char* kind_name = obsel_kind_name(*kind);
        auto only = [&](bool present, const char* field) {
            if (present)
                add(d, "",
                    std::string("a ") + kind_name + " obsel has no " + field +
                        " (only an env obsel has attrs, a robot obsel an action, a user obsel "
                        "a feedback and answers)");
            return !present;
        };
        bool ok = true;
        switch (*kind) {
        case ObselKind::env: {
            ok = only(!given.action.empty(), "action") &&
                 only(!given.feedback.empty(), "feedback") &&
                 only(given.answers.has_value(), "answers");
            const auto changes = ok ? context_values(given.attrs, d) : std::nullopt;
            if (!changes) return std::nullopt;
            for (const auto& [x, v] : *changes)
                o.attrs.emplace_back(schema().attribute(x).name, schema().attribute(x).values[v]);
            break;
        }
        case ObselKind::robot: {
            ok = only(!given.attrs.empty(), "attrs") && only(!given.feedback.empty(), "feedback") &&
                 only(given.answers.has_value(), "answers");
            const auto action = ok ? action_named(given.action, d) : std::nullopt;
            if (!action) return std::nullopt;
            o.action = given.action;
            if (decided_phase && activity().actions[*action].phase == *decided_phase)
                o.probability = decided[*action];
            break;
        }
        case ObselKind::user: {
            ok = only(!given.attrs.empty(), "attrs") && only(!given.action.empty(), "action");
            if (!ok) return std::nullopt;
            const Domain& domain = schema().domain();
            if (!domain.feedback_index(given.feedback)) {
                add(d, "",
                    "unknown feedback '" + given.feedback + "'" +
                        suggestion(
                            given.feedback, domain.feedback,
                            [](const FeedbackValue& f) -> std::string_view { return f.name; }));
                return std::nullopt;
            }
            if (given.answers && (*given.answers >= trace.obsels.size() ||
                                  trace.obsels[*given.answers].kind != ObselKind::robot)) {
                add(d, "",
                    "answers obsel " + std::to_string(*given.answers) +
                        (*given.answers >= trace.obsels.size()
                             ? ", but the interaction has " + std::to_string(trace.obsels.size()) +
                                   " obsels"
                             : ", which is not a robot action"));
                return std::nullopt;
            }
            o.feedback = given.feedback;
            o.answers = given.answers;
            break;
        }
        }
        return o;
    }

    bool record(const Obsel& given, rapport::Diagnostics& d) {
        if (!open(d)) return false;
        auto o = to_obsel(given, d);
        if (!o) return false;
        // The checks ingest makes (times, lengths, a known context), on the trace as it would be.
        trace.obsels.push_back(*o);
        const std::string field = "obsels[" + std::to_string(trace.obsels.size() - 1) + "]";
        bool ok = true;
        for (const auto& e : validate_trace(trace, schema().domain()))
            if (e.field.starts_with(field)) {
                const auto dot = e.field.find('.', field.size());
                add(d, "",
                    (dot == std::string::npos ? "" : e.field.substr(dot + 1) + ": ") + e.message);
                ok = false;
            }
        trace.obsels.pop_back();
        if (!ok) return false;
        if (robot->setup.durable) { // acknowledged only once committed
            const std::lock_guard lock(robot->kb_mutex);
            if (!robot->kb->append_open_obsel(trace.id, *o)) {
                add(d, "", "the trace '" + trace.id + "' is no longer open in the knowledge base");
                return false;
            }
        }
        apply(*o);
        const bool answer = o->kind == ObselKind::user;
        trace.obsels.push_back(std::move(*o));
        if (answer) answered();
        return true;
    }

    // Reads what profile completion needs when the profile leaves values unknown.
    void begin_beliefs() {
        for (std::size_t x = 0; x < schema().profile_size(); ++x)
            if (situation[x] == unknown_value) unknown.push_back(x);
        if (!unknown.empty()) earlier = robot->answers_of(trace.user);
    }

    // After an answer is in the trace: profile completion again, over the user's earlier answers
    // and this interaction's so far, under the rules decided by (a no to an action only adult
    // men like says something of the gender), so that the next decision weighs it.
    void answered() {
        if (unknown.empty()) return;
        auto answers = earlier;
        for (auto& r : extract_feedback_rewards(trace, schema().domain()))
            answers.push_back(std::move(r));
        beliefs = engine::complete_profile(schema(), *robot->current_rules(), unknown, answers);
    }

    // What an obsel changes: the context, the open actions, the refusals.
    void apply(const rapport::Obsel& o) {
        switch (o.kind) {
        case ObselKind::env:
            for (const auto& [name, value] : o.attrs) {
                const auto x = *schema().find(name);
                situation[x] = static_cast<std::uint8_t>(*schema().attribute(x).value_index(value));
            }
            break;
        case ObselKind::robot:
            last_action = *activity().action_index(o.action);
            unanswered.push_back(trace.obsels.size());
            break;
        case ObselKind::user: {
            const Domain& domain = schema().domain();
            const bool negative = domain.feedback[*domain.feedback_index(o.feedback)].value < 0;
            ++answers;
            negative_answers += negative;
            const auto it = o.answers ? std::find(unanswered.begin(), unanswered.end(), *o.answers)
                            : unanswered.empty() ? unanswered.end()
                                                 : unanswered.end() - 1;
            if (it == unanswered.end()) break; // already answered: it counts for nothing
            const std::size_t action = *activity().action_index(trace.obsels[*it].action);
            refused[action] = negative;
            unanswered.erase(it);
            break;
        }
        }
    }

    // Checks `values` against the context attributes; the indices of their values, or nullopt.
    std::optional<std::vector<std::pair<std::size_t, std::size_t>>>
    context_values(const Values& values, rapport::Diagnostics& d) const {
        std::vector<std::pair<std::size_t, std::size_t>> out;
        bool ok = true;
        for (const auto& [name, value] : values) {
            const auto x = schema().find(name);
            if (!x || schema().is_profile(*x)) {
                add(d, "",
                    (x ? "'" + name + "' is a profile attribute, not one of the context of '" +
                             activity().name + "'"
                       : "unknown context attribute '" + name + "' of activity '" +
                             activity().name + "'" +
                             suggestion(
                                 name, activity().context,
                                 [](const Attribute& a) -> std::string_view { return a.name; })));
                ok = false;
                continue;
            }
            const auto v = value_of(schema().attribute(*x), value, d);
            if (!v) {
                ok = false;
                continue;
            }
            out.emplace_back(*x, *v);
        }
        if (!ok) return std::nullopt;
        std::sort(out.begin(), out.end()); // schema order, as a trace writes them
        return out;
    }

    std::optional<Ended> end(rapport::Diagnostics& d) {
        if (!open(d)) return std::nullopt;
        const Domain& domain = *robot->domain;
        Ended ended_as;
        if (robot->setup.durable) {
            const auto rewards = extract_feedback_rewards(trace, domain, robot->feedback_options());
            const std::lock_guard lock(robot->kb_mutex);
            if (robot->kb->close_open_trace(trace, rewards, domain) == kb::AddOutcome::conflict) {
                add(d, "",
                    "a different trace with id '" + trace.id +
                        "' is already in the knowledge base");
                return std::nullopt;
            }
            ended_as.feedback_rewards = rewards.size();
            ended_as.trace = trace.id;
        } else if (robot->kb) {
            // The id: the one given, else the user and when the interaction started (another
            // suffix if taken).
            const bool given = !trace.id.empty();
            const std::string base = given ? trace.id
                                           : (trace.user.size() <= 200 ? trace.user + "@" : "") +
                                                 trace.obsels.front().at;
            const std::lock_guard lock(robot->kb_mutex);
            kb::Transaction t(robot->kb->database());
            for (int n = 1;; ++n) {
                if (given && n > 1) {
                    add(d, "",
                        "a different trace with id '" + base +
                            "' is already in the knowledge base");
                    return std::nullopt;
                }
                trace.id = n == 1 ? base : base + "#" + std::to_string(n);
                const auto errors = validate_trace(trace, domain);
                if (!errors.empty()) { // not expected: every obsel was checked when recorded
                    for (const auto& e : errors)
                        add(d, "", "the interaction's trace: " + e.field + ": " + e.message);
                    return std::nullopt;
                }
                const auto rewards =
                    extract_feedback_rewards(trace, domain, robot->feedback_options());
                if (robot->kb->add_trace(trace, rewards, domain) != kb::AddOutcome::conflict) {
                    ended_as.feedback_rewards = rewards.size();
                    break;
                }
            }
            t.commit();
            ended_as.trace = trace.id;
            const std::lock_guard infer_lock(robot->to_infer_mutex);
            robot->to_infer.insert(trace.user);
        } else {
            ended_as.feedback_rewards =
                extract_feedback_rewards(trace, domain, robot->feedback_options()).size();
        }
        ended = true;
        // Stored: a failure to learn now no longer concerns the interaction (its diagnostics
        // say why; Robot::learn tries again).
        if (robot->setup.learning == Learning::after_each_interaction &&
            !robot->setup.learned_rules.empty()) {
            try {
                const std::lock_guard lock(robot->learn_mutex);
                ended_as.learned = robot->learn(d);
            } catch (const std::bad_alloc&) {
                add(d, "", "out of memory");
            } catch (const std::exception& e) {
                add(d, "", e.what());
            }
        }
        return ended_as;
    }
};

// ----- Robot -----------------------------------------------------------------------------

Robot::Robot(std::unique_ptr<Impl> impl)
    : impl_(std::move(impl)) {}
Robot::~Robot() = default;
Robot::Robot(Robot&&) noexcept = default;
Robot& Robot::operator=(Robot&&) noexcept = default;

std::optional<Robot> Robot::load(const Setup& setup, Diagnostics& diagnostics) {
    return guarded(diagnostics, [&](rapport::Diagnostics& d) -> std::optional<Robot> {
        auto impl = std::make_unique<Impl>();
        impl->setup = setup;
        if (setup.domain.empty()) {
            add(d, "", "no domain file given (Setup::domain)");
            return std::nullopt;
        }
        if (setup.durable && setup.knowledge_base.empty()) {
            add(d, "",
                "a durable robot needs a knowledge base to commit to (Setup::knowledge_base)");
            return std::nullopt;
        }
        if (!setup.learned_rules.empty() && setup.knowledge_base.empty()) {
            add(d, setup.learned_rules,
                "a learned rule file needs a knowledge base to learn from "
                "(Setup::knowledge_base)");
            return std::nullopt;
        }
        if (!setup.algorithm.empty() &&
            !(impl->algorithm = learn::algorithm_named(setup.algorithm))) {
            add(d, "",
                "unknown learning algorithm '" + setup.algorithm + "'; the robot learns with " +
                    learn::algorithm_names());
            return std::nullopt;
        }
        for (const auto& r : setup.rules)
            if (!setup.learned_rules.empty() && fs::exists(r) && fs::exists(setup.learned_rules) &&
                fs::equivalent(r, setup.learned_rules)) {
                add(d, r,
                    "given as a hand-written rule file and as the learned one; the learner "
                    "rewrites its file, so keep hand-written rules in files of their own");
                return std::nullopt;
            }

        try {
            impl->exploration = engine::parse_exploration(setup.explore);
        } catch (const std::invalid_argument& e) {
            add(d, "", std::string("Setup::explore: ") + e.what());
            return std::nullopt;
        }
        impl->random = engine::decision_stream(setup.seed);
        const auto source = grammar::load_source(setup.domain, d);
        auto domain = source ? grammar::read_domain(*source, d) : std::nullopt;
        if (!domain) return std::nullopt;
        impl->domain = std::make_unique<const Domain>(std::move(*domain));
        const Domain& dom = *impl->domain;
        // A learner other than the one the learned file names would refuse at every end():
        // say so now.
        if (impl->algorithm && !setup.learned_rules.empty() && fs::exists(setup.learned_rules)) {
            rapport::Diagnostics unread; // a broken file is reported below, when it is read
            const auto text = grammar::load_source(setup.learned_rules, unread);
            const auto rules = text ? grammar::read_rules(*text, dom, unread) : std::nullopt;
            const std::string wanted = learn::algorithm_name(*impl->algorithm);
            if (rules && !rules->learned_by.learner.empty() &&
                rules->learned_by.learner != wanted) {
                add(d, setup.learned_rules,
                    "was learned by " + rules->learned_by.learner + ", not " + wanted +
                        " (Setup::algorithm): leave Setup::algorithm empty, or relearn the file "
                        "with `rapport learn --rebuild --algorithm " +
                        wanted + "`");
                return std::nullopt;
            }
        }

        std::optional<RuleBase> hand;
        bool ok = true;
        for (const auto& r : setup.rules)
            ok = impl->read(r, hand, d) && ok;
        if (!ok) return std::nullopt;
        // The activity: the rule files', else the learned file's, else the one named, else
        // the domain's only one.
        std::optional<RuleBase> learned;
        if (!hand && !setup.learned_rules.empty() && fs::exists(setup.learned_rules) &&
            !impl->read(setup.learned_rules, learned, d))
            return std::nullopt;
        std::optional<std::size_t> activity = hand      ? std::optional(hand->activity)
                                              : learned ? std::optional(learned->activity)
                                                        : std::nullopt;
        if (!setup.activity.empty()) {
            const auto named = dom.activity_index(setup.activity);
            if (!named) {
                add(d, setup.domain,
                    "unknown activity '" + setup.activity + "'" +
                        suggestion(setup.activity, dom.activities,
                                   [](const Activity& a) -> std::string_view { return a.name; }));
                return std::nullopt;
            }
            if (activity && *activity != *named) {
                add(d, "",
                    "Setup::activity is '" + setup.activity + "', but the rule files are for '" +
                        dom.activities[*activity].name + "'");
                return std::nullopt;
            }
            activity = named;
        }
        if (!activity && dom.activities.size() == 1) activity = 0;
        if (!activity) {
            add(d, setup.domain,
                dom.activities.empty() ? std::string("the domain declares no activity")
                                       : "the domain has several activities; say which one "
                                         "the robot takes part in (Setup::activity)");
            return std::nullopt;
        }
        impl->hand = hand ? std::move(*hand) : RuleBase{};
        impl->hand.activity = *activity;
        impl->schema = std::make_unique<const Schema>(dom, *activity);
        if (!impl->reload(d)) return std::nullopt;
        if (!setup.knowledge_base.empty()) {
            const Impl::NotesTo to(d);
            impl->kb = std::make_unique<kb::KnowledgeBase>(
                setup.knowledge_base, kb::OpenMode::create, impl->kb_notices());
            // A commit in WAL mode survives the process being killed without an fsync;
            // surviving a power cut too costs an fsync a commit (milliseconds).
            if (setup.durable && !setup.sync_every_commit)
                impl->kb->set_durability(kb::Durability::process_crash);
        }
        return Robot(std::move(impl));
    });
}

const std::string& Robot::activity() const {
    return impl_->schema->activity().name;
}

std::vector<std::string> Robot::phases() const {
    std::vector<std::string> out;
    for (const auto& p : impl_->schema->activity().phases)
        out.push_back(p.name);
    return out;
}

std::vector<std::pair<std::string, double>> Robot::feedback() const {
    std::vector<std::pair<std::string, double>> out;
    for (const auto& f : impl_->domain->feedback)
        out.emplace_back(f.name, f.value);
    return out;
}

bool Robot::learns() const {
    return !impl_->setup.learned_rules.empty();
}

const Setup& Robot::setup() const {
    return impl_->setup;
}

std::string Robot::algorithm() const {
    if (impl_->algorithm) return learn::algorithm_name(*impl_->algorithm);
    const std::lock_guard lock(impl_->rules_mutex);
    return impl_->learned_by.empty() ? std::string("robust") : impl_->learned_by;
}

std::size_t Robot::statements() const {
    return impl_->current_rules()->statements.size();
}

std::optional<std::size_t> Robot::stored_traces(Diagnostics& diagnostics) {
    return guarded(diagnostics, [&](rapport::Diagnostics& d) -> std::optional<std::size_t> {
        if (!impl_->kb) {
            add(d, "", "this robot has no knowledge base (Setup::knowledge_base)");
            return std::nullopt;
        }
        const std::lock_guard lock(impl_->kb_mutex);
        const auto stats = impl_->kb->stats();
        return static_cast<std::size_t>(stats.traces + stats.open_traces);
    });
}

std::optional<std::vector<Interaction>> Robot::resume(Diagnostics& diagnostics) {
    return guarded(
        diagnostics, [&](rapport::Diagnostics& d) -> std::optional<std::vector<Interaction>> {
            std::vector<Interaction> out;
            if (!impl_->setup.durable) return out;
            std::vector<Trace> open;
            {
                const std::lock_guard lock(impl_->kb_mutex);
                open = impl_->kb->open_traces();
            }
            const Schema& schema = *impl_->schema;
            for (auto& trace : open) {
                if (trace.activity != schema.activity().name) continue; // another robot's
                auto state = std::make_unique<Interaction::State>();
                state->robot = impl_.get();
                state->situation.assign(schema.size(), 0);
                std::fill_n(state->situation.begin(), schema.profile_size(), unknown_value);
                state->beliefs = impl_->beliefs_of(trace.user);
                state->refused.assign(schema.activity().actions.size(), false);
                bool known = true;
                for (const auto& [name, value] : trace.profile) {
                    const auto x = schema.find(name);
                    const auto v = x ? schema.attribute(*x).value_index(value) : std::nullopt;
                    if (!v) {
                        known = false;
                        break;
                    }
                    state->situation[*x] = static_cast<std::uint8_t>(*v);
                }
                // Replayed through the same checks as when recorded: a domain edited since then
                // may refuse it.
                if (known && validate_trace(trace, schema.domain()).empty()) {
                    state->trace.id = trace.id;
                    state->trace.user = trace.user;
                    state->trace.activity = trace.activity;
                    state->trace.profile = trace.profile;
                    state->begin_beliefs();
                    for (auto& o : trace.obsels) {
                        state->apply(o);
                        state->trace.obsels.push_back(o);
                    }
                    if (std::any_of(trace.obsels.begin(), trace.obsels.end(),
                                    [](const auto& o) { return o.kind == ObselKind::user; }))
                        state->answered();
                    out.push_back(Interaction(std::move(state)));
                } else {
                    d.add_file(rapport::Severity::warning, "",
                               "open trace '" + trace.id +
                                   "' no longer fits the domain; left open in the knowledge base");
                }
            }
            return out;
        });
}

std::optional<Learned> Robot::learn(Diagnostics& diagnostics) {
    return guarded(diagnostics, [&](rapport::Diagnostics& d) {
        const Impl::NotesTo to(d);
        const std::lock_guard lock(impl_->learn_mutex);
        return impl_->learn(d);
    });
}

bool Robot::reload(Diagnostics& diagnostics) {
    return guarded(diagnostics, [&](rapport::Diagnostics& d) {
        const std::lock_guard lock(impl_->learn_mutex);
        return impl_->reread(d);
    });
}

std::size_t Robot::open_contradictions(Diagnostics& diagnostics) {
    return guarded(diagnostics, [&](rapport::Diagnostics& d) -> std::size_t {
        if (!impl_->kb) {
            add(d, "", "this robot has no knowledge base (Setup::knowledge_base)");
            return 0;
        }
        const std::lock_guard lock(impl_->kb_mutex);
        return static_cast<std::size_t>(impl_->kb->stats().open_contradictions);
    });
}

std::optional<Interaction> Robot::start(const Start& start, Diagnostics& diagnostics) {
    return guarded(diagnostics, [&](rapport::Diagnostics& d) -> std::optional<Interaction> {
        const Schema& schema = *impl_->schema;
        const Activity& activity = schema.activity();
        bool ok = true;
        if (start.user.empty() || start.user.size() > max_name_bytes) {
            add(d, "",
                start.user.empty()
                    ? "empty user name"
                    : "user name longer than " + std::to_string(max_name_bytes) + " bytes");
            ok = false;
        }
        auto state = std::make_unique<Interaction::State>();
        state->robot = impl_.get();
        state->situation.assign(schema.size(), 0);
        // A profile attribute left out is unknown: decisions weigh its possible values.
        std::fill_n(state->situation.begin(), schema.profile_size(), unknown_value);
        state->refused.assign(activity.actions.size(), false);
        std::vector<bool> given(schema.size(), false);
        for (std::size_t x = 0; x < schema.profile_size(); ++x)
            given[x] = true;
        for (const auto& [name, value] : start.profile) {
            const auto x = schema.find(name);
            if (!x || !schema.is_profile(*x)) {
                add(d, "",
                    x ? "'" + name + "' is a context attribute: give it in the context"
                      : "unknown profile attribute '" + name + "'" +
                            suggestion(
                                name, schema.domain().profile,
                                [](const Attribute& a) -> std::string_view { return a.name; }));
                ok = false;
                continue;
            }
            const auto v = value_of(schema.attribute(*x), value, d);
            if (!v) {
                ok = false;
                continue;
            }
            state->situation[*x] = static_cast<std::uint8_t>(*v);
            given[*x] = true;
        }
        const auto context = state->context_values(start.context, d);
        if (!context) ok = false;
        if (context)
            for (const auto& [x, v] : *context) {
                state->situation[x] = static_cast<std::uint8_t>(v);
                given[x] = true;
            }
        std::string missing;
        for (std::size_t x = 0; x < schema.size(); ++x)
            if (!given[x]) missing += (missing.empty() ? "" : ", ") + schema.attribute(x).name;
        if (!missing.empty() && ok) {
            add(d, "", "no value for " + missing + ": give every context attribute");
            ok = false;
        }
        if (!ok) return std::nullopt;
        if (start.trace.size() > max_name_bytes) {
            add(d, "", "trace id longer than " + std::to_string(max_name_bytes) + " bytes");
            return std::nullopt;
        }
        Trace& trace = state->trace;
        trace.id = start.trace;
        trace.user = start.user;
        trace.activity = activity.name;
        for (std::size_t x = 0; x < schema.profile_size(); ++x)
            if (state->situation[x] != unknown_value)
                trace.profile.emplace_back(schema.attribute(x).name,
                                           schema.attribute(x).values[state->situation[x]]);
        state->beliefs = impl_->beliefs_of(trace.user);
        try {
            (void)engine::completions(schema, state->situation, state->beliefs);
        } catch (const engine::CompletionLimitError& e) {
            add(d, "", e.what());
            return std::nullopt;
        }
        rapport::Obsel env;
        env.kind = ObselKind::env;
        env.at = start.at.empty() ? now_iso8601() : start.at;
        for (std::size_t x = schema.profile_size(); x < schema.size(); ++x)
            env.attrs.emplace_back(schema.attribute(x).name,
                                   schema.attribute(x).values[state->situation[x]]);
        trace.obsels.push_back(std::move(env));
        state->begin_beliefs();
        // The checks ingest makes on a given time.
        for (const auto& e : validate_trace(trace, schema.domain()))
            if (e.field.starts_with("obsels[0].at")) {
                add(d, "", "at: " + e.message);
                return std::nullopt;
            }
        if (impl_->setup.durable && !impl_->open_durably(trace, d)) return std::nullopt;
        return Interaction(std::move(state));
    });
}

// ----- Interaction -----------------------------------------------------------------------

Interaction::Interaction(std::unique_ptr<State> state)
    : state_(std::move(state)) {}
Interaction::~Interaction() = default;
Interaction::Interaction(Interaction&&) noexcept = default;
Interaction& Interaction::operator=(Interaction&&) noexcept = default;

std::optional<Decision> Interaction::decide(const std::string& phase, Diagnostics& diagnostics) {
    return decide(Ask{phase, std::nullopt}, diagnostics);
}

std::optional<Decision> Interaction::decide(const Ask& ask, Diagnostics& diagnostics) {
    return guarded(diagnostics, [&](rapport::Diagnostics& d) { return state_->decide(ask, d); });
}

std::string Interaction::next_phase() const {
    const auto phase = state_->next_phase();
    return phase ? state_->activity().phases[*phase].name : std::string();
}

bool Interaction::record(const Obsel& obsel, Diagnostics& diagnostics) {
    return guarded(diagnostics, [&](rapport::Diagnostics& d) { return state_->record(obsel, d); });
}

bool Interaction::accept(const Decision& decision, Diagnostics& diagnostics) {
    if (decision.action.empty()) {
        return guarded(diagnostics, [&](rapport::Diagnostics& d) {
            add(d, "",
                "the decision has no action to accept (every action of phase '" + decision.phase +
                    "' is forbidden or refused)");
            return false;
        });
    }
    return act(decision.action, diagnostics);
}

bool Interaction::act(const std::string& action, Diagnostics& diagnostics) {
    Obsel o;
    o.kind = "robot";
    o.action = action;
    return record(o, diagnostics);
}

bool Interaction::answer(const std::string& feedback, Diagnostics& diagnostics) {
    Obsel o;
    o.kind = "user";
    o.feedback = feedback;
    return record(o, diagnostics);
}

bool Interaction::observe(const Values& context, Diagnostics& diagnostics) {
    if (context.empty()) return true;
    Obsel o;
    o.kind = "env";
    o.attrs = context;
    return record(o, diagnostics);
}

std::optional<Ended> Interaction::end(Diagnostics& diagnostics) {
    return guarded(diagnostics, [&](rapport::Diagnostics& d) {
        const Robot::Impl::NotesTo to(d);
        return state_->end(d);
    });
}

const std::string& Interaction::user() const {
    return state_->trace.user;
}

const std::string& Interaction::id() const {
    return state_->trace.id;
}

std::size_t Interaction::obsels() const {
    return state_->trace.obsels.size();
}

std::pair<std::size_t, std::size_t> Interaction::answers() const {
    return {state_->answers, state_->negative_answers};
}

Values Interaction::context() const {
    Values out;
    const Schema& schema = state_->schema();
    for (std::size_t x = schema.profile_size(); x < schema.size(); ++x)
        out[schema.attribute(x).name] = schema.attribute(x).values[state_->situation[x]];
    return out;
}

} // namespace rapport::robot

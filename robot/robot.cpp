#include "rapport/robot.hpp"

#include "engine/planner.hpp"
#include "grammar/printer.hpp"
#include "grammar/reader.hpp"
#include "kb/knowledge_base.hpp"
#include "learn/learner.hpp"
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
#include <new>
#include <string_view>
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
    RuleBase hand;  // the hand-written rule files, merged
    RuleBase rules; // hand and learned: what decisions are made with
    std::unique_ptr<kb::KnowledgeBase> kb;
    std::optional<learn::Algorithm> algorithm;
    rapport::Diagnostics* notes = nullptr; // where notices go during a call

    // Sends the notices of one call to its diagnostics while it runs.
    struct NotesTo {
        NotesTo(Impl& impl, rapport::Diagnostics& d)
            : impl_(impl) {
            impl_.notes = &d;
        }
        ~NotesTo() { impl_.notes = nullptr; }
        Impl& impl_;
    };

    void notice(const std::string& text) {
        if (notes) notes->add_file(rapport::Severity::note, "", text);
    }

    // Reads a rule file into `into`; false with diagnostics when it has errors.
    bool read(const std::string& path, std::optional<RuleBase>& into, rapport::Diagnostics& d) {
        const auto file = grammar::load_source(path, d);
        auto rules = file ? grammar::read_rules(*file, *domain, d) : std::nullopt;
        if (!rules) return false;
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
    bool reload(rapport::Diagnostics& d) {
        std::optional<RuleBase> merged = hand;
        if (!setup.learned_rules.empty() && fs::exists(setup.learned_rules) &&
            !read(setup.learned_rules, merged, d))
            return false;
        rules = std::move(*merged);
        return true;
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
        const auto result = learn::learn_rule_file(*kb, *domain, request, d);
        if (result.refusal != learn::Refusal::none) return std::nullopt;
        if (!reload(d)) return std::nullopt;
        const auto& r = result.report;
        return Learned{learn::algorithm_name(r.algorithm), r.consumed, r.written, r.changes,
                       r.new_contradictions};
    }
};

struct Interaction::State {
    Robot::Impl* robot = nullptr;
    Trace trace;
    Situation situation;             // profile values, then the current context (Schema order)
    std::vector<bool> refused;       // per action of the activity
    std::optional<std::size_t> last; // the robot's action when it is the latest obsel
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

    std::optional<Decision> decide(const std::string& phase_name, rapport::Diagnostics& d) {
        if (!open(d)) return std::nullopt;
        const auto phase = activity().phase_index(phase_name);
        if (!phase) {
            add(d, "",
                "unknown phase '" + phase_name + "' of activity '" + activity().name + "'" +
                    suggestion(phase_name, activity().phases,
                               [](const Phase& p) -> std::string_view { return p.name; }));
            return std::nullopt;
        }
        // The phase in the context as it is now, not as plan_situation would predict it.
        const auto plan = engine::plan_phase(schema(), robot->rules, situation, *phase,
                                             engine::Combine::most_specific, default_discount);
        std::vector<std::size_t> open_actions; // allowed and not refused, by index in plan
        double best = -std::numeric_limits<double>::infinity();
        for (std::size_t k = 0; k < plan.actions.size(); ++k)
            if (plan.actions[k].valid && !refused[plan.actions[k].action]) {
                open_actions.push_back(k);
                best = std::max(best, plan.q[k]);
            }
        Decision decision;
        decision.phase = phase_name;
        if (open_actions.empty()) return decision;
        // The planner's tolerance for ties; the first tie in declaration order is chosen.
        for (const std::size_t k : open_actions)
            if (plan.q[k] >= best - 1e-9 * (1 + std::abs(best)))
                decision.ties.push_back(activity().actions[plan.actions[k].action].name);
        for (const std::size_t k : open_actions) {
            const auto& a = plan.actions[k];
            Option option{activity().actions[a.action].name, a.reward, plan.q[k], rule_of(a)};
            if (option.action != decision.ties.front()) {
                decision.alternatives.push_back(std::move(option));
                continue;
            }
            decision.action = option.action;
            decision.reward = option.reward;
            decision.value = option.value;
            decision.rule = option.rule;
        }
        std::stable_sort(decision.alternatives.begin(), decision.alternatives.end(),
                         [](const Option& x, const Option& y) { return x.value > y.value; });
        return decision;
    }

    bool act(const std::string& name, rapport::Diagnostics& d) {
        if (!open(d)) return false;
        const auto action = activity().action_index(name);
        if (!action) {
            add(d, "",
                "unknown action '" + name + "' of activity '" + activity().name + "'" +
                    suggestion(name, activity().actions,
                               [](const Action& a) -> std::string_view { return a.name; }));
            return false;
        }
        Obsel o;
        o.kind = ObselKind::robot;
        o.at = now_iso8601();
        o.action = name;
        trace.obsels.push_back(std::move(o));
        last = *action;
        return true;
    }

    bool answer(const std::string& name, rapport::Diagnostics& d) {
        if (!open(d)) return false;
        const Domain& domain = schema().domain();
        const auto feedback = domain.feedback_index(name);
        if (!feedback) {
            add(d, "",
                "unknown feedback '" + name + "'" +
                    suggestion(name, domain.feedback,
                               [](const FeedbackValue& f) -> std::string_view { return f.name; }));
            return false;
        }
        const bool after_action =
            std::any_of(trace.obsels.begin(), trace.obsels.end(),
                        [](const Obsel& o) { return o.kind == ObselKind::robot; });
        if (!after_action) {
            add(d, "", "an answer must follow an action of the robot; record the action first");
            return false;
        }
        Obsel o;
        o.kind = ObselKind::user;
        o.at = now_iso8601();
        o.feedback = name;
        trace.obsels.push_back(std::move(o));
        // An answer directly after an action is its feedback: a negative one refuses it.
        if (last) refused[*last] = domain.feedback[*feedback].value < 0;
        last.reset();
        return true;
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

    bool observe(const Values& values, rapport::Diagnostics& d) {
        if (!open(d)) return false;
        const auto changes = context_values(values, d);
        if (!changes) return false;
        if (changes->empty()) return true;
        Obsel o;
        o.kind = ObselKind::env;
        o.at = now_iso8601();
        for (const auto& [x, v] : *changes) {
            situation[x] = static_cast<std::uint8_t>(v);
            o.attrs.emplace_back(schema().attribute(x).name, schema().attribute(x).values[v]);
        }
        trace.obsels.push_back(std::move(o));
        last.reset();
        return true;
    }

    std::optional<Ended> end(rapport::Diagnostics& d) {
        if (!open(d)) return std::nullopt;
        const Domain& domain = *robot->domain;
        Ended ended_as;
        if (robot->kb) {
            // The id: the user and when the interaction started; another suffix if taken.
            const std::string base =
                (trace.user.size() <= 200 ? trace.user + "@" : "") + trace.obsels.front().at;
            kb::Transaction t(robot->kb->database());
            for (int n = 1;; ++n) {
                trace.id = n == 1 ? base : base + "#" + std::to_string(n);
                const auto errors = validate_trace(trace, domain);
                if (!errors.empty()) { // not expected: every obsel was checked when recorded
                    for (const auto& e : errors)
                        add(d, "", "the interaction's trace: " + e.field + ": " + e.message);
                    return std::nullopt;
                }
                const auto rewards = extract_feedback_rewards(trace, domain);
                if (robot->kb->add_trace(trace, rewards, domain) != kb::AddOutcome::conflict) {
                    ended_as.feedback_rewards = rewards.size();
                    break;
                }
            }
            t.commit();
            ended_as.trace = trace.id;
        } else {
            ended_as.feedback_rewards = extract_feedback_rewards(trace, domain).size();
        }
        ended = true;
        // Stored: a failure to learn now no longer concerns the interaction (its diagnostics
        // say why; Robot::learn tries again).
        if (robot->setup.learning == Learning::after_each_interaction &&
            !robot->setup.learned_rules.empty()) {
            try {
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
            Impl* raw = impl.get();
            kb::Notices notices{
                [raw, path = setup.knowledge_base](int from, int to) {
                    raw->notice("upgrading the knowledge base " + path + " from schema " +
                                std::to_string(from) + " to " + std::to_string(to) + " (once)");
                },
                [raw](const std::string& path, int timeout_ms) {
                    raw->notice(path + " is locked by another writer; waiting for it (up to " +
                                std::to_string(timeout_ms / 1000) + " s)");
                }};
            const Impl::NotesTo to(*impl, d);
            impl->kb = std::make_unique<kb::KnowledgeBase>(setup.knowledge_base,
                                                           kb::OpenMode::create, notices);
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

std::optional<Learned> Robot::learn(Diagnostics& diagnostics) {
    return guarded(diagnostics, [&](rapport::Diagnostics& d) {
        const Impl::NotesTo to(*impl_, d);
        return impl_->learn(d);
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
        state->refused.assign(activity.actions.size(), false);
        std::vector<bool> given(schema.size(), false);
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
            add(d, "", "no value for " + missing + ": give every profile and context attribute");
            ok = false;
        }
        if (!ok) return std::nullopt;
        Trace& trace = state->trace;
        trace.user = start.user;
        trace.activity = activity.name;
        for (std::size_t x = 0; x < schema.profile_size(); ++x)
            trace.profile.emplace_back(schema.attribute(x).name,
                                       schema.attribute(x).values[state->situation[x]]);
        Obsel env;
        env.kind = ObselKind::env;
        env.at = now_iso8601();
        for (std::size_t x = schema.profile_size(); x < schema.size(); ++x)
            env.attrs.emplace_back(schema.attribute(x).name,
                                   schema.attribute(x).values[state->situation[x]]);
        trace.obsels.push_back(std::move(env));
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
    return guarded(diagnostics, [&](rapport::Diagnostics& d) { return state_->decide(phase, d); });
}

bool Interaction::accept(const Decision& decision, Diagnostics& diagnostics) {
    return guarded(diagnostics, [&](rapport::Diagnostics& d) {
        if (decision.action.empty()) {
            add(d, "",
                "the decision has no action to accept (every action of phase '" + decision.phase +
                    "' is forbidden or refused)");
            return false;
        }
        return state_->act(decision.action, d);
    });
}

bool Interaction::act(const std::string& action, Diagnostics& diagnostics) {
    return guarded(diagnostics, [&](rapport::Diagnostics& d) { return state_->act(action, d); });
}

bool Interaction::answer(const std::string& feedback, Diagnostics& diagnostics) {
    return guarded(diagnostics,
                   [&](rapport::Diagnostics& d) { return state_->answer(feedback, d); });
}

bool Interaction::observe(const Values& context, Diagnostics& diagnostics) {
    return guarded(diagnostics,
                   [&](rapport::Diagnostics& d) { return state_->observe(context, d); });
}

std::optional<Ended> Interaction::end(Diagnostics& diagnostics) {
    return guarded(diagnostics, [&](rapport::Diagnostics& d) {
        const Robot::Impl::NotesTo to(*state_->robot, d);
        return state_->end(d);
    });
}

const std::string& Interaction::user() const {
    return state_->trace.user;
}

Values Interaction::context() const {
    Values out;
    const Schema& schema = state_->schema();
    for (std::size_t x = schema.profile_size(); x < schema.size(); ++x)
        out[schema.attribute(x).name] = schema.attribute(x).values[state_->situation[x]];
    return out;
}

} // namespace rapport::robot

// `rapport review`: the expert's console for the contradictions a learner found (the set EC of
// paper §VI): see both sides, the traces behind them, and resolve them one by one.
#include "apps/cli.hpp"

#include "grammar/printer.hpp"
#include "kb/knowledge_base.hpp"
#include "rules/error.hpp"
#include "rules/printable.hpp"
#include "rules/suggest.hpp"

#include <editline/readline.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <bit>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <unistd.h>

namespace rapport::cli {

namespace {

const std::vector<std::string> commands = {
    "help",      "list",      "divided",       "show",    "next",
    "traces",    "keep-rule", "keep-feedback", "split",   "missing-attribute",
    "exception", "skip",      "undo",          "history", "quit"};

std::string default_reviewer() {
    if (const char* u = std::getenv("USER"); u && *u) return u;
    if (const char* l = std::getenv("LOGNAME"); l && *l) return l;
    return "unknown";
}

std::string join(const std::vector<std::pair<std::string, std::string>>& pairs) {
    std::string s;
    for (const auto& [k, v] : pairs)
        s += (s.empty() ? "" : " ") + printable(k) + "=" + printable(v);
    return s;
}

// The rule as its rule file had it, from the record alone (no domain needed), as
// grammar::print_statement prints it: `a = v` for one value, `a != v` for all but one of three
// or more, else `a in {v, w}`.
std::string print_rule(const kb::LearnedRule& rule) {
    std::string s = "reward " + rule.action;
    const char* before = " when ";
    for (const auto& t : rule.condition) {
        s += before + t.attribute;
        before = " and ";
        const std::size_t n = t.allowed.size() + t.excluded.size();
        if (t.allowed.size() == 1) {
            s += " = " + t.allowed.front();
        } else if (t.excluded.size() == 1 && (t.allowed.empty() || n >= 3)) {
            s += " != " + t.excluded.front();
        } else {
            s += " in {";
            for (std::size_t k = 0; k < t.allowed.size(); ++k)
                s += (k ? ", " : "") + t.allowed[k];
            s += '}';
        }
    }
    return s + " => " + grammar::format_number(rule.value);
}

nlohmann::ordered_json json_of(const kb::ContradictionRecord& c) {
    nlohmann::ordered_json j;
    j["id"] = c.id;
    j["status"] = kb::status_name(c.status);
    j["activity"] = c.activity;
    j["action"] = c.rule.action;
    j["rule"] = print_rule(c.rule);
    j["support"] = c.support;
    j["rule_file"] = c.rule_file;
    j["found_at"] = c.found_at;
    nlohmann::ordered_json fr;
    fr["profile"] = nlohmann::ordered_json::object();
    for (const auto& [k, v] : c.profile)
        fr["profile"][k] = v;
    fr["context"] = nlohmann::ordered_json::object();
    for (const auto& [k, v] : c.context)
        fr["context"][k] = v;
    fr["feedback"] = c.feedback;
    fr["value"] = c.value;
    fr["trace"] = c.trace;
    j["feedback"] = fr;
    if (c.status == kb::Status::resolved) {
        j["resolution"] = kb::resolution_name(*c.resolution);
        if (!c.argument.empty()) j["argument"] = c.argument;
        j["reviewer"] = c.reviewer;
        j["at"] = c.resolved_at;
        j["note"] = c.note;
    }
    return j;
}

// Everything from the knowledge base goes through printable(): a KB is a file anyone can write.
std::string one_line(const kb::ContradictionRecord& c) {
    return "#" + std::to_string(c.id) + "  " + kb::status_name(c.status) +
           (c.status == kb::Status::resolved
                ? " (" + std::string(kb::resolution_name(*c.resolution)) + ")"
                : "") +
           "  " + printable(print_rule(c.rule)) + "  <>  " + grammar::format_number(c.value) +
           " (" + printable(c.feedback) + ") in " + printable(c.trace);
}

// A robust learner's file has no contradictions: its divided evidence is what to review.
std::string one_line(const kb::EvidenceRecord& e) {
    return printable(e.rule) + "  " + std::to_string(e.yes) + " yes, " + std::to_string(e.no) +
           " no";
}

nlohmann::ordered_json json_of(const kb::EvidenceRecord& e) {
    nlohmann::ordered_json j;
    j["rule_file"] = e.rule_file;
    j["action"] = e.action;
    j["rule"] = e.rule;
    j["yes"] = e.yes;
    j["no"] = e.no;
    return j;
}

// The learned rule of a contradiction as a condition of its activity, or nullopt when it does
// not read against this domain (an activity, action, attribute or value it does not declare).
std::optional<Condition> rule_condition(const Domain& domain, const kb::ContradictionRecord& c) {
    const auto activity = domain.activity_index(c.activity);
    if (!activity || !domain.activities[*activity].action_index(c.rule.action)) return std::nullopt;
    return kb::condition_of(c.rule.condition, Schema(domain, *activity));
}

// The feedback rewards that support the rule: same action and direction, inside it, before the
// contradicting one.
std::vector<FeedbackReward> support(kb::KnowledgeBase& kb, const Schema& schema,
                                    const kb::ContradictionRecord& c, const Condition& rule) {
    std::vector<FeedbackReward> out;
    const auto action = schema.activity().action_index(c.rule.action);
    if (!action) return out;
    const double rule_value = c.rule.value;
    kb.for_each_feedback_reward(schema.domain(), schema.activity_index(), 0,
                                c.feedback_reward_id - 1, [&](const FeedbackReward& f) {
                                    if (f.action == *action && rule.matches(f.situation) &&
                                        (f.value >= 0) == (rule_value >= 0))
                                        out.push_back(f);
                                });
    return out;
}

// The contradicting feedback's situation, attribute by attribute, as the knowledge base has it.
std::map<std::string, std::string> feedback_situation(const kb::ContradictionRecord& c) {
    std::map<std::string, std::string> given;
    for (const auto& [k, v] : c.profile)
        given[k] = v;
    for (const auto& [k, v] : c.context)
        given[k] = v;
    return given;
}

// The values attribute i takes in the rule's support.
std::set<std::string> values_in(const Schema& schema, std::size_t i,
                                const std::vector<FeedbackReward>& backing) {
    std::set<std::string> seen;
    for (const auto& f : backing)
        seen.insert(schema.attribute(i).values[f.situation[i]]);
    return seen;
}

// What `show` marks with `!`: the supporting feedback had other values of attribute i than the
// contradicting one, so the attribute may explain the opposite answer.
bool differs(const Schema& schema, std::size_t i, const std::vector<FeedbackReward>& backing,
             const std::string& feedback_value) {
    const auto seen = values_in(schema, i, backing);
    return !seen.empty() && (seen.size() > 1 || *seen.begin() != feedback_value);
}

// The users whose answers contradict the rule of `c`: the users of the traces of every
// contradiction of the same rule (action and condition) of its rule file, open or resolved.
std::set<std::string> contradicting_users(kb::KnowledgeBase& kb, const kb::ContradictionRecord& c) {
    std::set<std::string> users;
    for (const auto& other : kb.contradictions(c.rule_file))
        if (other.rule.action == c.rule.action && other.rule.condition == c.rule.condition)
            if (const auto t = kb.trace(other.trace)) users.insert(t->user);
    return users;
}

// The one user whose answers make every contradiction of the rule of `c`, if there is one.
std::optional<std::string> only_user(kb::KnowledgeBase& kb, const kb::ContradictionRecord& c) {
    const auto users = contradicting_users(kb, c);
    if (users.size() != 1 || users.begin()->empty()) return std::nullopt;
    return *users.begin();
}

// Why a resolution of contradiction `c` must not be recorded, or nullopt when it may be. The
// console and `review --resolve` both ask this, so they accept and refuse the same resolutions
// in the same words. A split must name an attribute of the contradiction's activity (profile or
// context) that can explain the difference between the rule's support and the feedback:
// - not one the rule fixes to a single value: the support and the feedback share it, and learn
//   would change nothing (the direct learner splits the rule's values on it, the generalised
//   one makes it important: neither has anything to do);
// - one `show` marks with `!`: some feedback reward behind the rule had another value of it.
//   A rule with no feedback behind it (written by hand) can be split on any attribute it
//   leaves open: the expert's judgement is all there is.
std::optional<std::string> refusal(kb::KnowledgeBase& kb, const Domain& domain,
                                   const kb::ContradictionRecord& c, kb::Resolution resolution,
                                   const std::string& argument) {
    if (resolution == kb::Resolution::missing_attribute) {
        if (argument.find_first_not_of(" \t") == std::string::npos)
            return "missing-attribute needs a description of what the domain lacks";
        return std::nullopt;
    }
    if (resolution == kb::Resolution::exception) {
        // One user's answers against a rule the others' support: that user's own rule. When
        // others contradict it too, the rule itself is in question.
        const auto users = contradicting_users(kb, c);
        if (users.size() == 1 && !users.begin()->empty()) return std::nullopt;
        std::string names;
        for (const auto& u : users)
            names += (names.empty() ? "" : ", ") + (u.empty() ? "(no user)" : printable(u));
        return "exception: the answers that contradict this rule come from " +
               std::to_string(users.size()) + " users (" + names +
               "), not one; it is no single user's exception";
    }
    if (resolution != kb::Resolution::split) return std::nullopt;
    if (argument.empty()) return "split needs an attribute: split ATTRIBUTE [NOTE]";
    const auto activity = domain.activity_index(c.activity);
    if (!activity)
        return "split: #" + std::to_string(c.id) + " is a contradiction of activity '" +
               printable(c.activity) + "', which the domain does not declare";
    const Schema schema(domain, *activity);
    const auto i = schema.find(argument);
    if (!i) {
        for (const auto& other : domain.activities)
            for (const auto& a : other.context)
                if (a.name == argument)
                    return "split: '" + printable(argument) + "' is a context attribute of " +
                           "activity '" + other.name + "', not of '" + printable(c.activity) + "'";
        std::vector<std::string_view> names;
        for (std::size_t k = 0; k < schema.size(); ++k)
            names.push_back(schema.attribute(k).name);
        return "split: unknown attribute '" + printable(argument) + "'" +
               did_you_mean(argument, names);
    }
    const auto rule = rule_condition(domain, c);
    if (!rule)
        return "split: the rule of #" + std::to_string(c.id) +
               " does not read against this domain; give the domain its rule file was learned "
               "with";
    if (std::popcount(rule->mask(*i)) <= 1)
        return "split " + argument + ": the rule already fixes " + argument +
               " to the feedback's value; it cannot explain the difference";
    const auto backing = support(kb, schema, c, *rule);
    const std::string given = feedback_situation(c)[argument];
    if (!backing.empty() && !differs(schema, *i, backing, given))
        return "split " + argument + ": every feedback reward behind the rule has " + argument +
               " = " + printable(given) + ", as the contradicting one does; it cannot explain " +
               "the difference (show marks with ! the attributes that can)";
    return std::nullopt;
}

// SQLite's primary result codes for a database another connection holds (sqlite3.h; the kb
// library keeps SQLite to itself).
bool is_locked(const kb::DatabaseError& e) {
    constexpr int sqlite_busy = 5, sqlite_locked = 6;
    return (e.code() & 0xFF) == sqlite_busy || (e.code() & 0xFF) == sqlite_locked;
}

class Console {
public:
    Console(kb::KnowledgeBase& kb, std::string kb_path, const Domain& domain, const RuleBase& rules,
            std::string rule_file, std::string reviewer)
        : kb_(kb)
        , kb_path_(std::move(kb_path))
        , domain_(domain)
        , schema_(domain, rules.activity)
        , rule_file_(std::move(rule_file))
        , reviewer_(std::move(reviewer)) {}

    std::vector<kb::ContradictionRecord> all() { return kb_.contradictions(rule_file_); }

    void summary() {
        std::map<std::string, std::pair<std::size_t, const kb::ContradictionRecord*>> per_action;
        const auto list = all();
        std::size_t open = 0;
        for (const auto& c : list) {
            if (c.status != kb::Status::open) continue;
            ++open;
            auto& [n, oldest] = per_action[c.rule.action];
            ++n;
            if (!oldest) oldest = &c;
        }
        std::printf("%zu open contradiction%s, %zu resolved, in %s\n", open, open == 1 ? "" : "s",
                    list.size() - open, printable(rule_file_).c_str());
        std::vector<std::pair<std::string, std::pair<std::size_t, const kb::ContradictionRecord*>>>
            rows(per_action.begin(), per_action.end());
        std::sort(rows.begin(), rows.end(), [](const auto& a, const auto& b) {
            return a.second.second->id < b.second.second->id;
        });
        for (const auto& [action, info] : rows)
            std::printf("  %-28s %3zu open, oldest #%lld (%s)\n", printable(action).c_str(),
                        info.first, static_cast<long long>(info.second->id),
                        printable(info.second->found_at).c_str());
        if (open > 0) std::printf("Type 'next' for the oldest, 'help' for the commands.\n");
        const auto divided = kb_.divided_evidence(rule_file_);
        if (!divided.empty())
            std::printf("%zu learned rule%s with divided evidence; 'divided' lists them, the most "
                        "divided first.\n",
                        divided.size(), divided.size() == 1 ? "" : "s");
    }

    void list_divided() {
        const auto divided = kb_.divided_evidence(rule_file_);
        for (const auto& e : divided)
            std::printf("%s\n", one_line(e).c_str());
        if (divided.empty()) std::printf("no learned rule with divided evidence\n");
    }

    // Runs one command line; false to quit.
    bool execute(const std::string& line) {
        std::istringstream in(line);
        std::string command;
        in >> command;
        std::string rest;
        std::getline(in, rest);
        rest.erase(0, rest.find_first_not_of(" \t"));
        if (command.empty()) return true;
        if (command == "quit" || command == "exit") return false;
        if (command == "help")
            help();
        else if (command == "divided")
            list_divided();
        else if (command == "list")
            list(rest);
        else if (command == "show")
            show(parse_id(rest));
        else if (command == "next")
            next();
        else if (command == "traces")
            traces(rest.empty() ? current_ : parse_id(rest));
        else if (command == "keep-rule" || command == "keep-feedback" || command == "skip")
            resolve(*kb::resolution_named(command), "", rest);
        else if (command == "split")
            split(rest);
        else if (command == "missing-attribute")
            resolve(kb::Resolution::missing_attribute, rest, "");
        else if (command == "exception")
            exception(rest);
        else if (command == "undo")
            undo();
        else if (command == "history")
            history();
        else {
            std::vector<std::string_view> names(commands.begin(), commands.end());
            std::printf("unknown command '%s'%s; 'help' lists them\n", printable(command).c_str(),
                        did_you_mean(command, names).c_str());
        }
        return true;
    }

    // For tab completion.
    std::vector<std::string> completions(const std::string& line_so_far) {
        std::istringstream in(line_so_far);
        std::vector<std::string> words;
        for (std::string w; in >> w;)
            words.push_back(w);
        const bool new_word = line_so_far.empty() || line_so_far.back() == ' ';
        if (words.empty() || (words.size() == 1 && !new_word)) return commands;
        const std::string& command = words.front();
        std::vector<std::string> out;
        if (command == "show" || command == "traces")
            for (const auto& c : all())
                out.push_back(std::to_string(c.id));
        if (command == "split")
            for (std::size_t i = 0; i < schema_.size(); ++i)
                out.push_back(schema_.attribute(i).name);
        if (command == "list")
            for (const auto& a : schema_.activity().actions)
                out.push_back(a.name);
        return out;
    }

private:
    std::optional<std::int64_t> parse_id(const std::string& text) {
        std::string t = text;
        if (!t.empty() && t[0] == '#') t.erase(0, 1);
        char* end = nullptr;
        const long long id = std::strtoll(t.c_str(), &end, 10);
        if (t.empty() || (end && *end != '\0' && *end != ' ')) {
            std::printf("expected a contradiction id, found '%s'\n", printable(text).c_str());
            return std::nullopt;
        }
        return id;
    }

    void help() {
        std::printf(
            "list [ACTION]          the contradictions (of one action)\n"
            "divided                the learned rules whose answers disagree, most divided "
            "first\n"
            "show N, next           one contradiction, side by side; next: the oldest open one\n"
            "                       not shown yet in this session\n"
            "traces [N]             the traces behind both sides, obsel by obsel\n"
            "keep-rule [NOTE]       the feedback is noise: it no longer counts\n"
            "keep-feedback [NOTE]   the learned rule was wrong: it is dropped, the feedback "
            "counts\n"
            "split ATTRIBUTE [NOTE] the attribute explains the difference: it becomes important\n"
            "missing-attribute TEXT the domain lacks an attribute: kept as a suggestion\n"
            "exception [NOTE]       only one user's answers contradict the rule: they become\n"
            "                       that user's own rule, and the group does not learn from\n"
            "                       them (every open contradiction of the rule by that user)\n"
            "skip [NOTE]            reviewed, nothing to change\n"
            "undo                   take back the last resolution of this session\n"
            "history                the resolutions so far\n"
            "quit\n"
            "Resolutions apply to the contradiction shown last and take effect the next time\n"
            "rapport learn runs on the rule file.\n");
    }

    void list(const std::string& action) {
        std::size_t n = 0;
        for (const auto& c : all()) {
            if (!action.empty() && c.rule.action != action) continue;
            std::printf("%s\n", one_line(c).c_str());
            ++n;
        }
        if (n == 0)
            std::printf(action.empty() ? "no contradictions\n"
                                       : "no contradictions for that action\n");
    }

    void show(std::optional<std::int64_t> id) {
        if (!id) return;
        const auto c = kb_.contradiction(*id);
        if (!c || c->rule_file != rule_file_) {
            std::printf("no contradiction #%lld in this rule file\n", static_cast<long long>(*id));
            return;
        }
        current_ = *id;
        shown_.insert(*id);
        std::printf("#%lld  %s  found %s\n", static_cast<long long>(c->id),
                    kb::status_name(c->status), printable(c->found_at).c_str());
        if (c->status == kb::Status::resolved)
            std::printf("resolved: %s%s by %s at %s%s\n", kb::resolution_name(*c->resolution),
                        c->argument.empty() ? "" : (" " + printable(c->argument)).c_str(),
                        printable(c->reviewer).c_str(), printable(c->resolved_at).c_str(),
                        c->note.empty() ? "" : (": " + printable(c->note)).c_str());
        const auto rule = rule_condition(domain_, *c);
        const double rule_value = c->rule.value;
        const auto backing =
            rule ? support(kb_, schema_, *c, *rule) : std::vector<FeedbackReward>{};
        std::printf("  %-12s %-26s %-18s %s\n", "", "learned rule", "feedback reward",
                    "its support");
        const std::string action = printable(c->rule.action);
        std::printf("  %-12s %-26s %-18s\n", "action", action.c_str(), action.c_str());
        auto given = feedback_situation(*c);
        for (std::size_t i = 0; i < schema_.size(); ++i) {
            const Attribute& a = schema_.attribute(i);
            std::string in_rule = "*";
            if (rule && !rule->is_any(schema_, i)) {
                in_rule.clear();
                for (std::size_t v = 0; v < a.values.size(); ++v)
                    if (rule->allows(i, v)) in_rule += (in_rule.empty() ? "" : ",") + a.values[v];
            }
            std::string support_values;
            for (const auto& v : values_in(schema_, i, backing))
                support_values += (support_values.empty() ? "" : ",") + v;
            std::printf("%s %-12s %-26s %-18s %s\n",
                        differs(schema_, i, backing, given[a.name]) ? "!" : " ", a.name.c_str(),
                        in_rule.c_str(), printable(given[a.name]).c_str(), support_values.c_str());
        }
        std::printf(
            "  %-12s %-26s %-18s\n", "value",
            (grammar::format_number(rule_value) + ", " + std::to_string(c->support) + " supporting")
                .c_str(),
            (grammar::format_number(c->value) + " (" + printable(c->feedback) + ")").c_str());
        std::printf("  %-12s %-26s %-18s\n", "trace", "", printable(c->trace).c_str());
        std::printf("(! marks attributes where the supporting feedback differs from the "
                    "contradicting one)\n");
        if (const auto user = only_user(kb_, *c)) {
            std::size_t n = 0;
            for (const auto& other : all())
                n += other.rule.action == c->rule.action &&
                     other.rule.condition == c->rule.condition;
            std::printf("only %s's answers contradict this rule (%zu contradiction%s): "
                        "'exception' keeps them as %s's own rule\n",
                        printable(*user).c_str(), n, n == 1 ? "" : "s", printable(*user).c_str());
        }
    }

    // The oldest open contradiction not shown yet in this session (whatever `show N` jumped
    // to); once every open one has been shown, the oldest open one but the current, so what
    // was passed over comes round again.
    void next() {
        std::optional<std::int64_t> again;
        for (const auto& c : all()) {
            if (c.status != kb::Status::open) continue;
            if (!shown_.contains(c.id)) {
                show(c.id);
                return;
            }
            if (!again && c.id != current_) again = c.id;
        }
        if (again) {
            show(*again);
            return;
        }
        std::printf("no other open contradiction\n");
    }

    void print_trace(const std::string& name) {
        const auto t = kb_.trace(name);
        if (!t) return;
        std::printf("trace %s  user %s  %s\n", printable(t->id).c_str(), printable(t->user).c_str(),
                    join(t->profile).c_str());
        for (const auto& o : t->obsels) {
            const std::string when = o.at.empty() ? "" : printable(o.at) + "  ";
            if (o.kind == ObselKind::env)
                std::printf("    %senv    %s\n", when.c_str(), join(o.attrs).c_str());
            if (o.kind == ObselKind::robot)
                std::printf("    %srobot  %s\n", when.c_str(), printable(o.action).c_str());
            if (o.kind == ObselKind::user)
                std::printf("    %suser   %s\n", when.c_str(), printable(o.feedback).c_str());
        }
    }

    void traces(std::optional<std::int64_t> id) {
        if (!id) {
            std::printf("show a contradiction first, or give its id\n");
            return;
        }
        const auto c = kb_.contradiction(*id);
        if (!c) {
            std::printf("no contradiction #%lld\n", static_cast<long long>(*id));
            return;
        }
        std::printf("the contradicting feedback:\n");
        print_trace(c->trace);
        const auto rule = rule_condition(domain_, *c);
        const auto backing =
            rule ? support(kb_, schema_, *c, *rule) : std::vector<FeedbackReward>{};
        std::set<std::string> shown;
        std::printf("the rule's support (%zu feedback rewards):\n", backing.size());
        for (const auto& f : backing) {
            if (shown.size() == 3) {
                std::printf("    ... and more\n");
                break;
            }
            if (shown.insert(f.trace).second) print_trace(f.trace);
        }
    }

    // The contradiction shown last, or nullopt with why there is none printed.
    std::optional<kb::ContradictionRecord> shown_contradiction() {
        if (!current_) {
            std::printf("show a contradiction first (show N, next)\n");
            return std::nullopt;
        }
        auto c = kb_.contradiction(*current_);
        if (!c) std::printf("no contradiction #%lld\n", static_cast<long long>(*current_));
        return c;
    }

    void resolve(kb::Resolution resolution, const std::string& argument, const std::string& note) {
        const auto before = shown_contradiction();
        if (!before) return;
        if (const auto why = refusal(kb_, domain_, *before, resolution, argument)) {
            std::printf("%s\n", why->c_str());
            return;
        }
        kb::ResolveOutcome outcome;
        try {
            outcome = kb_.resolve(*current_, resolution, argument, reviewer_, note);
        } catch (const kb::DatabaseError& e) {
            // Another writer (a learn, an ingest) held the file past the busy timeout: the
            // session goes on and the same command can be given again.
            if (!is_locked(e)) throw;
            std::printf("%s is locked by another writer; the resolution was not recorded: try "
                        "again\n",
                        printable(kb_path_).c_str());
            return;
        }
        const auto c = kb_.contradiction(*current_);
        if (outcome == kb::ResolveOutcome::resolved) {
            undo_.push_back({*current_, c->resolved_at});
            std::printf("#%lld resolved: %s%s, by %s\n", static_cast<long long>(*current_),
                        kb::resolution_name(resolution),
                        argument.empty() ? "" : (" " + printable(argument)).c_str(),
                        printable(reviewer_).c_str());
        } else {
            std::printf("#%lld was already resolved by %s at %s (%s); nothing changed\n",
                        static_cast<long long>(*current_), printable(c->reviewer).c_str(),
                        printable(c->resolved_at).c_str(), kb::resolution_name(*c->resolution));
        }
    }

    // The shown contradiction and every other open one of its rule by the same user: each
    // kept as that user's exception.
    void exception(const std::string& note) {
        const auto shown = shown_contradiction();
        if (!shown) return;
        const auto user = only_user(kb_, *shown);
        resolve(kb::Resolution::exception, user.value_or(""), note);
        if (!user) return;
        const std::int64_t first = *current_;
        for (const auto& other : all())
            if (other.id != first && other.status == kb::Status::open &&
                other.rule.action == shown->rule.action &&
                other.rule.condition == shown->rule.condition) {
                current_ = other.id;
                resolve(kb::Resolution::exception, *user, note);
            }
        current_ = first;
    }

    void split(const std::string& rest) {
        std::istringstream in(rest);
        std::string attribute, note;
        in >> attribute;
        std::getline(in, note);
        note.erase(0, note.find_first_not_of(" \t"));
        resolve(kb::Resolution::split, attribute, note); // refusal() checks the attribute
    }

    void undo() {
        if (undo_.empty()) {
            std::printf("nothing to undo in this session\n");
            return;
        }
        const auto [id, at] = undo_.back();
        bool undone = false;
        try {
            undone = kb_.unresolve(id, reviewer_, at);
        } catch (const kb::DatabaseError& e) {
            if (!is_locked(e)) throw;
            std::printf("%s is locked by another writer; nothing was undone: try again\n",
                        printable(kb_path_).c_str());
            return;
        }
        undo_.pop_back();
        if (undone)
            std::printf("#%lld is open again\n", static_cast<long long>(id));
        else
            std::printf("#%lld was changed by someone else since; nothing undone\n",
                        static_cast<long long>(id));
    }

    void history() {
        std::vector<kb::ContradictionRecord> done;
        for (const auto& c : all())
            if (c.status == kb::Status::resolved) done.push_back(c);
        std::sort(done.begin(), done.end(), [](const auto& a, const auto& b) {
            return a.resolved_at != b.resolved_at ? a.resolved_at < b.resolved_at : a.id < b.id;
        });
        if (done.empty()) std::printf("no resolutions yet\n");
        for (const auto& c : done)
            std::printf("#%lld  %s%s  by %s at %s%s\n", static_cast<long long>(c.id),
                        kb::resolution_name(*c.resolution),
                        c.argument.empty() ? "" : (" " + printable(c.argument)).c_str(),
                        printable(c.reviewer).c_str(), printable(c.resolved_at).c_str(),
                        c.note.empty() ? "" : (": " + printable(c.note)).c_str());
    }

    kb::KnowledgeBase& kb_;
    const std::string kb_path_;
    const Domain& domain_;
    const Schema schema_;
    const std::string rule_file_;
    const std::string reviewer_;
    std::optional<std::int64_t> current_;
    std::set<std::int64_t> shown_;                           // by show or next, in this session
    std::vector<std::pair<std::int64_t, std::string>> undo_; // (id, resolved_at) of this session
};

Console* completing = nullptr; // libedit's completion callback takes no context

char* complete_one(const char* text, int state) {
    static std::vector<std::string> matches;
    static std::size_t next = 0;
    if (state == 0) {
        matches.clear();
        next = 0;
        const std::string line(rl_line_buffer, static_cast<std::size_t>(rl_point));
        const std::string word(text);
        for (const auto& c : completing->completions(line.substr(0, line.size() - word.size())))
            if (c.starts_with(word)) matches.push_back(c);
    }
    return next < matches.size() ? strdup(matches[next++].c_str()) : nullptr;
}

char** complete(const char* text, int, int) {
    rl_attempted_completion_over = 1;
    return rl_completion_matches(text, complete_one);
}

struct Options {
    std::string kb, domain, rules, reviewer = default_reviewer(), format = "text", note;
    bool list = false, divided = false;
    std::int64_t resolve = 0;
    bool keep_rule = false, keep_feedback = false, exception = false;
    std::string split, missing;
};

// The --rules file as the knowledge base records it (by its key), shown as an absolute path;
// empty without --rules.
std::string rule_file_of(const kb::KnowledgeBase& kb, const Options& o) {
    return o.rules.empty() ? "" : kb.rule_file_path(kb.rule_file_key(o.rules));
}

// `review --resolve N ...`: the console's validation, then one resolution.
int resolve_one(const Options& o) {
    const int chosen =
        o.keep_rule + o.keep_feedback + o.exception + !o.split.empty() + !o.missing.empty();
    if (chosen != 1)
        throw UsageError("--resolve takes one of --keep-rule, --keep-feedback, --exception, "
                         "--split ATTR, --missing-attribute TEXT");
    const kb::Resolution resolution = o.keep_rule        ? kb::Resolution::keep_rule
                                      : o.keep_feedback  ? kb::Resolution::keep_feedback
                                      : o.exception      ? kb::Resolution::exception
                                      : !o.split.empty() ? kb::Resolution::split
                                                         : kb::Resolution::missing_attribute;
    std::string argument = o.split.empty() ? o.missing : o.split;
    // Whether ATTR can explain the difference depends on the domain and the learned rule, so
    // a split is checked as the console checks it, never recorded unchecked.
    if (resolution == kb::Resolution::split && (o.domain.empty() || o.rules.empty()))
        throw UsageError("--resolve N --split ATTR needs --domain and --rules, to check that "
                         "ATTR can explain the contradiction");
    std::optional<Domain> domain;
    if (resolution == kb::Resolution::split) {
        Diagnostics diagnostics;
        domain = load_domain(o.domain, diagnostics);
        print(diagnostics);
        if (!domain) return input_error;
    }
    kb::KnowledgeBase kb(o.kb, kb::OpenMode::read_write, upgrade_notice(o.kb));
    const std::string rule_file = rule_file_of(kb, o);
    const auto c = kb.contradiction(o.resolve);
    if (!c) {
        std::fprintf(stderr, "review: no contradiction #%lld\n", static_cast<long long>(o.resolve));
        return input_error;
    }
    if (!rule_file.empty() && c->rule_file != rule_file) {
        std::fprintf(stderr, "review: #%lld is a contradiction of %s, not of %s\n",
                     static_cast<long long>(o.resolve), printable(c->rule_file).c_str(),
                     printable(rule_file).c_str());
        return input_error;
    }
    static const Domain unused; // only a split depends on the domain
    if (const auto why = refusal(kb, domain ? *domain : unused, *c, resolution, argument)) {
        std::fprintf(stderr, "review: %s\n", why->c_str());
        return input_error;
    }
    if (resolution == kb::Resolution::exception) argument = *only_user(kb, *c);
    const auto outcome = kb.resolve(o.resolve, resolution, argument, o.reviewer, o.note);
    if (outcome == kb::ResolveOutcome::already_resolved) {
        const auto now = kb.contradiction(o.resolve);
        std::fprintf(stderr,
                     "review: #%lld was already resolved by %s at %s (%s); nothing changed\n",
                     static_cast<long long>(o.resolve), printable(now->reviewer).c_str(),
                     printable(now->resolved_at).c_str(), kb::resolution_name(*now->resolution));
        return input_error;
    }
    std::printf("#%lld resolved: %s%s, by %s\n", static_cast<long long>(o.resolve),
                kb::resolution_name(resolution),
                argument.empty() ? "" : (" " + printable(argument)).c_str(),
                printable(o.reviewer).c_str());
    return success;
}

int run_review(const Options& o) {
    if (o.resolve != 0) return resolve_one(o);
    kb::KnowledgeBase kb(o.kb,
                         o.list || o.divided ? kb::OpenMode::read_only : kb::OpenMode::read_write,
                         upgrade_notice(o.kb));
    const std::string rule_file = rule_file_of(kb, o);
    // --list and --divided: records as a JSON array or one line each.
    auto print_all = [&](const auto& records) {
        if (o.format != "json" && o.format != "text") throw UsageError("--format: text or json");
        if (o.format == "json") {
            nlohmann::ordered_json j = nlohmann::ordered_json::array();
            for (const auto& r : records)
                j.push_back(json_of(r));
            // The JSON library escapes C0 controls but leaves DEL and C1 raw and throws on
            // malformed UTF-8, which a knowledge base written by anything may hold.
            std::printf("%s\n",
                        terminal_safe_json(
                            j.dump(2, ' ', false, nlohmann::ordered_json::error_handler_t::replace))
                            .c_str());
        } else {
            for (const auto& r : records)
                std::printf("%s\n", one_line(r).c_str());
        }
        return success;
    };
    if (o.divided) return print_all(kb.divided_evidence(rule_file));
    if (o.list) return print_all(kb.contradictions(rule_file));
    if (o.domain.empty() || o.rules.empty())
        throw UsageError("the console needs --domain and --rules");
    Diagnostics diagnostics;
    const auto domain = load_domain(o.domain, diagnostics);
    const auto rules = domain ? load_rules(o.rules, *domain, diagnostics) : std::nullopt;
    print(diagnostics);
    if (!rules) return input_error;
    Console console(kb, o.kb, *domain, *rules, rule_file, o.reviewer);
    const bool interactive = ::isatty(0) == 1;
    console.summary();
    if (interactive) {
        completing = &console;
        rl_attempted_completion_function = complete;
        using_history();
        while (char* raw = readline("review> ")) {
            const std::string line(raw);
            std::free(raw);
            if (line.find_first_not_of(" \t") != std::string::npos) add_history(line.c_str());
            if (!console.execute(line)) break;
            std::fflush(stdout);
        }
    } else {
        // A transcript on standard input: commands one per line, no prompts.
        for (std::string line; std::getline(std::cin, line);) {
            if (!console.execute(line)) break;
            std::fflush(stdout);
        }
    }
    return success;
}

} // namespace

void add_review(CLI::App& app, int& exit_code) {
    auto* cmd =
        app.add_subcommand("review", "Review and resolve the contradictions a learner found");
    auto o = std::make_shared<Options>();
    cmd->add_option("--kb", o->kb, "The knowledge base")->required();
    cmd->add_option("--domain", o->domain, "The domain file (the console needs it)");
    cmd->add_option("--rules", o->rules, "The learned rule file whose contradictions to review");
    cmd->add_option("--reviewer", o->reviewer, "Who decides (recorded with each resolution)")
        ->capture_default_str();
    cmd->add_flag("--list", o->list, "List the contradictions (of --rules, else all) and exit");
    cmd->add_flag("--divided", o->divided,
                  "List the learned rules (of --rules, else all) whose evidence is divided, the "
                  "most divided first, and exit (robust learner)");
    cmd->add_option("--format", o->format, "With --list or --divided: text or json")
        ->capture_default_str();
    cmd->add_option("--resolve", o->resolve, "Resolve contradiction N and exit")
        ->check(whole_number(1, std::numeric_limits<std::int64_t>::max()));
    cmd->add_flag("--keep-rule", o->keep_rule, "With --resolve: the feedback is noise");
    cmd->add_flag("--keep-feedback", o->keep_feedback,
                  "With --resolve: the learned rule was wrong");
    cmd->add_flag("--exception", o->exception,
                  "With --resolve: the contradicting answers, all one user's, are that user's "
                  "own rule");
    cmd->add_option("--split", o->split,
                    "With --resolve, --domain and --rules: this attribute explains the difference "
                    "(checked as the console checks it)");
    cmd->add_option("--missing-attribute", o->missing, "With --resolve: what the domain lacks");
    cmd->add_option("--note", o->note, "With --resolve: a note kept with the decision");
    cmd->footer("Without --list or --resolve, an interactive console (line editing, history, tab "
                "completion); "
                "when standard input is not a terminal it reads commands from it and prints no "
                "prompts. Each "
                "resolution is committed when it is made and takes effect the next time rapport "
                "learn runs on "
                "the rule file.");
    cmd->callback([o, &exit_code] {
        try {
            exit_code = run_review(*o);
        } catch (const IoError& e) {
            // A database error may quote what the knowledge base holds.
            throw IoError(printable(e.what()));
        }
    });
}

} // namespace rapport::cli

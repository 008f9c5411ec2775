// `rapport policy` and `rapport explain`: the best action sequence through the phases, and
// why each action of a phase gets its reward. Both plan one situation at a time, so they
// answer on domains too large to tabulate.
#include "apps/cli.hpp"
#include "apps/situations.hpp"

#include "engine/planner.hpp"
#include "grammar/printer.hpp"
#include "rules/limits.hpp"

#include <nlohmann/json.hpp>

#include <cstdio>

namespace rapport::cli {

namespace {

constexpr std::uint64_t max_listed_situations = 1'000'000;

struct Inputs {
    std::string domain;
    std::vector<std::string> rules;
    std::string state;
    std::string combine = "specific";
    double discount = default_discount;
    std::string user; // whose rules about one user apply; empty: the group's only
};

engine::Combine combine_of(const std::string& name) {
    if (name == "specific") return engine::Combine::most_specific;
    if (name == "sum") return engine::Combine::sum;
    throw UsageError("--combine: expected specific or sum, found '" + name + "'");
}

void add_inputs(CLI::App* cmd, Inputs& in) {
    cmd->add_option("--domain", in.domain, "The domain file")->required();
    cmd->add_option("rules", in.rules, "Rule files that together form one rule base")->required();
    cmd->add_option(
           "--combine", in.combine,
           "How matching reward rules combine: specific (the most specific decides, ties averaged) "
           "or sum")
        ->capture_default_str();
    cmd->add_option("--discount", in.discount, "The MDP's discount factor")
        ->capture_default_str()
        ->check(real_number(0, 1));
    cmd->add_option("--user", in.user,
                    "For this user: their 'for user' rules apply beside the group's, and win where "
                    "they match (default: the group's rules only)")
        ->check(user_id_check());
}

// The domain and the rule base both commands work on, or nullopt after printing why not.
struct Loaded {
    Domain domain;
    RuleBase rules;
};
std::optional<Loaded> load(const Inputs& in) {
    Diagnostics diagnostics;
    auto domain = load_domain(in.domain, diagnostics);
    auto rules = domain ? load_rule_base(in.rules, *domain, diagnostics) : std::nullopt;
    print(diagnostics);
    if (!rules) return std::nullopt;
    // A user with no rules of their own is no error (most users have none): said, and planned
    // with the group's rules.
    if (!in.user.empty() && !engine::has_rules_for(*rules, in.user))
        std::fprintf(stderr, "note: no rule is about user '%s': the group's rules apply\n",
                     in.user.c_str());
    return Loaded{std::move(*domain), std::move(*rules)};
}

std::string names(const std::vector<std::size_t>& actions, const Activity& activity,
                  const char* separator) {
    std::string s;
    for (const std::size_t a : actions)
        s += (s.empty() ? "" : separator) + activity.actions[a].name;
    return s;
}

int run_policy(const Inputs& in, const std::string& format) {
    if (format != "table" && format != "csv" && format != "json")
        throw UsageError("--format: expected table, csv or json, found '" + format + "'");
    const engine::Combine combine = combine_of(in.combine);
    const auto loaded = load(in);
    if (!loaded) return input_error;
    const RuleBase* rules = &loaded->rules;
    const Schema schema(loaded->domain, rules->activity);
    const Activity& activity = schema.activity();
    const PartialSituation partial = parse_state(in.state, schema);
    const std::uint64_t open = count_open(partial, schema);
    if (open > max_listed_situations)
        throw UsageError("the --state given leaves " +
                         (open == UINT64_MAX ? std::string("too many") : std::to_string(open)) +
                         " situations to list (at most " + std::to_string(max_listed_situations) +
                         "); give more attributes with --state");

    std::vector<std::string> header;
    for (std::size_t i = 0; i < schema.size(); ++i)
        header.push_back(schema.attribute(i).name);
    for (const auto& p : activity.phases)
        header.push_back(p.name);
    std::vector<std::vector<std::string>> rows;
    nlohmann::ordered_json json = nlohmann::ordered_json::array();
    for_each_situation(partial, schema, [&](const Situation& s) {
        const auto plan = engine::plan_situation(schema, *rules, s, combine, in.discount, in.user);
        std::vector<std::string> row;
        std::vector<std::vector<std::size_t>> best;
        for (std::size_t i = 0; i < schema.size(); ++i)
            row.push_back(schema.attribute(i).values[s[i]]);
        nlohmann::ordered_json after = nlohmann::ordered_json::object();
        for (const auto& pp : plan.phases) {
            std::string cell = pp.best.empty() ? "-" : names(pp.best, activity, "|");
            // The expected context after the chosen action, where it changes it.
            if (!pp.best.empty()) {
                std::size_t k = 0;
                while (pp.actions[k].action != pp.best.front())
                    ++k;
                std::string changes;
                for (std::size_t x = 0; x < schema.size(); ++x) {
                    const Effect* e = pp.effects[k][x];
                    if (!e) continue;
                    std::string outcomes;
                    for (const auto& [v, p] : e->outcomes) {
                        outcomes += (outcomes.empty() ? "" : " ") + schema.attribute(x).values[v] +
                                    " " + grammar::format_probability(p);
                        after[activity.phases[pp.phase].name][schema.attribute(x).name]
                             [schema.attribute(x).values[v]] = p;
                    }
                    changes +=
                        (changes.empty() ? "" : "; ") + schema.attribute(x).name + ": " + outcomes;
                }
                if (!changes.empty()) cell += " [" + changes + "]";
            }
            row.push_back(std::move(cell));
            best.push_back(pp.best);
        }
        rows.push_back(std::move(row));
        auto item = policy_json(schema, s, best);
        if (!after.empty()) item["context_after"] = after;
        json.push_back(std::move(item));
    });
    if (format == "json") {
        std::printf("%s\n", json.dump(2).c_str());
    } else if (format == "csv") {
        auto line = [](const std::vector<std::string>& cells) {
            std::string s;
            for (const auto& c : cells)
                s += (s.empty() ? "" : ",") + c;
            std::printf("%s\n", s.c_str());
        };
        line(header);
        for (const auto& r : rows)
            line(r);
    } else {
        std::vector<std::size_t> width(header.size());
        for (std::size_t c = 0; c < header.size(); ++c) {
            width[c] = header[c].size();
            for (const auto& r : rows)
                width[c] = std::max(width[c], r[c].size());
        }
        auto line = [&](const std::vector<std::string>& cells) {
            std::string s;
            for (std::size_t c = 0; c < cells.size(); ++c) {
                if (c == schema.size()) s += "| ";
                s += cells[c];
                if (c + 1 < cells.size()) s.append(width[c] - cells[c].size() + 2, ' ');
            }
            while (!s.empty() && s.back() == ' ')
                s.pop_back();
            std::printf("%s\n", s.c_str());
        };
        line(header);
        for (const auto& r : rows)
            line(r);
    }
    return success;
}

std::string where(const Statement& s) {
    return s.origin.file + ":" + std::to_string(s.origin.line);
}

int run_explain(const Inputs& in, const std::string& phase_name) {
    const engine::Combine combine = combine_of(in.combine);
    const auto loaded = load(in);
    if (!loaded) return input_error;
    const RuleBase* rules = &loaded->rules;
    const Schema schema(loaded->domain, rules->activity);
    const Activity& activity = schema.activity();
    const PartialSituation partial = parse_state(in.state, schema);
    std::string missing;
    for (std::size_t i = 0; i < schema.size(); ++i)
        if (!partial[i]) missing += (missing.empty() ? "" : ", ") + schema.attribute(i).name;
    if (!missing.empty())
        throw UsageError("explain needs the whole situation: --state lacks " + missing);
    Situation s(schema.size());
    for (std::size_t i = 0; i < schema.size(); ++i)
        s[i] = *partial[i];
    std::optional<std::size_t> only;
    if (!phase_name.empty()) {
        only = activity.phase_index(phase_name);
        if (!only)
            throw UsageError("--phase: unknown phase '" + phase_name + "' of activity '" +
                             activity.name + "'");
    }
    const auto plan = engine::plan_situation(schema, *rules, s, combine, in.discount, in.user);
    std::string situation;
    for (std::size_t i = 0; i < schema.size(); ++i)
        situation +=
            (i ? " " : "") + schema.attribute(i).name + "=" + schema.attribute(i).values[s[i]];
    std::printf("situation: %s\n", situation.c_str());
    if (!in.user.empty()) std::printf("user: %s\n", in.user.c_str());
    for (const auto& pp : plan.phases) {
        if (only && pp.phase != *only) continue;
        if (pp.situation != s) {
            std::string changed;
            for (std::size_t i = schema.profile_size(); i < schema.size(); ++i)
                if (pp.situation[i] != s[i])
                    changed += (changed.empty() ? "" : " ") + schema.attribute(i).name + "=" +
                               schema.attribute(i).values[pp.situation[i]];
            std::printf("\n(the likeliest context by now: %s)", changed.c_str());
        }
        std::printf("\nphase %s: %s\n", activity.phases[pp.phase].name.c_str(),
                    pp.best.empty() ? "no action allowed"
                                    : ("chosen " + names(pp.best, activity, ", ") +
                                       (pp.best.size() > 1 ? " (tied)" : ""))
                                          .c_str());
        int width = 0;
        for (const auto& a : pp.actions)
            width = std::max(width, static_cast<int>(activity.actions[a.action].name.size()));
        for (std::size_t k = 0; k < pp.actions.size(); ++k) {
            const auto& a = pp.actions[k];
            const std::string& name = activity.actions[a.action].name;
            const bool chosen =
                std::find(pp.best.begin(), pp.best.end(), a.action) != pp.best.end();
            if (!a.valid) {
                std::printf("  %-*s  forbidden\n", width, name.c_str());
                for (const Statement* f : a.forbidden_by)
                    std::printf("      by %s: %s\n", where(*f).c_str(),
                                grammar::print_statement(*f, schema).c_str());
                continue;
            }
            std::printf("  %-*s  reward %-6s Q %-8s%s\n", width, name.c_str(),
                        grammar::format_number(a.reward).c_str(),
                        grammar::format_number(std::round(pp.q[k] * 1e4) / 1e4).c_str(),
                        chosen ? "  <- chosen" : "");
            if (a.matched.empty()) std::printf("      no rule matched: the default reward 0\n");
            // What the action does to the context (the expected context after it).
            for (std::size_t x = 0; x < schema.size(); ++x) {
                const Effect* e = pp.effects[k][x];
                if (!e) continue;
                std::string outcomes;
                for (const auto& [v, p] : e->outcomes)
                    outcomes += (outcomes.empty() ? "" : " | ") + schema.attribute(x).values[v] +
                                " " + grammar::format_probability(p);
                std::printf("      then %s = %s\n", schema.attribute(x).name.c_str(),
                            outcomes.c_str());
            }
            // The user's own rules decide where they match: a group rule is then overridden.
            const bool user_decided = !a.decided.empty() && !a.decided.front()->user.empty();
            for (const Statement* r : a.matched) {
                const bool decided =
                    std::find(a.decided.begin(), a.decided.end(), r) != a.decided.end();
                const char* why =
                    combine == engine::Combine::sum   ? "added"
                    : decided                         ? (a.decided.size() > 1
                                                             ? "decided, averaged with equally specific rules"
                                                             : (r->user.empty() ? "decided: the most specific"
                                                                                : "decided: the user's own rule"))
                    : user_decided && r->user.empty() ? "the group's, overridden by the user's"
                                                      : "less specific";
                std::printf("      %s: %s (%s; covers %llu situations)\n", where(*r).c_str(),
                            grammar::print_statement(*r, schema).c_str(), why,
                            static_cast<unsigned long long>(r->condition.coverage()));
            }
        }
    }
    return success;
}

} // namespace

void add_policy(CLI::App& app, int& exit_code) {
    auto* cmd =
        app.add_subcommand("policy", "The best action sequence through the phases, per situation");
    auto in = std::make_shared<Inputs>();
    auto format = std::make_shared<std::string>("table");
    add_inputs(cmd, *in);
    cmd->add_option(
        "--state", in->state,
        "A situation, whole or partial: attribute=value,... (default: every situation)");
    cmd->add_option("--format", *format, "table, csv or json")->capture_default_str();
    cmd->footer("Ties between equally good actions are shown joined by '|' (table, csv) or under "
                "\"ties\" (json).");
    cmd->callback([=, &exit_code] { exit_code = run_policy(*in, *format); });

    auto* ex = app.add_subcommand("explain",
                                  "Why each action of a phase gets its reward in one situation");
    auto ein = std::make_shared<Inputs>();
    auto phase = std::make_shared<std::string>();
    add_inputs(ex, *ein);
    ex->add_option("--state", ein->state, "The whole situation: attribute=value,...")->required();
    ex->add_option("--phase", *phase, "Only this phase (default: every phase)");
    ex->callback([=, &exit_code] { exit_code = run_explain(*ein, *phase); });
}

} // namespace rapport::cli

// `rapport diff`: what a change of rule files does to the robot's behaviour, per phase: the
// situations whose choice changes, summarised as conditions in the rule language, and the
// rewards that changed without changing a choice. Exit 0 when the behaviour is the same, 1
// when it differs, 2 when it cannot answer (a wrong command line, an input with errors, a
// limit passed), 3 on an I/O failure.
#include "apps/cli.hpp"

#include "engine/behaviour_diff.hpp"
#include "grammar/printer.hpp"
#include "rules/limits.hpp"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <limits>

namespace rapport::cli {

namespace {

// Exit codes of diff, as diff(1) has them: 1 is "differs", so inputs with errors are 2.
enum DiffExit : int { same = 0, differs = 1, cannot_answer = 2 };

struct Options {
    std::string domain;
    std::string format = "text";
    std::string combine = "specific";
    double discount = default_discount;
    std::size_t max_regions = engine::DiffOptions{}.max_regions; // the library's default
    std::size_t max_conditions = 10;
};

void add_options(CLI::App& app, Options& o) {
    app.add_option("--domain", o.domain, "The domain file");
    app.add_option("--format", o.format, "text or json")->capture_default_str();
    app.add_option("--combine", o.combine,
                   "How matching reward rules combine: specific (the most specific decides, "
                   "ties averaged) or sum")
        ->capture_default_str();
    app.add_option("--discount", o.discount, "The MDP's discount factor")
        ->capture_default_str()
        ->check(real_number(0, 1));
    app.add_option("--max-regions", o.max_regions,
                   "At most this many regions of situations are compared")
        ->capture_default_str()
        ->check(whole_number(1, 100'000'000));
    app.add_option("--max-conditions", o.max_conditions,
                   "Text: at most this many conditions per change, 0 for all (JSON: all)")
        ->capture_default_str()
        ->check(whole_number(0, std::numeric_limits<std::uint64_t>::max()));
}

// The files before and after the `--`. CLI11 hands every file to the command in order (see
// add_diff); options after the `--` are parsed here with the same definitions.
struct Sides {
    std::vector<std::string> old_files, new_files;
};
Sides split_files(const std::vector<std::string>& tokens, Options& o) {
    Sides sides;
    std::size_t k = 0;
    for (; k < tokens.size() && tokens[k] != "--"; ++k) {
        if (tokens[k].size() > 1 && tokens[k][0] == '-')
            throw UsageError("unknown option '" + tokens[k] + "'");
        sides.old_files.push_back(tokens[k]);
    }
    if (k == tokens.size())
        throw UsageError("give the old rule files, then --, then the new ones: rapport diff "
                         "--domain FILE.domain OLD.rules... -- NEW.rules...");
    std::vector<std::string> rest(tokens.begin() + static_cast<long>(k) + 1, tokens.end());
    if (std::find(rest.begin(), rest.end(), "--") != rest.end())
        throw UsageError("more than one '--': give the old rule files, then --, then the new ones");
    CLI::App after{"the new rule files and options", "rapport diff ... --"};
    after.set_help_flag();
    add_options(after, o);
    after.add_option("files", sides.new_files);
    std::reverse(rest.begin(), rest.end()); // CLI11 takes a vector last argument first
    try {
        after.parse(rest);
    } catch (const CLI::ParseError& e) {
        throw UsageError(std::string(e.what()) + " (after the --)");
    }
    if (sides.old_files.empty() && sides.new_files.empty())
        throw UsageError("no rule files on either side of '--'");
    return sides;
}

engine::Combine combine_of(const std::string& name) {
    if (name == "specific") return engine::Combine::most_specific;
    if (name == "sum") return engine::Combine::sum;
    throw UsageError("--combine: expected specific or sum, found '" + name + "'");
}

// A tie set as an expert reads it: "a|b", or against the phase's actions when most are tied.
std::string names(const std::vector<std::size_t>& actions, const Activity& activity,
                  std::size_t phase) {
    const auto& all = activity.phases[phase].actions;
    if (actions.empty()) return "(none allowed)";
    if (actions.size() >= 3 && actions.size() == all.size()) return "(all tied)";
    std::string s;
    if (actions.size() >= 3 && 2 * actions.size() > all.size()) {
        for (const std::size_t a : all)
            if (std::find(actions.begin(), actions.end(), a) == actions.end())
                s += (s.empty() ? "" : ", ") + activity.actions[a].name;
        return "(all tied but " + s + ")";
    }
    for (const std::size_t a : actions)
        s += (s.empty() ? "" : "|") + activity.actions[a].name;
    return s;
}

std::string reward_text(const engine::RewardValue& v) {
    return v.valid ? grammar::format_number(v.reward) : "forbidden";
}

// A share of the situations as a percentage: one decimal, or two significant digits below
// 0.1%; "100%" only when it is all of them.
std::string percent(const engine::Count& part, const engine::Count& whole) {
    if (part == whole) return "100%";
    const double x = part.share_of(whole) * 100;
    char buffer[32];
    if (x >= 0.1)
        std::snprintf(buffer, sizeof buffer, "%.1f%%", std::min(x, 99.9));
    else if (x >= 0.0001)
        std::snprintf(buffer, sizeof buffer, "%.2g%%", x);
    else
        return "<0.0001%";
    return buffer;
}

std::string situations(const engine::Count& n) {
    return n.grouped() + (n == engine::Count(1) ? " situation" : " situations");
}

std::string when(const Condition& c, const Schema& schema) {
    const std::string text = grammar::print_condition(c, schema);
    return text.empty() ? "in every situation" : "when " + text;
}

// The conditions of one change, each on its line after `head`, at most `max` (0: all).
void put_conditions(std::string& out, const std::string& head, const engine::Count& total,
                    const std::vector<engine::CoveredCondition>& conditions, const Schema& schema,
                    std::size_t max) {
    for (std::size_t k = 0; k < conditions.size(); ++k) {
        if (max != 0 && k == max) {
            const std::size_t rest = conditions.size() - k;
            out += "  " + head + "   ... " + std::to_string(rest) + " more condition" +
                   (rest == 1 ? "" : "s") + ", " + situations(total) +
                   " in all (every condition with --max-conditions 0)\n";
            return;
        }
        out += "  " + head + "   " + when(conditions[k].condition, schema) + "   (" +
               situations(conditions[k].situations) + ")\n";
    }
}

void print_text(const engine::BehaviourDiff& d, const Schema& schema, std::size_t max) {
    const Activity& activity = schema.activity();
    std::string out;
    if (d.same())
        out += "same behaviour: no choice changes in any of the " + situations(d.situations) +
               " and " + std::to_string(activity.phases.size()) + " phases\n";
    for (const auto& p : d.phases) {
        if (p.changed.is_zero()) continue;
        out += "phase " + activity.phases[p.phase].name + ": " + situations(p.changed) + " (" +
               percent(p.changed, d.situations) + ") change\n";
        for (const auto& c : p.changes)
            put_conditions(
                out, names(c.from, activity, p.phase) + " -> " + names(c.to, activity, p.phase),
                c.situations, c.conditions, schema, max);
    }
    bool header = false;
    for (const auto& p : d.phases) {
        if (p.rewards_changed.is_zero()) continue;
        if (!header) out += "rewards changed without changing a choice:\n";
        header = true;
        out += "phase " + activity.phases[p.phase].name + ": " + situations(p.rewards_changed) +
               " (" + percent(p.rewards_changed, d.situations) + ")\n";
        for (const auto& c : p.reward_changes)
            put_conditions(out,
                           activity.actions[c.action].name + ": " + reward_text(c.from) + " -> " +
                               reward_text(c.to),
                           c.situations, c.conditions, schema, max);
    }
    std::fwrite(out.data(), 1, out.size(), stdout);
}

void print_json(const engine::BehaviourDiff& d, const Schema& schema) {
    using json = nlohmann::ordered_json;
    const Activity& activity = schema.activity();
    auto action_list = [&](const std::vector<std::size_t>& actions) {
        json a = json::array();
        for (const std::size_t x : actions)
            a.push_back(activity.actions[x].name);
        return a;
    };
    auto conditions = [&](const std::vector<engine::CoveredCondition>& list) {
        json a = json::array();
        for (const auto& c : list)
            a.push_back(json{{"when", grammar::print_condition(c.condition, schema)},
                             {"situations", c.situations.str()}});
        return a;
    };
    auto reward = [](const engine::RewardValue& v) {
        return v.valid ? json(v.reward) : json("forbidden");
    };
    json out;
    out["activity"] = activity.name;
    out["same"] = d.same();
    out["situations"] = d.situations.str();
    out["regions"] = d.regions;
    out["phases"] = json::array();
    for (const auto& p : d.phases) {
        json phase;
        phase["phase"] = activity.phases[p.phase].name;
        phase["changed"] = p.changed.str();
        phase["share"] = p.changed.share_of(d.situations);
        phase["changes"] = json::array();
        for (const auto& c : p.changes)
            phase["changes"].push_back(json{{"from", action_list(c.from)},
                                            {"to", action_list(c.to)},
                                            {"situations", c.situations.str()},
                                            {"conditions", conditions(c.conditions)}});
        phase["rewards_changed"] = p.rewards_changed.str();
        phase["rewards_share"] = p.rewards_changed.share_of(d.situations);
        phase["reward_changes"] = json::array();
        for (const auto& c : p.reward_changes)
            phase["reward_changes"].push_back(json{{"action", activity.actions[c.action].name},
                                                   {"from", reward(c.from)},
                                                   {"to", reward(c.to)},
                                                   {"situations", c.situations.str()},
                                                   {"conditions", conditions(c.conditions)}});
        out["phases"].push_back(std::move(phase));
    }
    std::printf("%s\n", out.dump(2).c_str());
}

int run_diff(Options o, const std::vector<std::string>& tokens) {
    const Sides sides = split_files(tokens, o);
    if (o.domain.empty()) throw UsageError("diff needs the domain: give --domain FILE.domain");
    if (o.format != "text" && o.format != "json")
        throw UsageError("--format: expected text or json, found '" + o.format + "'");
    const engine::Combine combine = combine_of(o.combine);

    Diagnostics diagnostics;
    const auto domain = load_domain(o.domain, diagnostics);
    std::optional<RuleBase> old_rules, new_rules;
    bool ok = domain.has_value();
    if (domain) {
        if (!sides.old_files.empty()) {
            old_rules = load_rule_base(sides.old_files, *domain, diagnostics);
            ok = ok && old_rules;
        }
        if (!sides.new_files.empty()) {
            new_rules = load_rule_base(sides.new_files, *domain, diagnostics);
            ok = ok && new_rules;
        }
    }
    if (ok && old_rules && new_rules && old_rules->activity != new_rules->activity) {
        diagnostics.add_file(Severity::error, sides.new_files.front(),
                             "rules for activity '" + domain->activities[new_rules->activity].name +
                                 "', but the old rules are for '" +
                                 domain->activities[old_rules->activity].name + "'");
        ok = false;
    }
    print(diagnostics);
    if (!ok) return cannot_answer;
    // A side without files has no rules: the behaviour of the other side's activity alone.
    if (!old_rules) old_rules.emplace().activity = new_rules->activity;
    if (!new_rules) new_rules.emplace().activity = old_rules->activity;

    const Schema schema(*domain, old_rules->activity);
    engine::DiffOptions options;
    options.combine = combine;
    options.discount = o.discount;
    options.max_regions = o.max_regions;
    engine::BehaviourDiff d;
    try {
        d = engine::diff_behaviour(schema, *old_rules, *new_rules, options);
    } catch (const engine::DiffLimit& e) {
        std::fprintf(stderr,
                     "rapport: error: %s; diff cannot answer (raise --max-regions, or compare "
                     "smaller rule files)\n",
                     e.what());
        return cannot_answer;
    }
    if (o.format == "json")
        print_json(d, schema);
    else
        print_text(d, schema, o.max_conditions);
    return d.same() ? same : differs;
}

} // namespace

void add_diff(CLI::App& app, int& exit_code) {
    auto* cmd =
        app.add_subcommand("diff", "What a change of rule files changes in the robot's choices");
    auto o = std::make_shared<Options>();
    add_options(*cmd, *o);
    // The files: CLI11 ends a subcommand's positionals at `--`, so this positional takes none
    // (its validator refuses every value) and they all stay, with the `--`, in order in the
    // command's remaining arguments (allow_extras); its pending slot keeps CLI11 from handing
    // what follows the `--` back to the top level.
    cmd->add_option("files", "OLD.rules... -- NEW.rules...: the old rule files, then --, then "
                             "the new ones (either side may be empty)")
        ->check(CLI::Validator([](const std::string&) { return std::string("a file"); }, ""));
    cmd->validate_positionals();
    cmd->allow_extras();
    cmd->footer("Prints, per phase, the situations whose chosen action (or tie set) changes, as "
                "conditions in the rule language with their counts and share, then the rewards "
                "that changed without changing a choice. Exit 0 when the behaviour is the same, "
                "1 when it differs, 2 for a wrong command line, an input file with errors or a "
                "limit passed, 3 when a file cannot be read.");
    cmd->callback([o, cmd, &exit_code] { exit_code = run_diff(*o, cmd->remaining()); });
}

} // namespace rapport::cli

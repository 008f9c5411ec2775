// `rapport evaluate`: off-policy estimates, from a knowledge base's traces, of how often users
// would have said yes had the robot followed a rule base (engine/evaluate.hpp says exactly what
// is estimated and how).
#include "apps/cli.hpp"

#include "engine/evaluate.hpp"
#include "kb/knowledge_base.hpp"
#include "learn/learner.hpp"
#include "rules/limits.hpp"
#include "rules/printable.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>

namespace rapport::cli {

namespace {

constexpr std::uint64_t max_bootstrap = 100'000;

struct Options {
    std::string kb, domain, activity;
    std::vector<std::string> rules, baseline;
    std::string format = "text";
    std::uint64_t seed = 1;
    std::size_t bootstrap = 1000;
};

std::string files(const std::vector<std::string>& paths) {
    std::string s;
    for (const auto& p : paths)
        s += (s.empty() ? "" : " ") + printable(p);
    return s;
}

// A number, or null when the estimator had no sample.
nlohmann::ordered_json number(double x) {
    return std::isnan(x) ? nlohmann::ordered_json(nullptr) : nlohmann::ordered_json(x);
}

nlohmann::ordered_json figures(const engine::Estimate& e) {
    return {{"yes_rate", number(e.yes_rate)},
            {"low", number(e.low)},
            {"high", number(e.high)},
            {"mean_feedback", number(e.mean_feedback)},
            {"mean_feedback_low", number(e.mean_low)},
            {"mean_feedback_high", number(e.mean_high)}};
}

std::string fixed4(double x) {
    if (std::isnan(x)) return "-";
    char b[32];
    std::snprintf(b, sizeof b, "%.4f", x == 0 ? 0.0 : x); // no "-0.0000"
    return b;
}

void print_line(const char* estimator, const char* of, const engine::Estimate& e) {
    if (e.samples == 0) {
        std::printf("  %-14s %-10s no sample\n", estimator, of);
        return;
    }
    std::printf("  %-14s %-10s %8s  [%s, %s]  %8s  [%s, %s]\n", estimator, of,
                fixed4(e.yes_rate).c_str(), fixed4(e.low).c_str(), fixed4(e.high).c_str(),
                fixed4(e.mean_feedback).c_str(), fixed4(e.mean_low).c_str(),
                fixed4(e.mean_high).c_str());
}

int run_evaluate(const Options& o) {
    if (o.format != "text" && o.format != "json")
        throw UsageError("--format: expected text or json, found '" + o.format + "'");
    Diagnostics diagnostics;
    const auto domain = load_domain(o.domain, diagnostics);
    const auto rules = domain ? load_rule_base(o.rules, *domain, diagnostics) : std::nullopt;
    const auto baseline = domain && !o.baseline.empty()
                              ? load_rule_base(o.baseline, *domain, diagnostics)
                              : std::nullopt;
    print(diagnostics);
    if (!rules || (!o.baseline.empty() && !baseline)) return input_error;
    const std::string& activity = domain->activities[rules->activity].name;
    if (!o.activity.empty() && o.activity != activity)
        throw UsageError("--activity " + o.activity + ": the rules are for activity '" + activity +
                         "'");
    if (baseline && baseline->activity != rules->activity)
        throw UsageError("--baseline: the rules are for activity '" +
                         domain->activities[baseline->activity].name + "', RULES for '" + activity +
                         "'");
    const Schema schema(*domain, rules->activity);

    std::vector<Trace> traces;
    kb::KnowledgeBase kb(o.kb, kb::OpenMode::read_only);
    kb.for_each_trace([&](const Trace& t) { traces.push_back(t); });
    const auto log = engine::read_first_proposals(traces, schema);
    if (log.traces == 0) {
        std::fprintf(stderr,
                     "rapport: error: %s: no traces of activity '%s' to evaluate on (%zu of "
                     "other activities); rapport ingest or simulate --kb records some\n",
                     printable(o.kb).c_str(), activity.c_str(), log.other_activities);
        return input_error;
    }
    if (log.proposals.empty()) {
        std::fprintf(stderr,
                     "rapport: error: %s: none of the %zu traces of activity '%s' has an "
                     "answered first proposal in a phase: nothing to evaluate on\n",
                     printable(o.kb).c_str(), log.traces, activity.c_str());
        return input_error;
    }
    engine::EvaluationOptions options;
    options.bootstrap = o.bootstrap;
    options.seed = o.seed;
    options.discount = default_discount;
    std::optional<engine::Evaluation> evaluated;
    try {
        evaluated = engine::evaluate(schema, log, *rules, baseline ? &*baseline : nullptr, options);
    } catch (const learn::LearnerLimitError& e) {
        std::fprintf(stderr, "rapport: error: %s: the reward model: %s\n",
                     printable(o.domain).c_str(), printable(e.what()).c_str());
        return input_error;
    }
    const engine::Evaluation& result = *evaluated;

    const std::size_t with_probability = log.proposals.size() - log.without_probability;
    if (o.format == "json") {
        nlohmann::ordered_json out;
        out["activity"] = activity;
        out["rules"] = o.rules;
        if (baseline) out["baseline"] = o.baseline;
        out["traces"] = log.traces;
        out["other_activities"] = log.other_activities;
        out["first_proposals"] = log.proposals.size();
        out["unanswered"] = log.unanswered;
        out["with_probability"] = with_probability;
        out["without_probability"] = log.without_probability;
        out["traces_without_probability"] = log.traces_without_probability;
        out["bootstrap"] = o.bootstrap;
        out["seed"] = o.seed;
        const auto add = [&](const char* key, const engine::Estimate engine::Estimates::*field) {
            auto item = figures(result.target.*field);
            item["samples"] = (result.target.*field).samples;
            if (baseline) {
                item["baseline"] = figures((*result.baseline).*field);
                item["difference"] = figures((*result.difference).*field);
            }
            out[key] = std::move(item);
        };
        add("direct", &engine::Estimates::direct);
        add("ips", &engine::Estimates::ips);
        add("dr", &engine::Estimates::dr);
        std::printf("%s\n",
                    out.dump(2, ' ', false, nlohmann::json::error_handler_t::replace).c_str());
        return success;
    }
    std::printf("evaluate: %s%s, activity %s, on %s\n", files(o.rules).c_str(),
                baseline ? (" against the baseline " + files(o.baseline)).c_str() : "",
                activity.c_str(), printable(o.kb).c_str());
    std::printf("traces: %zu (and %zu of other activities, left out)\n", log.traces,
                log.other_activities);
    if (log.unknown_profiles > 0)
        std::printf("left out: %zu trace%s with unknown profile values\n", log.unknown_profiles,
                    log.unknown_profiles == 1 ? "" : "s");
    std::printf("first proposals of a phase: %zu answered (the samples), %zu unanswered (no "
                "sample)\n",
                log.proposals.size(), log.unanswered);
    std::printf("with a logged probability: %zu; without: %zu, from %zu traces (the direct "
                "method only)\n",
                with_probability, log.without_probability, log.traces_without_probability);
    std::printf("intervals: 95%%; direct and ips: percentile bootstrap of %zu resamples of the "
                "traces, seed %llu; dr: jackknife over %zu blocks of traces, models refitted\n\n",
                o.bootstrap, static_cast<unsigned long long>(o.seed), options.jackknife);
    std::printf("  %-14s %-10s %8s  %-16s  %8s  %s\n", "estimator", "of", "yes rate", "interval",
                "feedback", "interval");
    const auto section = [&](const char* name, const engine::Estimate engine::Estimates::*field) {
        print_line(name, baseline ? "RULES" : "", result.target.*field);
        if (!baseline) return;
        print_line("", "baseline", (*result.baseline).*field);
        print_line("", "difference", (*result.difference).*field);
    };
    section("direct", &engine::Estimates::direct);
    section("ips", &engine::Estimates::ips);
    section("doubly robust", &engine::Estimates::dr);
    return success;
}

} // namespace

void add_evaluate(CLI::App& app, int& exit_code) {
    auto* cmd = app.add_subcommand(
        "evaluate", "Estimate from logged traces how often users would say yes to a rule base");
    auto o = std::make_shared<Options>();
    cmd->add_option("--kb", o->kb, "The knowledge base whose traces are the log")->required();
    cmd->add_option("--domain", o->domain, "The domain file")->required();
    cmd->add_option("rules", o->rules, "Rule files that together form the rule base to evaluate")
        ->required();
    cmd->add_option("--baseline", o->baseline,
                    "Rule files of a rule base to compare with (the difference, paired); it takes "
                    "the files up to the next option, so give it after RULES")
        ->expected(1, -1);
    cmd->add_option("--activity", o->activity,
                    "The activity (default: the rule files'; when given, it must be theirs)");
    cmd->add_option("--seed", o->seed, "Seed of the bootstrap's resamples")
        ->capture_default_str()
        ->check(whole_number(0, std::numeric_limits<std::uint64_t>::max()));
    cmd->add_option("--bootstrap", o->bootstrap,
                    "Resamples of the traces for the direct and ips intervals")
        ->capture_default_str()
        ->check(whole_number(100, max_bootstrap));
    cmd->add_option("--format", o->format,
                    "text, or json: one object per estimator (docs/formats.md#evaluation)")
        ->capture_default_str();
    cmd->footer(
        "The sample is each phase's first proposal (nothing refused yet) that was answered; the "
        "rule base's choice there is its greedy one, ties split evenly. direct: the learned "
        "model's chance of a yes for that choice; ips: the answers reweighted by "
        "choice/logged probability; doubly robust: both. A yes is a feedback of value >= 0. "
        "Traces without logged probabilities count for direct only. The logged contexts are "
        "taken as given.");
    cmd->callback([o, &exit_code] { exit_code = run_evaluate(*o); });
}

} // namespace rapport::cli

// `rapport learn`: the command line of the learning session (learn/session.hpp), which feeds a
// rule file's learner the feedback rewards it has not consumed yet, rewrites the rule file and
// records what it consumed and the contradictions it found.
#include "apps/cli.hpp"

#include "engine/profile_completion.hpp"
#include "kb/knowledge_base.hpp"
#include "learn/session.hpp"
#include "rules/printable.hpp"

#include <nlohmann/json.hpp>

#include <cstdio>

namespace rapport::cli {

namespace {

struct Options {
    std::string kb, domain, rules, algorithm, activity;
    std::string format = "text";
    bool rebuild = false;
    bool exceptions = false, no_exceptions = false;
    bool verbose = false; // every change, not the first 40
};

// The whole report, for programs (docs/formats.md, "Learn report").
void print_json(const std::string& rules, const learn::LearnReport& r) {
    nlohmann::ordered_json out;
    out["rules"] = rules;
    out["algorithm"] = learn::algorithm_name(r.algorithm);
    out["consumed"] = r.consumed;
    out["total"] = r.total;
    out["from_scratch"] = r.from_scratch;
    out["written"] = r.written;
    out["changes"] = r.changes;
    out["new_contradictions"] = r.new_contradictions;
    // A path is the user's bytes: not valid UTF-8 is replaced, not a throw.
    std::printf("%s\n", out.dump(2, ' ', false, nlohmann::json::error_handler_t::replace).c_str());
}

int run_learn(const Options& o) {
    if (o.format != "text" && o.format != "json")
        throw UsageError("--format: expected text or json, found '" + o.format + "'");
    Diagnostics diagnostics;
    const auto domain = load_domain(o.domain, diagnostics);
    if (!domain) {
        print(diagnostics);
        return input_error;
    }
    learn::LearnRequest request;
    request.rules = o.rules;
    request.activity = o.activity;
    request.rebuild = o.rebuild;
    if (o.exceptions && o.no_exceptions)
        throw UsageError("--exceptions and --no-exceptions: give one of them");
    if (o.exceptions || o.no_exceptions) request.exceptions = o.exceptions;
    request.notice = [](const std::string& text) {
        std::fprintf(stderr, "learn: %s\n", printable(text).c_str());
    };
    if (!o.algorithm.empty()) {
        request.algorithm = learn::algorithm_named(o.algorithm);
        if (!request.algorithm)
            throw UsageError("unknown algorithm '" + o.algorithm + "'; learn takes " +
                             learn::algorithm_names());
    }
    kb::KnowledgeBase kb(o.kb, kb::OpenMode::read_write, upgrade_notice(o.kb));
    learn::KeptLearner kept; // holds the file as written: what profile completion reads
    request.kept = &kept;
    const auto result = learn::learn_rule_file(kb, *domain, request, diagnostics);
    if (result.refusal != learn::Refusal::none) {
        print(diagnostics);
        return result.refusal == learn::Refusal::request ? usage_error : input_error;
    }
    // Profile completion under the rules just learned: the next learn reads a value inferred
    // with known_probability as known (kb::KnowledgeBase::for_each_feedback_reward).
    std::size_t incomplete = 0;
    if (const RuleBase* learned = kept.written()) {
        const Schema schema(*domain, learned->activity);
        kb::Transaction transaction(kb.database());
        incomplete = engine::infer_profiles(kb, schema, *learned);
        transaction.commit();
    }
    const auto& r = result.report;
    if (o.format == "json") {
        print_json(o.rules, r);
        return success;
    }
    std::printf("learn: %s (%s): %zu %sfeedback reward%s consumed, %lld in all\n",
                printable(o.rules).c_str(), learn::algorithm_name(r.algorithm), r.consumed,
                r.from_scratch ? "" : "new ", r.consumed == 1 ? "" : "s",
                static_cast<long long>(r.total));
    const std::size_t shown = o.verbose ? r.changes.size() : 40;
    for (std::size_t i = 0; i < r.changes.size() && i < shown; ++i)
        std::printf("  %s\n", r.changes[i].c_str());
    if (r.changes.size() > shown)
        std::printf("  ... and %zu more changes (--verbose lists them all)\n",
                    r.changes.size() - shown);
    if (r.new_contradictions > 0)
        std::printf("  %zu new contradiction%s found (rapport review lists them)\n",
                    r.new_contradictions, r.new_contradictions == 1 ? "" : "s");
    if (incomplete > 0)
        std::printf("  profile values inferred for %zu user%s with unknown ones (rapport kb "
                    "users lists them)\n",
                    incomplete, incomplete == 1 ? "" : "s");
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
                    "file was learned with, else robust");
    cmd->add_option("--activity", o->activity,
                    "The activity of a new rule file (when the domain has several)");
    cmd->add_flag("--rebuild", o->rebuild,
                  "Start from an empty rule base and replay every feedback reward");
    cmd->add_flag("--exceptions", o->exceptions,
                  "Also learn each user's exceptions to the group's rules (`for user` rewards); "
                  "the file's `learned by` line keeps it");
    cmd->add_flag("--no-exceptions", o->no_exceptions,
                  "Stop learning each user's exceptions (relearns the file)");
    cmd->add_flag("--verbose", o->verbose, "List every change (by default the first 40)");
    cmd->add_option("--format", o->format,
                    "text, or json: the whole report as one object (docs/formats.md)")
        ->capture_default_str();
    cmd->footer(
        "Feeds the feedback rewards of the rule file's activity that it has not consumed yet, in "
        "trace "
        "order, then replaces the file atomically. An incremental run and a rebuild over the same "
        "feedback write the same file. Hand-written rules belong in files of their own: learn "
        "never "
        "writes them.");
    cmd->callback([o, &exit_code] { exit_code = run_learn(*o); });
}

} // namespace rapport::cli

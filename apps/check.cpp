// `rapport check`: validates domain and rule files; warns where a simulated-user model leaves
// a situation without a liked action in some phase.
#include "apps/cli.hpp"

#include "rules/coverage.hpp"

namespace rapport::cli {

namespace {

std::string describe(const Situation& situation, const Schema& schema) {
    std::string s;
    for (std::size_t i = 0; i < schema.size(); ++i) {
        if (i > 0) s += ", ";
        s += schema.attribute(i).name + " = " + schema.attribute(i).values[situation[i]];
    }
    return s;
}

void warn_unliked_phases(const RuleBase& rules, const Schema& schema, const std::string& path,
                         Diagnostics& diagnostics) {
    const bool has_likes =
        std::any_of(rules.statements.begin(), rules.statements.end(),
                    [](const Statement& s) { return s.kind == StatementKind::like; });
    if (!has_likes) return;
    const Activity& activity = schema.activity();
    for (std::size_t p = 0; p < activity.phases.size(); ++p) {
        const auto coverage = like_coverage(rules, schema, p);
        if (coverage.result == CoverageResult::uncovered)
            diagnostics.add_file(Severity::warning, path,
                                 "no liked action in phase '" + activity.phases[p].name +
                                     "' when " + describe(coverage.example, schema));
        else if (coverage.result == CoverageResult::too_complex)
            diagnostics.add_file(Severity::note, path,
                                 "phase '" + activity.phases[p].name +
                                     "': too many rule combinations to check that every "
                                     "situation has a liked action");
    }
}

int run_check(const std::string& domain_path, const std::vector<std::string>& files) {
    Diagnostics diagnostics;
    std::vector<std::string> domains;
    std::vector<std::string> rule_files;
    for (const auto& f : files)
        (is_domain_path(f) ? domains : rule_files).push_back(f);
    if (domain_path.empty() && files.empty())
        throw UsageError("nothing to check: give --domain or files");
    if (!rule_files.empty() && domain_path.empty())
        throw UsageError("checking a rule file needs the domain: give --domain FILE.domain");
    bool ok = true;
    for (const auto& d : domains)
        ok = load_domain(d, diagnostics).has_value() && ok;
    if (!domain_path.empty()) {
        const auto domain = load_domain(domain_path, diagnostics);
        if (!domain) {
            ok = false;
        } else {
            for (const auto& r : rule_files) {
                const auto rules = load_rules(r, *domain, diagnostics);
                if (!rules) {
                    ok = false;
                    continue;
                }
                warn_unliked_phases(*rules, Schema(*domain, rules->activity), r, diagnostics);
            }
        }
    }
    print(diagnostics);
    return ok && !diagnostics.has_errors() ? success : input_error;
}

} // namespace

void add_check(CLI::App& app, int& exit_code) {
    auto* cmd = app.add_subcommand("check", "Validate domain files and rule files");
    auto domain = std::make_shared<std::string>();
    auto files = std::make_shared<std::vector<std::string>>();
    cmd->add_option("--domain", *domain,
                    "The domain file (.domain) that rule files are checked against");
    cmd->add_option("files", *files, "Domain files (.domain) and rule files to check");
    cmd->footer("Prints every diagnostic to stderr. Exit 0 when all files are valid, 1 when some "
                "file has an error, 2 for a wrong command line, 3 when a file cannot be read.");
    cmd->callback([domain, files, &exit_code] { exit_code = run_check(*domain, *files); });
}

} // namespace rapport::cli

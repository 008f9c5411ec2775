#include "apps/cli.hpp"

#include "grammar/reader.hpp"
#include "rules/limits.hpp"
#include "rules/printable.hpp"
#include "rules/rule_base.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>

namespace rapport::cli {

namespace {
// A bound as people write it: 1000000, not 1e+06.
std::string shown(double x) {
    char b[32];
    std::snprintf(b, sizeof b, std::abs(x) < 1e15 && x == std::floor(x) ? "%.0f" : "%g", x);
    return b;
}
} // namespace

CLI::Validator whole_number(std::uint64_t min, std::uint64_t max) {
    const std::string range = "[" + std::to_string(min) + ", " + std::to_string(max) + "]";
    return CLI::Validator(
        [min, max, range](const std::string& input) -> std::string {
            std::uint64_t value = 0;
            const char* end = input.data() + input.size();
            const auto [ptr, ec] = std::from_chars(input.data(), end, value);
            // Digits only, and no leading zero: CLI11 would read 010 as octal 8.
            const bool digits = !input.empty() &&
                                input.find_first_not_of("0123456789") == std::string::npos &&
                                (input[0] != '0' || input.size() == 1);
            if (!digits || ptr != end || ec != std::errc() || value < min || value > max)
                return "expected a whole number in " + range + ", found '" + input + "'";
            return {};
        },
        "in " + range);
}

CLI::Validator real_number(double min, double max, bool above_min) {
    const std::string range = (above_min ? "(" : "[") + shown(min) + ", " + shown(max) + "]";
    return CLI::Validator(
        [min, max, above_min, range](const std::string& input) -> std::string {
            const char* first = input.data() + (input.starts_with('+') ? 1 : 0);
            const char* end = input.data() + input.size();
            double value = 0;
            const auto [ptr, ec] = std::from_chars(first, end, value);
            if (first == end || ptr != end || ec != std::errc() || !std::isfinite(value) ||
                (above_min ? value <= min : value < min) || value > max)
                return "expected a number in " + range + ", found '" + input + "'";
            return {};
        },
        "in " + range);
}

CLI::Validator user_id_check() {
    return CLI::Validator(
        [](const std::string& input) -> std::string {
            if (is_rule_user_id(input)) return {};
            return "expected a user id of 1 to " + std::to_string(max_name_bytes) +
                   " letters, digits and '_', '.', '@', '-', found '" + printable(input) + "'";
        },
        "USER");
}

void print(const Diagnostics& diagnostics) {
    // A diagnostic quotes its input (a source line, a trace's field): control bytes in it are
    // shown escaped rather than obeyed by the terminal.
    for (const auto& d : diagnostics.items())
        std::fputs(printable(render(d), Layout::text).c_str(), stderr);
}

bool is_domain_path(const std::string& path) {
    return path.ends_with(".domain");
}

std::size_t choose_activity(const Domain& domain, const std::string& name, const std::string& why) {
    if (!name.empty()) {
        if (const auto a = domain.activity_index(name)) return *a;
        throw UsageError("unknown activity '" + name + "'");
    }
    if (domain.activities.size() == 1) return 0;
    throw UsageError(why + ": give --activity NAME");
}

kb::Notices upgrade_notice(const std::string& path) {
    return {[path](int from, int to) {
                std::fprintf(
                    stderr,
                    "rapport: upgrading the knowledge base %s from schema %d to %d (once)\n",
                    path.c_str(), from, to);
            },
            [](const std::string& kb_path, int timeout_ms) {
                std::fprintf(stderr,
                             "rapport: %s is locked by another writer; waiting for it (up to %g "
                             "s)\n",
                             kb_path.c_str(), timeout_ms / 1000.0);
            }};
}

std::optional<Domain> load_domain(const std::string& path, Diagnostics& diagnostics) {
    const auto file = grammar::load_source(path, diagnostics);
    if (!file) return std::nullopt;
    return grammar::read_domain(*file, diagnostics);
}

std::optional<RuleBase> load_rules(const std::string& path, const Domain& domain,
                                   Diagnostics& diagnostics) {
    const auto file = grammar::load_source(path, diagnostics);
    if (!file) return std::nullopt;
    return grammar::read_rules(*file, domain, diagnostics);
}

std::optional<RuleBase> read_rule_base(const std::vector<SourceFile>& files, const Domain& domain,
                                       Diagnostics& diagnostics) {
    std::optional<RuleBase> merged;
    bool ok = true;
    for (const auto& file : files) {
        auto rules = grammar::read_rules(file, domain, diagnostics);
        if (!rules) {
            ok = false;
            continue;
        }
        if (!merged) {
            merged = std::move(rules);
            continue;
        }
        if (rules->activity != merged->activity) {
            diagnostics.add_file(Severity::error, file.name,
                                 "rules for activity '" + domain.activities[rules->activity].name +
                                     "', but the first rule file is for '" +
                                     domain.activities[merged->activity].name + "'");
            ok = false;
            continue;
        }
        for (auto& s : rules->statements)
            merged->statements.push_back(std::move(s));
        // `learned by` says which learner wrote one file: a base merged from several files
        // names none, whichever learners wrote them (compile and policy do not ask).
        merged->learned_by = {};
    }
    if (!ok) return std::nullopt;
    return merged;
}

std::optional<RuleBase> load_rule_base(const std::vector<std::string>& paths, const Domain& domain,
                                       Diagnostics& diagnostics) {
    std::vector<SourceFile> files;
    bool ok = true;
    for (const auto& path : paths) {
        auto file = grammar::load_source(path, diagnostics);
        if (file)
            files.push_back(std::move(*file));
        else
            ok = false;
    }
    auto merged = read_rule_base(files, domain, diagnostics);
    return ok ? std::move(merged) : std::nullopt;
}

} // namespace rapport::cli

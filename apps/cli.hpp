// What every command shares: exit codes, printing diagnostics, loading the inputs.
#pragma once

#include "kb/knowledge_base.hpp"
#include "rules/diagnostic.hpp"
#include "rules/domain.hpp"
#include "rules/rule_base.hpp"

#include <CLI/CLI.hpp>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace rapport::cli {

// docs/formats.md#exit-codes
enum ExitCode : int { success = 0, input_error = 1, usage_error = 2, io_error = 3 };

// Prints diagnostics to stderr in the GNU form.
void print(const Diagnostics& diagnostics);

// A domain file read and checked, or nullopt with its diagnostics already in `diagnostics`.
std::optional<Domain> load_domain(const std::string& path, Diagnostics& diagnostics);
std::optional<RuleBase> load_rules(const std::string& path, const Domain& domain,
                                   Diagnostics& diagnostics);
// Rule files that must all describe one activity: one rule base, or nullopt. The base of one
// file keeps its `learned by`; a base merged from several has none.
// The same from files already read (what is compiled is then exactly what was hashed).
std::optional<RuleBase> read_rule_base(const std::vector<SourceFile>& files, const Domain& domain,
                                       Diagnostics& diagnostics);
std::optional<RuleBase> load_rule_base(const std::vector<std::string>& paths, const Domain& domain,
                                       Diagnostics& diagnostics);

bool is_domain_path(const std::string& path);

// What a command that may write passes when it opens a knowledge base: a line on stderr before
// an older schema is upgraded in place, since a large file takes a while, and one when it has
// waited a second for another writer. (A read-only open never upgrades: it asks for a writing
// command instead.)
kb::Notices upgrade_notice(const std::string& path);

// The activity named by --activity, or the domain's only one; UsageError otherwise, saying
// `why` one is needed.
std::size_t choose_activity(const Domain& domain, const std::string& name, const std::string& why);

// Range checks for numeric options, run when the command line is parsed (a refusal is exit 2 and
// says the range; the range also shows in --help). CLI11 alone lets NaN through a CLI::Range,
// reads `-5` into an unsigned option as 2^64 - 5 and `010` as octal 8: these take only decimal
// numbers. `whole_number`: digits only, no leading zero, in [min, max]. `real_number`: a finite
// decimal number in [min, max], or in (min, max] when `above_min` (NaN and infinities refused).
CLI::Validator whole_number(std::uint64_t min, std::uint64_t max);
CLI::Validator real_number(double min, double max, bool above_min = false);
// `--user ID`: a user id as a rule file writes it (rules/rule_base.hpp, is_rule_user_id).
CLI::Validator user_id_check();

// Thrown by a command for a wrong command line that CLI11 cannot see (exit 2).
struct UsageError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

// Every command registers itself on the top-level app and sets `exit_code` when it runs.
void add_check(CLI::App& app, int& exit_code);
void add_fmt(CLI::App& app, int& exit_code);
void add_ingest(CLI::App& app, int& exit_code);
void add_kb(CLI::App& app, int& exit_code);
void add_learn(CLI::App& app, int& exit_code);
void add_compile(CLI::App& app, int& exit_code);
void add_simulate(CLI::App& app, int& exit_code);
void add_review(CLI::App& app, int& exit_code);
void add_gen(CLI::App& app, int& exit_code);
void add_learn_dynamics(CLI::App& app, int& exit_code);
void add_diff(CLI::App& app, int& exit_code);
void add_serve(CLI::App& app, int& exit_code);
void add_evaluate(CLI::App& app, int& exit_code);

void add_policy(CLI::App& app, int& exit_code); // and explain

} // namespace rapport::cli

// The canonical form of domain and rule files (docs/formats.md#canonical-form), comments included.
// Printing is idempotent and read(print(x)) == x.
#pragma once

#include "rules/domain.hpp"
#include "rules/rule_base.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace rapport::grammar {

std::string print_domain(const Domain& domain);
// With `lines`, also the line (from 1) each of rules.statements is printed on, in its order:
// what reading the text back would give as the statements' origins.
std::string print_rules(const RuleBase& rules, const Domain& domain,
                        std::vector<std::uint32_t>* lines = nullptr);

// One statement on one line, without comments: `reward a when x = v => +1`.
std::string print_statement(const Statement& statement, const Schema& schema);
// A condition as written after `when`, or "" for a condition that holds everywhere.
std::string print_condition(const Condition& condition, const Schema& schema);
// The fewest digits that read back as the same double, always signed: +1, -0.5, +0.
std::string format_number(double value);
// The same for a probability, unsigned: 0.7.
std::string format_probability(double p);

} // namespace rapport::grammar

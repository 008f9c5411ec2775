// Checks on simulated-user models: is there a liked action in every phase of every situation?
#pragma once

#include "rules/rule_base.hpp"

#include <optional>

namespace rapport {

enum class CoverageResult { covered, uncovered, too_complex };

struct PhaseCoverage {
    CoverageResult result = CoverageResult::covered;
    Situation example; // a situation with no liked action, when uncovered
};

// Whether every situation satisfies some `like` rule of an action of `phase`. Works on the
// rules' conditions (splitting the space where a rule cuts it), not situation by situation,
// so it is fast on large domains; gives up as too_complex past a work budget.
PhaseCoverage like_coverage(const RuleBase& rules, const Schema& schema, std::size_t phase);

} // namespace rapport

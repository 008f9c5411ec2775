#include "rules/rule_base.hpp"

#include <algorithm>

namespace rapport {

bool canonical_less(const Schema& schema, const Statement& a, const Statement& b) {
    if (a.kind != b.kind) return a.kind < b.kind;
    if (a.action != b.action) return a.action < b.action;
    if (a.kind == StatementKind::important) return a.attributes < b.attributes;
    return Condition::compare(schema, a.condition, b.condition) < 0;
}

void RuleBase::normalize(const Schema& schema) {
    auto less = [&](const Statement& a, const Statement& b) {
        return canonical_less(schema, a, b);
    };
    // Rule files are kept canonical, so most are in order already: one pass instead of a sort.
    if (!std::is_sorted(statements.begin(), statements.end(), less))
        std::stable_sort(statements.begin(), statements.end(), less);
}

} // namespace rapport

#include "rules/rule_base.hpp"

#include "rules/limits.hpp"

#include <algorithm>

namespace rapport {

bool is_rule_user_id(std::string_view id) {
    return !id.empty() && id.size() <= max_name_bytes &&
           std::all_of(id.begin(), id.end(), [](char c) {
               return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                      c == '_' || c == '.' || c == '@' || c == '-';
           });
}

bool canonical_less(const Schema& schema, const Statement& a, const Statement& b) {
    if (a.kind != b.kind) return a.kind < b.kind;
    if (a.user != b.user) return a.user < b.user; // the group's rules first, then by user id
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

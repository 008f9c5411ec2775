#include "learn/learner.hpp"

#include "learn/learners.hpp"
#include "learn/robust.hpp"

#include <algorithm>

namespace rapport::learn {

std::optional<Algorithm> algorithm_named(std::string_view name) {
    if (name == "direct") return Algorithm::direct;
    if (name == "generalised") return Algorithm::generalised;
    if (name == "robust") return Algorithm::robust;
    return std::nullopt;
}

const char* algorithm_name(Algorithm a) {
    switch (a) {
    case Algorithm::direct:
        return "direct";
    case Algorithm::generalised:
        return "generalised";
    case Algorithm::robust:
        return "robust";
    }
    return "";
}

const char* algorithm_names() {
    return "direct, generalised or robust";
}

std::optional<Statement> Learner::deciding(std::size_t action, const Situation& situation) const {
    return most_specific(rule_base(Order::any), action, situation);
}

std::optional<Statement> most_specific(const RuleBase& rules, std::size_t action,
                                       const Situation& situation) {
    const Statement* best = nullptr;
    for (const auto& s : rules.statements) {
        if (s.kind != StatementKind::reward || s.action != action || !s.user.empty() ||
            !s.condition.matches(situation))
            continue;
        if (!best || s.condition.coverage() < best->condition.coverage()) best = &s;
    }
    if (!best) return std::nullopt;
    return *best;
}

std::unique_ptr<Learner> make_learner(Algorithm algorithm, const Schema& schema,
                                      const RuleBase& given) {
    // The learners learn the group's rules: rules about one user are no state of theirs (a
    // learned file keeps them as written, see session.cpp).
    const bool any_user = std::any_of(given.statements.begin(), given.statements.end(),
                                      [](const Statement& s) { return !s.user.empty(); });
    RuleBase group;
    if (any_user) {
        group = given;
        std::erase_if(group.statements, [](const Statement& s) { return !s.user.empty(); });
    }
    const RuleBase& initial = any_user ? group : given;
    switch (algorithm) {
    case Algorithm::direct:
        return make_direct_learner(schema, initial);
    case Algorithm::generalised:
        return make_generalised_learner(schema, initial);
    case Algorithm::robust:
        return make_robust_learner(schema, initial);
    }
    return nullptr;
}

} // namespace rapport::learn

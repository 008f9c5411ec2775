#include "engine/dynamics.hpp"

#include "engine/compiler.hpp"

#include <algorithm>
#include <limits>

namespace rapport::engine {

Dynamics::Dynamics(const Schema& schema, const RuleBase& rules)
    : schema_(schema)
    , by_action_(schema.activity().actions.size()) {
    require_activity_of(schema, rules);
    for (const auto& s : schema.activity().dynamics)
        by_action_[s.action].push_back(&s);
    for (const auto& s : rules.statements)
        if (s.kind == StatementKind::after) by_action_[s.action].push_back(&s);
    for (const auto& v : by_action_)
        empty_ = empty_ && v.empty();
}

std::vector<const Effect*> Dynamics::effects(const Situation& situation, std::size_t action) const {
    std::vector<const Effect*> out(schema_.size(), nullptr);
    std::vector<std::size_t> coverage(schema_.size(), SIZE_MAX);
    for (const Statement* s : by_action_[action]) {
        if (!s->condition.matches(situation)) continue;
        const std::size_t c = s->condition.coverage();
        for (const auto& e : s->effects)
            if (c <= coverage[e.attribute]) {
                coverage[e.attribute] = c;
                out[e.attribute] = &e;
            }
    }
    return out;
}

std::uint64_t Dynamics::max_successors(std::size_t action) const {
    std::vector<std::uint64_t> outcomes(schema_.size(), 1);
    for (const Statement* s : by_action_[action])
        for (const auto& e : s->effects) {
            std::uint64_t n = 0;
            for (const auto& [value, q] : e.outcomes)
                n += q != 0;
            outcomes[e.attribute] = std::max(outcomes[e.attribute], n);
        }
    std::uint64_t product = 1;
    for (const std::uint64_t n : outcomes) {
        if (n != 0 && product > std::numeric_limits<std::uint64_t>::max() / n)
            return std::numeric_limits<std::uint64_t>::max();
        product *= n;
    }
    return product;
}

std::uint64_t Dynamics::successors(const Situation& situation, std::size_t action) const {
    if (by_action_[action].empty()) return 1;
    std::uint64_t product = 1;
    for (const Effect* e : effects(situation, action)) {
        if (!e) continue;
        std::uint64_t n = 0;
        for (const auto& [value, q] : e->outcomes)
            n += q != 0;
        product *= n; // no more than next() makes
    }
    return product;
}

std::vector<std::pair<Situation, double>> Dynamics::next(const Situation& situation,
                                                         std::size_t action) const {
    std::vector<std::pair<Situation, double>> out{{situation, 1.0}};
    if (by_action_[action].empty()) return out;
    const auto effects = this->effects(situation, action);
    for (std::size_t x = 0; x < effects.size(); ++x) {
        if (!effects[x]) continue;
        std::vector<std::pair<Situation, double>> grown;
        for (const auto& [s, p] : out)
            for (const auto& [value, q] : effects[x]->outcomes) {
                if (q == 0) continue;
                Situation t = s;
                t[x] = static_cast<std::uint8_t>(value);
                grown.emplace_back(std::move(t), p * q);
            }
        out = std::move(grown);
    }
    return out;
}

} // namespace rapport::engine

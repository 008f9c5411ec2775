#include "engine/planner.hpp"

#include "engine/dynamics.hpp"
#include "rules/limits.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <stdexcept>
#include <string>

namespace rapport::engine {

namespace {

// What one plan may visit: the situations an action's dynamics lead to (next() makes them all
// at once) and the (situation, phase) pairs whose values it keeps. A domain file of 7 KB whose
// dynamics spread five attributes over 64 outcomes each leads to 10^9 situations a step; compile
// refuses such domains by their memory, and the planner is what answers them one situation at
// a time, so it refuses them too instead of allocating until the machine runs out.
constexpr std::uint64_t max_plan_successors = std::uint64_t{1} << 20;
constexpr std::size_t max_plan_values = std::size_t{1} << 21; // some 250 MB of memo

// V of (situation, phase) over the states its actions reach, memoised.
class Reachable {
public:
    Reachable(const Schema& schema, const RuleBase& rules, Combine combine, double discount,
              std::string_view user)
        : schema_(schema)
        , rules_(rules)
        , combine_(combine)
        , discount_(discount)
        , user_(user)
        , dynamics_(schema, rules) {
        const Activity& activity = schema.activity();
        // value() recurses once per phase; the domain reader holds files to this limit.
        if (activity.phases.size() > max_phases_per_activity)
            throw std::invalid_argument("planner: activity '" + activity.name + "' has more than " +
                                        std::to_string(max_phases_per_activity) + " phases");
        for (std::size_t a = 0; a < activity.actions.size(); ++a)
            if (dynamics_.max_successors(a) > max_plan_successors)
                throw std::invalid_argument(
                    "planner: the dynamics after action '" + activity.actions[a].name +
                    "' can lead to " + std::to_string(dynamics_.max_successors(a)) +
                    " situations; the limit is " + std::to_string(max_plan_successors));
    }

    const Dynamics& dynamics() const { return dynamics_; }
    std::string_view user() const { return user_; }

    double value(const Situation& s, std::size_t phase) {
        if (phase == schema_.activity().phases.size()) return 0;
        const auto key = std::make_pair(std::string(s.begin(), s.end()), phase);
        if (const auto it = memo_.find(key); it != memo_.end()) return it->second;
        double best = -std::numeric_limits<double>::infinity();
        for (const auto& a : evaluate_phase(schema_, rules_, s, phase, combine_, user_))
            if (a.valid) best = std::max(best, a.reward + discount_ * expected(s, phase, a.action));
        const double v = best == -std::numeric_limits<double>::infinity() ? 0 : best;
        if (memo_.size() >= max_plan_values)
            throw std::invalid_argument("planner: the plan reaches more than " +
                                        std::to_string(max_plan_values) +
                                        " situations and phases through the dynamics");
        memo_.emplace(key, v);
        return v;
    }

    // The expected value of the next phase after `action`.
    double expected(const Situation& s, std::size_t phase, std::size_t action) {
        double total = 0;
        for (const auto& [next, p] : dynamics_.next(s, action))
            total += p * value(next, phase + 1);
        return total;
    }

private:
    const Schema& schema_;
    const RuleBase& rules_;
    Combine combine_;
    double discount_;
    std::string_view user_;
    Dynamics dynamics_;
    // Keyed by the situation's bytes as a string: GCC 12 at -O3 warns falsely
    // (-Wstringop-overread) on comparing vectors of bytes inside a map.
    std::map<std::pair<std::string, std::size_t>, double> memo_;
};

// The phase's actions with their Q values and the best of them, in situation `s`.
PhasePlan plan_with(Reachable& reachable, const Schema& schema, const RuleBase& rules,
                    const Situation& s, std::size_t p, Combine combine, double discount,
                    double tie_tolerance) {
    PhasePlan pp;
    pp.phase = p;
    pp.situation = s;
    pp.actions = evaluate_phase(schema, rules, s, p, combine, reachable.user());
    double best = -std::numeric_limits<double>::infinity();
    for (const auto& a : pp.actions) {
        const double q = a.reward + discount * reachable.expected(s, p, a.action);
        pp.q.push_back(q);
        pp.effects.push_back(reachable.dynamics().effects(s, a.action));
        if (a.valid) best = std::max(best, q);
    }
    // A phase where nothing is allowed ends the activity (V = 0), as a state without choices.
    const bool any = best > -std::numeric_limits<double>::infinity();
    for (std::size_t k = 0; k < pp.actions.size(); ++k)
        if (any && pp.actions[k].valid && pp.q[k] >= best - tie_tolerance * (1 + std::abs(best)))
            pp.best.push_back(pp.actions[k].action);
    pp.value = any ? best : 0;
    return pp;
}

} // namespace

SituationPlan plan_situation(const Schema& schema, const RuleBase& rules,
                             const Situation& situation, Combine combine, double discount,
                             std::string_view user, double tie_tolerance) {
    const Activity& activity = schema.activity();
    SituationPlan plan{situation, {}};
    Reachable reachable(schema, rules, combine, discount, user);
    Situation s = situation;
    for (std::size_t p = 0; p < activity.phases.size(); ++p) {
        plan.phases.push_back(
            plan_with(reachable, schema, rules, s, p, combine, discount, tie_tolerance));
        // With nothing allowed the activity ends here; later phases are planned as the table
        // plans their states, in the same context.
        if (plan.phases.back().best.empty()) continue;
        // On to the likeliest context after the chosen action.
        const auto next = reachable.dynamics().next(s, plan.phases.back().best.front());
        s = std::max_element(next.begin(), next.end(), [](const auto& x, const auto& y) {
                return x.second < y.second;
            })->first;
    }
    return plan;
}

PhasePlan plan_phase(const Schema& schema, const RuleBase& rules, const Situation& situation,
                     std::size_t phase, Combine combine, double discount, std::string_view user,
                     double tie_tolerance) {
    Reachable reachable(schema, rules, combine, discount, user);
    return plan_with(reachable, schema, rules, situation, phase, combine, discount, tie_tolerance);
}

} // namespace rapport::engine

#include "engine/planner.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace rapport::engine {

SituationPlan plan_situation(const Schema& schema, const RuleBase& rules,
                             const Situation& situation, Combine combine, double discount,
                             double tie_tolerance) {
    const Activity& activity = schema.activity();
    SituationPlan plan{situation, {}};
    plan.phases.resize(activity.phases.size());
    // Backwards along the chain, as the table solver's backward pass: a phase where nothing
    // is allowed ends the activity (V = 0), as a state without choices does.
    double next_value = 0;
    for (std::size_t p = activity.phases.size(); p-- > 0;) {
        PhasePlan& pp = plan.phases[p];
        pp.phase = p;
        pp.actions = evaluate_phase(schema, rules, situation, p, combine);
        double best = -std::numeric_limits<double>::infinity();
        for (const auto& a : pp.actions) {
            const double q = a.reward + discount * next_value;
            pp.q.push_back(q);
            if (a.valid) best = std::max(best, q);
        }
        const bool any = best > -std::numeric_limits<double>::infinity();
        for (std::size_t k = 0; k < pp.actions.size(); ++k)
            if (any && pp.actions[k].valid &&
                pp.q[k] >= best - tie_tolerance * (1 + std::abs(best)))
                pp.best.push_back(pp.actions[k].action);
        pp.value = any ? best : 0;
        next_value = pp.value;
    }
    return plan;
}

} // namespace rapport::engine

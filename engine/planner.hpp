// Planning one situation at a time. Without dynamics the context is fixed during an activity,
// so a situation's phases form a chain that no other situation's reaches; with dynamics, the
// states its actions can reach. Solving those alone is exact, and answers for domains far too
// large to tabulate. The plan reported follows the likeliest context from phase to phase.
#pragma once

#include "engine/compiler.hpp"

#include <vector>

namespace rapport::engine {

struct PhasePlan {
    std::size_t phase = 0;
    Situation situation; // the context this phase is planned in (the likeliest)
    std::vector<std::vector<const Effect*>> effects; // per action: what it does to the context
    std::vector<ActionReward> actions;               // in the phase's declaration order
    std::vector<double> q;         // per entry of `actions`; meaningless when invalid
    std::vector<std::size_t> best; // the best valid actions (ties), ascending; empty if none
    double value = 0;              // V of this phase state
};

struct SituationPlan {
    Situation situation;
    std::vector<PhasePlan> phases;
};

// `user`: whose rules about one user apply (engine/compiler.hpp); empty: the group's only.
SituationPlan plan_situation(const Schema& schema, const RuleBase& rules,
                             const Situation& situation, Combine combine, double discount,
                             std::string_view user = {}, double tie_tolerance = 1e-9);

// One phase planned in a situation the caller knows (a robot's current context), not the one
// plan_situation predicts for it; the later phases' values follow the dynamics from there.
PhasePlan plan_phase(const Schema& schema, const RuleBase& rules, const Situation& situation,
                     std::size_t phase, Combine combine, double discount,
                     std::string_view user = {}, double tie_tolerance = 1e-9);

} // namespace rapport::engine

#include "engine/mdp.hpp"

#include "engine/dynamics.hpp"

#include <stdexcept>

namespace rapport::engine {

MdpBuilder::MdpBuilder(std::uint64_t states, std::size_t actions) {
    mdp_.states = states;
    mdp_.actions = actions;
    mdp_.first_choice.reserve(states + 1);
    mdp_.first_choice.push_back(0);
}

void MdpBuilder::add_choice(std::uint64_t state, std::size_t action, double reward,
                            const std::vector<std::pair<std::uint64_t, double>>& successors) {
    if (state < next_state_ || state >= mdp_.states)
        throw std::logic_error("MdpBuilder: states out of order");
    while (next_state_ < state) {
        mdp_.first_choice.push_back(mdp_.choices());
        ++next_state_;
    }
    const std::int64_t row = mdp_.choices();
    mdp_.choice_action.push_back(static_cast<std::uint32_t>(action));
    mdp_.choice_reward.push_back(reward);
    for (const auto& [next, p] : successors)
        entries_.emplace_back(row, static_cast<std::int64_t>(next), p);
}

Mdp MdpBuilder::build() {
    while (mdp_.first_choice.size() < mdp_.states + 1)
        mdp_.first_choice.push_back(mdp_.choices());
    mdp_.first_choice.back() = mdp_.choices();
    mdp_.transitions.resize(mdp_.choices(), static_cast<std::int64_t>(mdp_.states));
    mdp_.transitions.setFromTriplets(entries_.begin(), entries_.end());
    mdp_.transitions.makeCompressed();
    entries_.clear();
    return std::move(mdp_);
}

Mdp build_phase_mdp(const StateSpace& space, const CompiledRewards& compiled,
                    const Dynamics* dynamics) {
    const std::size_t actions = space.schema().activity().actions.size();
    MdpBuilder builder(space.states(), actions);
    const std::size_t phases = space.phases();
    const bool moving = dynamics && !dynamics->empty();
    std::vector<std::pair<std::uint64_t, double>> successors;
    for (std::uint64_t s = 0; s + 1 < space.states(); ++s) {
        const std::size_t phase = space.phase_of(s);
        const bool last = phase + 1 == phases;
        const auto row = static_cast<Eigen::Index>(s);
        const Situation situation = moving ? space.situation(space.situation_of(s)) : Situation{};
        for (const std::size_t a : space.schema().activity().phases[phase].actions) {
            if (!compiled.valid(row, static_cast<Eigen::Index>(a))) continue;
            successors.clear();
            if (last) {
                successors.emplace_back(space.final_state(), 1.0);
            } else if (!moving) {
                successors.emplace_back(s + 1, 1.0);
            } else {
                for (const auto& [next, p] : dynamics->next(situation, a))
                    successors.emplace_back(space.state(space.index(next), phase + 1), p);
            }
            builder.add_choice(s, a, compiled.rewards(row, static_cast<Eigen::Index>(a)),
                               successors);
        }
    }
    return builder.build();
}
} // namespace rapport::engine

// A Markov decision process in sparse form: per state, its valid actions ("choices"), each
// with a reward and a distribution over next states (one row of the Eigen transition matrix).
#pragma once

#include "engine/compiler.hpp"
#include "engine/types.hpp"

#include <cstdint>
#include <utility>
#include <vector>

namespace rapport::engine {

struct Mdp {
    std::uint64_t states = 0;
    std::size_t actions = 0;
    std::vector<std::int64_t> first_choice; // states + 1 offsets into the choice arrays
    std::vector<std::uint32_t> choice_action;
    std::vector<double> choice_reward;
    Transitions transitions; // choices x states

    std::int64_t choices() const { return static_cast<std::int64_t>(choice_action.size()); }
};

// Builds an Mdp state by state, choices in order. Probabilities of a choice must sum to 1.
class MdpBuilder {
public:
    MdpBuilder(std::uint64_t states, std::size_t actions);
    // Choices of a state must be added before those of any later state.
    void add_choice(std::uint64_t state, std::size_t action, double reward,
                    const std::vector<std::pair<std::uint64_t, double>>& successors);
    Mdp build();

private:
    Mdp mdp_;
    std::uint64_t next_state_ = 0;
    std::vector<Eigen::Triplet<double, std::int64_t>> entries_;
};

class Dynamics;

// The paper's MDP: each valid action of a phase moves to the next phase, with the context
// unchanged or, given dynamics, moved as they say; after the last phase, the final state.
Mdp build_phase_mdp(const StateSpace& space, const CompiledRewards& compiled,
                    const Dynamics* dynamics = nullptr);

} // namespace rapport::engine

// A Markov decision process in sparse form: per state, its valid actions ("choices"), each
// with a reward and a distribution over next states (one row of the Eigen transition matrix).
#pragma once

#include "engine/compiler.hpp"
#include "engine/types.hpp"

#include <cstdint>
#include <utility>
#include <vector>

namespace rapport::engine {

// What is known of the order of an MDP's states: MdpBuilder finds it as the choices come, so
// that solve() makes no pass over the transitions to find an order for an acyclic MDP.
enum class StateOrder {
    unknown,  // solve() looks for a topological order itself
    upwards,  // every transition leads to a higher state: the reverse index order is topological
    by_phase, // every transition leads from state s to a later phase (s % phases) or to the
              // last state, which has no choices: phase by phase from the last is topological
};

struct Mdp {
    std::uint64_t states = 0;
    std::size_t actions = 0;
    std::vector<std::int64_t> first_choice; // states + 1 offsets into the choice arrays
    std::vector<std::uint32_t> choice_action;
    std::vector<double> choice_reward;
    Transitions transitions; // choices x states
    // As MdpBuilder found it; who changes the transitions later must keep it true (new
    // rewards do), since solve() trusts it.
    StateOrder order = StateOrder::unknown;
    std::uint64_t phases = 0; // with StateOrder::by_phase

    std::int64_t choices() const { return static_cast<std::int64_t>(choice_action.size()); }
};

// Builds an Mdp state by state, choices in order. Probabilities of a choice sum to 1 for a
// distribution.
// The transitions are kept as the compressed rows they become (16 bytes a successor, copied
// once into the matrix by build()), never as triplets.
class MdpBuilder {
public:
    MdpBuilder(std::uint64_t states, std::size_t actions);
    // Optional: the number of choices and successors to come, so that nothing grows past them.
    void reserve(std::uint64_t choices, std::uint64_t successors);
    // States laid out as situation * phases + phase, the last one final: build() records
    // StateOrder::by_phase if every transition turned out to lead to a later phase or to the
    // final state (and the MDP does not lead upwards, which solves with better locality).
    void by_phase(std::uint64_t phases);
    // Choices of a state must be added before those of any later state. A successor named
    // twice has the sum of its probabilities. Throws std::invalid_argument, adding nothing, for
    // an action past `actions`, a reward that is not finite, a successor past the last state or
    // a probability that is not finite or is negative (their sum is not checked: rows that leak
    // are solved too, engine/solver.cpp).
    void add_choice(std::uint64_t state, std::size_t action, double reward,
                    const std::vector<std::pair<std::uint64_t, double>>& successors);
    Mdp build();

private:
    Mdp mdp_;
    std::uint64_t next_state_ = 0;
    bool upwards_ = true;        // every successor so far above its state
    bool phase_ordered_ = false; // with by_phase(): every successor so far in a later phase
    std::vector<std::int64_t> row_start_{0}; // per choice, into next_ and probability_
    std::vector<std::int64_t> next_;
    std::vector<double> probability_;
    std::vector<std::pair<std::uint64_t, double>> sorted_; // add_choice's scratch
};

// Bytes a phase MDP and its solution take at most, before they are built: `choices` valid
// actions over all states and `successors` transitions (one a choice without dynamics).
std::uint64_t phase_mdp_bytes(std::uint64_t states, std::uint64_t choices,
                              std::uint64_t successors);

class Dynamics;

// The paper's MDP: each valid action of a phase moves to the next phase, with the context
// unchanged or, given dynamics, moved as they say; after the last phase, the final state.
Mdp build_phase_mdp(const StateSpace& space, const CompiledRewards& compiled,
                    const Dynamics* dynamics = nullptr);

} // namespace rapport::engine

// The reward compiler: rule bases to the reward table R and the validity mask (paper §V).
// A valid action starts at 0 (the default reward only enforces the phase order); a matching
// `forbid` makes it invalid; of the matching `reward` rules the most specific (covering the
// fewest situations) decides, equally specific ones averaged, or all summed with Combine::sum.
#pragma once

#include "engine/state_space.hpp"
#include "engine/types.hpp"
#include "rules/rule_base.hpp"

#include <cstdint>
#include <vector>

namespace rapport::engine {

enum class Combine { most_specific, sum };

struct CompiledRewards {
    RewardTable rewards; // states x actions
    ValidMask valid;
};

// Bytes of the tables for a state space (rewards and mask), saturating.
std::uint64_t table_bytes(const StateSpace& space);

// The most the tables of one rule base may take: `compile` and `simulate` refuse a domain whose
// tables would pass it, before allocating anything.
inline constexpr std::uint64_t max_table_bytes = 2ULL << 30;

// Walks each rule's own coverage; never tests every rule against every state.
CompiledRewards compile_rewards(const StateSpace& space, const RuleBase& rules, Combine combine);
// The same into earlier tables: tables of the same shape are overwritten where they are, so
// that compiling again touches no new memory.
void compile_rewards(const StateSpace& space, const RuleBase& rules, Combine combine,
                     CompiledRewards& into);

// The reward of every action of one phase in one situation, and why.
struct ActionReward {
    std::size_t action = 0;
    bool valid = true;
    double reward = 0;
    std::vector<const Statement*> forbidden_by;
    std::vector<const Statement*> matched; // every matching reward rule
    std::vector<const Statement*> decided; // the rules that set the reward
};
std::vector<ActionReward> evaluate_phase(const Schema& schema, const RuleBase& rules,
                                         const Situation& situation, std::size_t phase,
                                         Combine combine);

} // namespace rapport::engine

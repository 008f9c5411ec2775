// The reward compiler: rule bases to the reward table R and the validity mask (paper §V).
// A valid action starts at 0 (the default reward only enforces the phase order); a matching
// `forbid` makes it invalid; of the matching `reward` rules the most specific (covering the
// fewest situations) decides, equally specific ones averaged, or all summed with Combine::sum.
// Rules about one user (`for user ID`) apply only when compiling for that user, and are more
// specific than any rule about the group: where one of the user's reward rules of an action
// matches, the most specific of the user's decide, whatever the group's say; the user's
// forbids add to the group's; with Combine::sum the user's rewards are summed in too. Compiling
// for no user (an empty id), or for a user without rules, gives the group's tables.
#pragma once

#include "engine/state_space.hpp"
#include "engine/types.hpp"
#include "rules/rule_base.hpp"

#include <cstdint>
#include <string_view>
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

// Throws std::invalid_argument unless `rules` are for the schema's activity: their actions'
// indices are into its actions.
void require_activity_of(const Schema& schema, const RuleBase& rules);

// Walks each rule's own coverage; never tests every rule against every state. The rules must
// be for the space's activity (require_activity_of).
CompiledRewards compile_rewards(const StateSpace& space, const RuleBase& rules, Combine combine,
                                std::string_view user = {});
// The same into earlier tables: tables of the same shape are overwritten where they are, so
// that compiling again touches no new memory.
void compile_rewards(const StateSpace& space, const RuleBase& rules, Combine combine,
                     CompiledRewards& into, std::string_view user = {});

// Whether a statement holds for `user` (empty: the group): a group rule holds for everyone, a
// rule about one user only for that user.
inline bool applies_to(const Statement& s, std::string_view user) {
    return s.user.empty() || s.user == user;
}

// Whether the rule base holds some rule about `user` (false for an empty id).
bool has_rules_for(const RuleBase& rules, std::string_view user);

// The reward of every action of one phase in one situation, and why. Throws
// std::invalid_argument for rules of another activity, a phase past the activity's last, or a
// situation that is not one of the schema's (its size, or a value past its attribute's).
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
                                         Combine combine, std::string_view user = {});

} // namespace rapport::engine

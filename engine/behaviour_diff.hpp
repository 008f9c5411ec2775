// What a change of rule files does to the robot's behaviour: the situations whose chosen action
// (or tie set) changes, per phase, summarised as a few conditions, and the rewards that changed
// without changing a choice.
//
// It never tabulates the situations. The rules' conditions cut the situation space into
// regions, products of value sets per attribute, in which every rule of both rule bases matches
// everywhere or nowhere, so rewards and validity are constant on each region.
// - Without dynamics a phase's choice is its rewards' alone: each phase gets a partition of its
//   own actions' rules, refined only inside the conditions of the rules that differ between the
//   two sides (outside them nothing can change).
// - With dynamics (an `after` statement of an action before the last phase), one partition of
//   every rule and `after` statement, refined further until every action takes each whole
//   region, for each combination of its outcomes, into a single region: then the solved MDP's
//   values are constant on regions too, and the phases are solved backwards region by region.
// The old and new policies are then compared region by region; the result equals comparing the
// full compiled policies (tests/engine/test_behaviour_diff.cpp checks it on random models).
#pragma once

#include "engine/compiler.hpp"
#include "rules/limits.hpp"
#include "rules/rule_base.hpp"

#include <compare>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace rapport::engine {

// A number of situations, exact at any size (a domain may have more than 2^128 of them).
class Count {
public:
    Count() = default;
    explicit Count(std::uint64_t n);

    bool is_zero() const { return limbs_.empty(); }
    Count& operator+=(const Count& other);
    Count& operator*=(std::uint32_t factor);
    friend std::strong_ordering operator<=>(const Count& a, const Count& b);
    friend bool operator==(const Count& a, const Count& b) = default;

    // Decimal digits: "8916100448256"; grouped: "8,916,100,448,256".
    std::string str() const;
    std::string grouped() const;
    // this / whole, as a double (exact enough for a percentage at any size).
    double share_of(const Count& whole) const;

private:
    std::vector<std::uint32_t> limbs_; // little-endian base 2^32, no leading zero limbs
};

// The situations a condition covers, exactly.
Count count_situations(const Condition& condition);

struct DiffOptions {
    Combine combine = Combine::most_specific;
    double discount = default_discount;
    double tie_tolerance = 1e-9; // as the solver and the planner report ties
    std::size_t max_regions = 1'000'000;
};

// One condition of a summary and the situations it covers. The conditions of one summary may
// overlap; together they cover exactly the summarised situations.
struct CoveredCondition {
    Condition condition;
    Count situations;
};

// The situations of one phase whose choice goes from one tie set to another.
struct ChoiceChange {
    std::vector<std::size_t> from, to; // action indices, ascending; empty: nothing is allowed
    Count situations;
    std::vector<CoveredCondition> conditions;
};

// What one action is worth in a phase state: forbidden, or its reward (as the rules give it,
// before the table stores it as a float).
struct RewardValue {
    bool valid = true;
    double reward = 0;
    bool operator==(const RewardValue&) const = default;
};

// The situations of one phase whose choice stays but where one action's reward changes.
struct RewardChange {
    std::size_t action = 0;
    RewardValue from, to;
    Count situations;
    std::vector<CoveredCondition> conditions;
};

struct PhaseDiff {
    std::size_t phase = 0;
    Count changed; // situations whose choice changes
    std::vector<ChoiceChange> changes;
    Count rewards_changed; // situations whose choice stays while some reward changes
    std::vector<RewardChange> reward_changes;
};

struct BehaviourDiff {
    Count situations;              // of the schema: the same in every phase
    std::vector<PhaseDiff> phases; // every phase, in declaration order
    std::size_t regions = 0;       // the partition the comparison worked on

    // No choice changed in any situation and phase.
    bool same() const;
};

// Thrown when the rules cut the situations into more than DiffOptions::max_regions regions.
struct DiffLimit : std::runtime_error {
    using std::runtime_error::runtime_error;
};

// Compares the behaviour of two rule bases of the schema's activity (either may have no
// statements), with the domain's dynamics and each rule base's own `after` statements.
BehaviourDiff diff_behaviour(const Schema& schema, const RuleBase& old_rules,
                             const RuleBase& new_rules, const DiffOptions& options = {});

} // namespace rapport::engine

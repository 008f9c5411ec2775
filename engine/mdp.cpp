#include "engine/mdp.hpp"

#include "engine/dynamics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace rapport::engine {

MdpBuilder::MdpBuilder(std::uint64_t states, std::size_t actions) {
    mdp_.states = states;
    mdp_.actions = actions;
    mdp_.first_choice.reserve(states + 1);
    mdp_.first_choice.push_back(0);
}

void MdpBuilder::reserve(std::uint64_t choices, std::uint64_t successors) {
    mdp_.choice_action.reserve(choices);
    mdp_.choice_reward.reserve(choices);
    row_start_.reserve(choices + 1);
    next_.reserve(successors);
    probability_.reserve(successors);
}

void MdpBuilder::by_phase(std::uint64_t phases) {
    if (phases == 0) throw std::logic_error("MdpBuilder: no phases");
    // The order is checked choice by choice as they come: choices added before would go
    // unchecked, and solve() trusts the order it records.
    if (mdp_.choices() > 0 || mdp_.phases != 0)
        throw std::logic_error("MdpBuilder: by_phase() once, before the first choice");
    mdp_.phases = phases;
    phase_ordered_ = true;
}

void MdpBuilder::add_choice(std::uint64_t state, std::size_t action, double reward,
                            const std::vector<std::pair<std::uint64_t, double>>& successors) {
    if (state < next_state_ || state >= mdp_.states)
        throw std::logic_error("MdpBuilder: states out of order");
    // Checked before anything is added, so that a choice refused leaves the builder as it was.
    // The solvers index V by the successors and would read past it.
    const auto refuse = [&](const std::string& why) {
        throw std::invalid_argument("MdpBuilder: state " + std::to_string(state) + ", action " +
                                    std::to_string(action) + ": " + why);
    };
    if (action >= mdp_.actions)
        refuse("no such action (the MDP has " + std::to_string(mdp_.actions) + ")");
    if (!std::isfinite(reward)) refuse("the reward is not a finite number");
    for (const auto& [next, p] : successors) {
        if (next >= mdp_.states)
            refuse("successor " + std::to_string(next) + " is past the last state, " +
                   std::to_string(mdp_.states - 1));
        if (!std::isfinite(p) || p < 0)
            refuse("the probability of successor " + std::to_string(next) +
                   " is not a finite number at least 0");
    }
    // A compressed row lists its columns in increasing order, each once: merged in the scratch
    // first, so that a sum refused leaves the builder as it was.
    sorted_.assign(successors.begin(), successors.end());
    std::sort(sorted_.begin(), sorted_.end(),
              [](const auto& a, const auto& b) { return a.first < b.first; });
    std::size_t kept = 0;
    for (std::size_t i = 0; i < sorted_.size(); ++i)
        if (kept > 0 && sorted_[i].first == sorted_[kept - 1].first)
            sorted_[kept - 1].second += sorted_[i].second;
        else
            sorted_[kept++] = sorted_[i];
    sorted_.resize(kept);
    for (const auto& [next, p] : sorted_)
        if (!std::isfinite(p))
            refuse("the probabilities of successor " + std::to_string(next) +
                   ", named more than once, sum past a finite number");
    while (next_state_ < state) {
        mdp_.first_choice.push_back(mdp_.choices());
        ++next_state_;
    }
    mdp_.choice_action.push_back(static_cast<std::uint32_t>(action));
    mdp_.choice_reward.push_back(reward);
    for (const auto& [next, p] : sorted_) {
        next_.push_back(static_cast<std::int64_t>(next));
        probability_.push_back(p);
    }
    // Checked here, where the successors are at hand, instead of by a pass of the solver.
    if (!sorted_.empty()) upwards_ = upwards_ && sorted_.front().first > state;
    if (phase_ordered_) {
        const std::uint64_t final = mdp_.states - 1, phase = state % mdp_.phases;
        phase_ordered_ = state != final;
        for (const auto& successor : sorted_)
            phase_ordered_ = phase_ordered_ &&
                             (successor.first == final || successor.first % mdp_.phases > phase);
    }
    row_start_.push_back(static_cast<std::int64_t>(next_.size()));
}

Mdp MdpBuilder::build() {
    while (mdp_.first_choice.size() < mdp_.states + 1)
        mdp_.first_choice.push_back(mdp_.choices());
    mdp_.first_choice.back() = mdp_.choices();
    auto& t = mdp_.transitions;
    t.resize(mdp_.choices(), static_cast<std::int64_t>(mdp_.states));
    t.resizeNonZeros(static_cast<Eigen::Index>(next_.size()));
    // Each array is freed as soon as it is copied, to keep the peak low.
    std::copy(row_start_.begin(), row_start_.end(), t.outerIndexPtr());
    std::vector<std::int64_t>().swap(row_start_);
    std::copy(next_.begin(), next_.end(), t.innerIndexPtr());
    std::vector<std::int64_t>().swap(next_);
    std::copy(probability_.begin(), probability_.end(), t.valuePtr());
    std::vector<double>().swap(probability_);
    row_start_.push_back(0);
    mdp_.order = upwards_         ? StateOrder::upwards
                 : phase_ordered_ ? StateOrder::by_phase
                                  : StateOrder::unknown;
    if (mdp_.order != StateOrder::by_phase) mdp_.phases = 0;
    return std::move(mdp_);
}

std::uint64_t phase_mdp_bytes(std::uint64_t states, std::uint64_t choices,
                              std::uint64_t successors) {
    // Per state: first_choice, and the solution's V and policy. Per choice: its action, its
    // reward, its row start (twice while building) and the solution's Q. Per successor: column
    // and probability, twice while build() copies them.
    constexpr std::uint64_t per_state = 8 + 8 + 8, per_choice = 4 + 8 + 16 + 8, per_successor = 32;
    const std::uint64_t max = std::numeric_limits<std::uint64_t>::max();
    if (states > max / 64 || choices > max / 64 || successors > max / 64) return max;
    return states * per_state + choices * per_choice + successors * per_successor;
}

Mdp build_phase_mdp(const StateSpace& space, const CompiledRewards& compiled,
                    const Dynamics* dynamics) {
    const std::size_t actions = space.schema().activity().actions.size();
    MdpBuilder builder(space.states(), actions);
    const std::size_t phases = space.phases();
    builder.by_phase(phases); // each action moves to the next phase, the last to the final state
    const bool moving = dynamics && !dynamics->empty();
    // The exact number of choices and successors: reserving them keeps the arrays from growing
    // to twice their size.
    std::uint64_t choices = 0, successor_count = 0;
    for (std::uint64_t s = 0; s + 1 < space.states(); ++s) {
        const Situation situation = moving ? space.situation(space.situation_of(s)) : Situation{};
        for (const std::size_t a : space.schema().activity().phases[space.phase_of(s)].actions)
            if (compiled.valid(static_cast<Eigen::Index>(s), static_cast<Eigen::Index>(a))) {
                ++choices;
                const bool last = space.phase_of(s) + 1 == phases;
                successor_count += moving && !last ? dynamics->successors(situation, a) : 1;
            }
    }
    builder.reserve(choices, successor_count);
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

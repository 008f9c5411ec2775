// The MDP's states (paper §V): every combination of profile values, the activity's context
// values and its phase, plus a final state once the last phase is done. A dense mixed-radix
// index: state = situation * phases + phase, the first attribute most significant.
#pragma once

#include "rules/domain.hpp"

#include <cstdint>
#include <optional>
#include <string>

namespace rapport::engine {

class StateSpace {
public:
    explicit StateSpace(const Schema& schema);

    const Schema& schema() const { return schema_; }
    // Whether the number of states fits in 64 bits; tables need far less.
    bool countable() const { return countable_; }
    std::uint64_t situations() const { return situations_; }
    std::uint64_t phases() const { return phases_; }
    std::uint64_t states() const { return situations_ * phases_ + 1; }
    std::uint64_t final_state() const { return states() - 1; }
    std::uint64_t state(std::uint64_t situation, std::size_t phase) const {
        return situation * phases_ + phase;
    }
    std::uint64_t situation_of(std::uint64_t state) const { return state / phases_; }
    std::size_t phase_of(std::uint64_t state) const {
        return static_cast<std::size_t>(state % phases_);
    }

    std::uint64_t index(const Situation& situation) const;
    Situation situation(std::uint64_t index) const;
    // "age=child gender=female ... phase=room", or "final".
    std::string label(std::uint64_t state) const;
    std::string situation_label(const Situation& situation) const;

private:
    const Schema& schema_;
    std::uint64_t situations_ = 1;
    std::uint64_t phases_ = 1;
    bool countable_ = true;
};

} // namespace rapport::engine

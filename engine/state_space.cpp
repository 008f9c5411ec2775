#include "engine/state_space.hpp"

#include <limits>

namespace rapport::engine {

StateSpace::StateSpace(const Schema& schema)
    : schema_(schema)
    , phases_(schema.activity().phases.size()) {
    constexpr auto max = std::numeric_limits<std::uint64_t>::max();
    for (std::size_t i = 0; i < schema.size(); ++i) {
        const std::uint64_t k = schema.cardinality(i);
        if (situations_ > max / k)
            countable_ = false;
        else
            situations_ *= k;
    }
    if (countable_ && situations_ > (max - 1) / phases_) countable_ = false;
}

std::uint64_t StateSpace::index(const Situation& s) const {
    std::uint64_t n = 0;
    for (std::size_t i = 0; i < schema_.size(); ++i)
        n = n * schema_.cardinality(i) + s[i];
    return n;
}

Situation StateSpace::situation(std::uint64_t index) const {
    Situation s(schema_.size());
    for (std::size_t i = schema_.size(); i-- > 0;) {
        s[i] = static_cast<std::uint8_t>(index % schema_.cardinality(i));
        index /= schema_.cardinality(i);
    }
    return s;
}

std::string StateSpace::situation_label(const Situation& s) const {
    std::string out;
    for (std::size_t i = 0; i < schema_.size(); ++i) {
        if (i > 0) out += ' ';
        out += schema_.attribute(i).name + '=' + schema_.attribute(i).values[s[i]];
    }
    return out;
}

std::string StateSpace::label(std::uint64_t state) const {
    if (state == final_state()) return "final";
    std::string out = situation_label(situation(situation_of(state)));
    if (!out.empty()) out += ' ';
    return out + "phase=" + schema_.activity().phases[phase_of(state)].name;
}

} // namespace rapport::engine

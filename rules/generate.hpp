// Random worlds for judging learners on worlds nobody tuned them to: a domain and a simulated
// user model in which each phase's liked action is decided by one to three attributes, and
// every situation has exactly one liked action per phase.
#pragma once

#include "rules/domain.hpp"
#include "rules/rule_base.hpp"

#include <cstdint>

namespace rapport {

struct WorldOptions {
    std::uint64_t seed = 1;
    std::size_t attributes = 5; // profile and context together, at least 1
    std::size_t max_values = 3; // each attribute has 2 to max_values values
    std::size_t phases = 4;
    std::size_t max_actions = 4; // each phase has 2 to max_actions actions
};

struct World {
    Domain domain;
    RuleBase users;
};

World generate_world(const WorldOptions& options);

} // namespace rapport

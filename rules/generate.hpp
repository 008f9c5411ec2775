// Random worlds for judging learners on worlds nobody tuned them to: a domain and a simulated
// user model in which each phase's liked actions are decided by a few attributes. The knobs
// change a world's difficulty; left at their defaults they give the worlds `gen world` has
// always given for a seed (every situation has exactly one liked action per phase).
#pragma once

#include "rules/domain.hpp"
#include "rules/rule_base.hpp"

#include <cstdint>
#include <optional>
#include <string>

namespace rapport {

// Where a phase's deciding attributes are drawn from: any attribute, profile attributes only,
// context attributes only, or both (at least one of each).
enum class DecideFrom { any, profile, context, both };

struct WorldOptions {
    std::uint64_t seed = 1;
    std::size_t attributes = 5; // profile and context together, at least 1
    // Profile attributes among them; (attributes + 1) / 2 unless given.
    std::optional<std::size_t> profile;
    std::size_t min_values = 2; // each attribute has min_values to max_values values
    std::size_t max_values = 3;
    std::size_t phases = 4;
    std::size_t min_actions = 2; // each phase has min_actions to max_actions actions
    std::size_t max_actions = 4;
    std::size_t min_deciders = 1; // each phase is decided by min to max attributes (at most 3)
    std::size_t max_deciders = 3; // (capped by the attributes it may draw from)
    DecideFrom decide_from = DecideFrom::any;
    std::size_t unliked = 0;   // actions of each phase that no situation likes
    std::size_t favourite = 0; // percent of situations whose liked action is the phase's favourite
    std::size_t multi_liked = 0; // phases in which a situation may like more than one action,
    std::size_t max_liked = 2;   // 1 to max_liked of them
    // Users of their own: `exceptions` of the users u1..u`population` (those of `rapport
    // simulate --population`), drawn from a stream of their own, each get one or two likes `for
    // user` in as many phases: an action of the phase that the group likes in the fewest
    // situations (and not in all), so that the user's taste really differs from the group's.
    std::size_t exceptions = 0;
    std::size_t population = 0;
};

struct World {
    Domain domain;
    RuleBase users;
};

// Why options cannot give a world (a range, or knobs that contradict each other), naming the
// options as `rapport gen world` spells them; empty when they can.
std::string world_options_error(const WorldOptions& options);

// Throws std::invalid_argument with world_options_error when it is not empty.
World generate_world(const WorldOptions& options);

} // namespace rapport

// The domain model's numbers, each defined once: the limits every reader of user input holds
// to (README, "Limits"; docs/formats.md#limits) and the defaults of the model. A limit that
// only one layer needs lives in that layer (grammar/limits.hpp, kb/trace_json.hpp, apps/).
#pragma once

#include <cstddef>

namespace rapport {

// A name of anything: attribute, value, feedback, activity, phase, action, learner (in a
// domain or rule file), and a trace id, user id or obsel subject (in a trace).
constexpr std::size_t max_name_bytes = 256;

// Values are small indices so that a condition is one bit mask per attribute.
constexpr std::size_t max_values_per_attribute = 64;

// Phases of one activity: the planner (engine/planner.cpp) recurses once per phase, and a
// domain of 50,000 phases overflowed its stack; real activities have a handful.
constexpr std::size_t max_phases_per_activity = 1000;

// The discount factor of the MDP when the user names none (`--discount`, Robot::decide, the
// simulator): how much a reward one phase later is worth.
constexpr double default_discount = 0.95;

} // namespace rapport

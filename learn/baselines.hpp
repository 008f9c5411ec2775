// The experiment's contenders (docs/architecture.md#the-simulator): the learners a user picks,
// and two baselines that only a simulation can run, since they are told the simulated users'
// `like` rules. The oracle is given the true important attributes and only fills in the
// cells; the omniscient robot knows the likes and learns nothing, so its negative actions come
// only from wrong answers.
#pragma once

#include "learn/learner.hpp"

#include <memory>
#include <optional>
#include <string_view>

namespace rapport::learn {

enum class Method { direct, generalised, oracle, robust, omniscient };

std::optional<Method> method_named(std::string_view name);
const char* method_name(Method method);
// The learner a method is, when it is one a user may pick.
std::optional<Algorithm> algorithm_of(Method method);

// The oracle, from the true important attributes (or a rule file it wrote: its `important`
// statements); the omniscient robot, from the users' `like` rules.
std::unique_ptr<Learner> make_oracle(const Schema& schema, const RuleBase& important);
std::unique_ptr<Learner> make_omniscient(const Schema& schema, const RuleBase& users);

// The robot's learner for `method` in a world of simulated `users` (their `like` rules).
std::unique_ptr<Learner> make_contender(Method method, const Schema& schema, const RuleBase& users);

// The true important attributes of a simulated-user model: for each action, the attributes
// its `like` rules test. As `important` statements, the input of the oracle.
RuleBase true_important_attributes(const RuleBase& users, const Schema& schema);

} // namespace rapport::learn

// The experiment's contenders (docs/architecture.md#the-simulator): the learners a user picks,
// and two baselines that only a simulation can run, since they are told the simulated users'
// `like` rules. The oracle is given the true important attributes and only fills in the
// cells; the omniscient robot knows the likes and learns nothing, so its negative actions come
// only from wrong answers. The oracle told the users' exceptions (oracle-exceptions) is the
// oracle that also knows which users have likes of their own (`like A for user U`) in which
// phases: it learns such a user's cells of such a phase from that user's answers alone, as
// rules `for user U`, and keeps those answers out of the group's cells.
#pragma once

#include "learn/learner.hpp"

#include <memory>
#include <optional>
#include <string_view>

namespace rapport::learn {

enum class Method { direct, generalised, oracle, robust, omniscient, oracle_exceptions };

std::optional<Method> method_named(std::string_view name);
const char* method_name(Method method);
// The learner a method is, when it is one a user may pick.
std::optional<Algorithm> algorithm_of(Method method);

// The oracle, from the true important attributes (or a rule file it wrote: its `important`
// statements); the omniscient robot, from the users' `like` rules.
std::unique_ptr<Learner> make_oracle(const Schema& schema, const RuleBase& important);
std::unique_ptr<Learner> make_omniscient(const Schema& schema, const RuleBase& users);
// The oracle told the users' exceptions, from the users' `like` rules (the group's and those
// `for user`).
std::unique_ptr<Learner> make_oracle_exceptions(const Schema& schema, const RuleBase& users);

// Whose answers `learner` is fed next (the user of the trace whose feedback rewards follow):
// the oracle told the users' exceptions learns each exceptional user's apart; every other
// learner ignores it.
void tell_user(Learner& learner, std::string_view user);

// The robot's learner for `method` in a world of simulated `users` (their `like` rules).
std::unique_ptr<Learner> make_contender(Method method, const Schema& schema, const RuleBase& users);

// The true important attributes of a simulated-user model: for each action, the attributes
// its `like` rules test. As `important` statements, the input of the oracle.
RuleBase true_important_attributes(const RuleBase& users, const Schema& schema);

} // namespace rapport::learn

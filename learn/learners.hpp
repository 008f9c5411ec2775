// Each learner's factory, defined in its own file; make_learner and the baselines choose.
#pragma once

#include "learn/learner.hpp"

#include <memory>

namespace rapport::learn {

std::unique_ptr<Learner> make_direct_learner(const Schema& schema, const RuleBase& initial);
std::unique_ptr<Learner> make_generalised_learner(const Schema& schema, const RuleBase& initial);

} // namespace rapport::learn

// Exploration: how a robot chooses among a phase's open actions (allowed and not refused) once
// it knows their values, and the probability that it chose what it did, logged with the robot
// obsel so that the traces can later evaluate another rule base (off-policy).
//
//   greedy     the best Q; probability 1 (or 1/k among k ties broken at random)
//   epsilon:E  with probability E an open action uniformly at random, else greedy
//   thompson   each open action's immediate reward sampled from the robust learner's posterior
//              (learn::robust_posteriors), plus the rest of its value (Q - reward); the best
//              sampled value wins; its probability is a Monte Carlo estimate
#pragma once

#include "engine/planner.hpp"
#include "engine/profile_completion.hpp"
#include "learn/robust.hpp"

#include <cstddef>
#include <cstdint>
#include <functional>
#include <random>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace rapport::engine {

struct Exploration {
    enum class Kind { greedy, epsilon, thompson };
    Kind kind = Kind::greedy;
    double epsilon = 0; // Kind::epsilon: the chance of a uniform choice, in [0, 1]
};

// "greedy", "epsilon:E" (E a finite number in [0, 1], as 0.1, 1e-2 or 1) or "thompson";
// throws std::invalid_argument with a message that says what was expected and what was found.
Exploration parse_exploration(std::string_view text);
// The spec back: "greedy", "epsilon:0.1", "thompson".
std::string exploration_name(const Exploration& exploration);

// One open action of a decision, in the phase's declaration order.
struct OpenAction {
    std::size_t action = 0; // its index in the activity (the chooser only passes it through)
    double q = 0;           // its value: the immediate reward plus the discounted rest
    double reward = 0;      // the immediate reward inside q (engine::ActionReward::reward)
    // Thompson only: the posterior of its chance of a yes in the current situation
    // (learn::robust_posteriors(...)[action]); the sampled reward is 2p - 1, the robust
    // learner's scale. Ignored by the other policies.
    learn::ChancePosterior posterior;
    // Under unknown profile values (expected_open): what its answer is expected to tell of
    // them, in nats; 0 when the profile is whole. Greedy prefers the most informative of its
    // ties.
    double information = 0;
};

// How greedy breaks ties (the planner's tolerance, 1e-9 relative): the first in declaration
// order (the robot, `rapport policy`), or uniformly at random (the simulator, the paper's).
enum class Ties { first, uniform };

// The generator a robot's decisions (ties, exploration) draw from, for a run's seed: the
// simulator's and the robot API's (robot::Setup::seed) are the same stream, so that a server
// started with `--seed S` decides as `rapport simulate --seed S` does.
std::mt19937_64 decision_stream(std::uint64_t seed);

// Thompson's probability estimate: this many extra draws, plus the decision's own draw; its
// standard error is sqrt(p (1 - p) / (draws + 1)), at most 0.0158 for 1000.
constexpr std::size_t thompson_draws = 1000;

struct Choice {
    std::size_t index = 0;  // into the open actions
    double probability = 1; // that the policy chooses open[index] in this decision
    // Per open action, the probability of choosing it (summing to 1): exact for greedy and
    // epsilon, the Monte Carlo estimate for thompson (`estimated`).
    std::vector<double> distribution;
    bool estimated = false;
    double standard_error = 0; // of `probability`: 0 when exact
};

// Chooses one of `open` (not empty; throws std::invalid_argument when it is). Draws only from
// `random`, the caller's: greedy with Ties::first draws nothing, greedy with Ties::uniform one
// uniform integer over the ties (exactly as the simulator always did), epsilon (0 < E < 1) one
// Bernoulli and then one uniform integer, thompson its samples and then one number that seeds
// its own generator for the Monte Carlo draws. The same state of `random` gives the same choice.
Choice choose(const Exploration& exploration, const std::vector<OpenAction>& open,
              std::mt19937_64& random, Ties ties = Ties::first, std::size_t draws = thompson_draws);

// The open actions of a planned phase (engine::plan_phase): valid and not refused (`refused`
// per action of the activity, may be empty), in declaration order; with `posteriors` (per
// action of the activity, learn::robust_posteriors) for thompson. For the robot's decide:
//   auto open = open_actions(plan, refused, &posteriors);   // or nullptr unless thompson
//   if (!open.empty()) { auto c = choose(exploration, open, rng); ... open[c.index].action }
std::vector<OpenAction>
open_actions(const PhasePlan& plan, const std::vector<bool>& refused,
             const std::vector<learn::ChancePosterior>* posteriors = nullptr);

// A decision under unknown profile values, as the simulator and the robot API make it: the open
// actions of each of `completions` (`open_in` gives a completed situation's, in the phase's
// order) weighed by the completion's probability. An action is open only where it is open in
// every completion; its q and reward are their expectations (summed in the completions'
// order); its information is the mutual information between its answer and the completion,
// each completion predicting a yes with 1 - flip, flip or 1/2 by the sign of its reward there
// (above, below or at 0), as profile completion reads the answers. Empty when `completions` is.
std::vector<OpenAction>
expected_open(const std::vector<Completion>& completions,
              const std::function<std::vector<OpenAction>(const Situation&)>& open_in,
              double flip = completion_flip);

// The greedy tie set: the indices into `open` whose Q is within the planner's tolerance of the
// best, and of those the most informative (within the same tolerance), in order. Without
// unknown profile values every information is 0: the Q ties alone.
std::vector<std::size_t> greedy_ties(const std::vector<OpenAction>& open);

// One draw of the chance of a yes from a posterior (an empty posterior is Beta(1, 1)).
double sample_chance(const learn::ChancePosterior& posterior, std::mt19937_64& random);

} // namespace rapport::engine

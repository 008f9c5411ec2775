// The paper's experiment (§VII, docs/architecture.md#the-simulator): simulated users answer from
// their `like` rules, the robot follows the current policy, a learner learns from each trace.
#pragma once

#include "engine/compiler.hpp"
#include "engine/explore.hpp"
#include "engine/profile_completion.hpp"
#include "learn/baselines.hpp"
#include "rules/limits.hpp"

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <string_view>
#include <vector>

namespace rapport::engine {

struct SimulationOptions {
    std::size_t traces = 1500;
    std::size_t block = 100;
    std::size_t replan_every = 1; // the paper re-plans every 100 traces
    std::uint64_t seed = 1;
    double noise = 0; // chance that a simulated answer is flipped
    double discount = default_discount;
    // The world moves the context as the domain declares; the robot plans with those dynamics
    // unless told to act on the current context alone.
    bool ignore_dynamics = false;
    // Or with dynamics it learns from its own traces (rapport learn-dynamics), re-estimated at
    // every re-plan.
    bool learn_dynamics = false;
    // How the robot chooses among a phase's untried valid actions (engine/explore.hpp); greedy
    // breaks ties at random. Each method explores with its own decisions: its plan gives the Q
    // values and, for thompson, a robust learner fed the feedback of that method's own traces
    // (the method's own learner when it is the robust one) gives the posterior. Every robot
    // obsel carries its decision's probability.
    Exploration explore;
    // The robot follows this fixed rule base instead of a learner's: it plans once and learns
    // nothing (the online truth `rapport evaluate` estimates from logs).
    const RuleBase* follow = nullptr;
    // 0: each trace is a new user with a random profile. N: N users `u1`..`uN` are drawn once,
    // each with a random profile, and each trace is one of them, uniformly.
    std::size_t population = 0;
    // The chance that each profile value of a user is hidden from the robot (drawn once per
    // user of a population, else per trace, from a stream of its own): the trace the robot
    // gets leaves it out, and the simulated user still answers by the true value. The
    // in-process robot then does what the real one does (README, "Unknown profile values"):
    // per user, profile completion from that user's answers so far under the group rules it
    // has learned, again after each answer of the trace; decisions by expected value over the
    // completions; and a user's feedback rewards kept back until the belief reaches
    // kb::known_probability for each hidden value, then learned from with the inferred values.
    // Without a population, a trace with a hidden value is a user of its own (`sim-tN`).
    double hide_profile = 0;
    // With hide_profile: each feedback reward is learned from at once, with the user's true
    // values in place of the hidden ones (SimulatedRobot::told_profile). The decisions still
    // weigh the completions, and the beliefs still come from the answers as the robot saw them:
    // a bound on what learning from a hidden user's answers early can gain (docs/experiment.md).
    bool learn_true_profile = false;
    // Whether SimulationResult::inferred is filled in.
    bool record_inferred = false;
    // The learner (direct, generalised or robust) learns each user's exceptions on top of the
    // group's rules (learn/exceptions.hpp).
    bool exceptions = false;
};

// The id of a population's k-th user, from 0: u1, u2, ...
std::string population_user(std::size_t k);
// Whether `user` is the id of one of a population of n users.
bool in_population(std::string_view user, std::size_t n);

struct BlockFigures {
    std::size_t block_end = 0; // traces done at the end of the block
    std::size_t traces = 0;
    std::size_t actions = 0;
    std::size_t negative_actions = 0; // actions followed by negative feedback
    std::size_t positive_traces = 0;  // traces without any negative feedback
    std::size_t failed_phases = 0;    // phases that ran out of untried actions
    // Per phase, its first proposal (the estimand of rapport evaluate): the phases, those whose
    // first proposal got a yes, and the sum of the first answers' values (a phase with no
    // valid action counts as one with neither yes nor value).
    std::size_t phases = 0;
    std::size_t first_accepted = 0;
    double first_feedback = 0;
};

// What the robot inferred of one hidden profile value after one trace of its user.
struct HiddenInference {
    std::string user;
    std::size_t user_trace = 0; // that user's traces so far, this one included
    std::size_t attribute = 0;  // schema index
    std::uint8_t truth = 0;     // the value the user has
    std::uint8_t likeliest = 0; // the robot's likeliest value (the first of equals)
    double probability = 0;     // of the likeliest
};

struct SimulationResult {
    learn::Method method = learn::Method::direct;
    std::vector<BlockFigures> blocks;
    RuleBase learned; // the final rule base
    // The end of the block after which no negative action happened again (0: none at all);
    // nullopt when the final block still had one.
    std::optional<std::size_t> converged_after;
    // With SimulationOptions::record_inferred: after each trace with hidden values, in order,
    // one entry per hidden value.
    std::vector<HiddenInference> inferred;
};

// A simulated user: yes to an action exactly when one of its `like` rules matches. A user's own
// likes of a phase (`like A for user U`) replace the group's likes of that phase for that user.
class SimulatedUsers {
public:
    SimulatedUsers(const Schema& schema, const RuleBase& likes);
    bool likes(std::size_t action, const Situation& situation, std::string_view user = {}) const;

private:
    struct Own {
        std::vector<bool> phases;                  // the phases the user has likes in
        std::vector<std::vector<Condition>> likes; // per action
    };
    const Schema& schema_;
    std::vector<std::vector<Condition>> likes_; // the group's, per action
    std::map<std::string, Own, std::less<>> own_;
};

// The robot's side of the simulation: it decides, sees what happens and learns from each
// trace. In process by default (in_process_robot); service/client.hpp drives a running
// `rapport serve` instead, over HTTP, with the same calls in the same order.
class SimulatedRobot {
public:
    virtual ~SimulatedRobot() = default;
    struct Decided {
        std::size_t action = 0; // in the activity
        double probability = 1; // that the robot's policy chose it
    };
    // A trace begins: its id, user, profile and first obsel (the context) are set.
    virtual void begin(const Trace& trace) = 0;
    // The choice among the valid actions of `phase` not `tried` (per action of the activity) in
    // situation `s`; nullopt when none is left.
    virtual std::optional<Decided> decide(std::size_t phase, const Situation& s,
                                          const std::vector<bool>& tried) = 0;
    // An obsel after the first, as the trace gets it: the robot's action, the user's answer,
    // a change of context.
    virtual void observe(const Obsel& obsel) = 0;
    // The trace, complete, is over; the robot learns from it (re-planning every
    // SimulationOptions::replan_every traces).
    virtual void end(const Trace& trace) = 0;
    // With SimulationOptions::learn_true_profile, before end(): a situation whose profile values
    // are the user's true ones, hidden ones included.
    virtual void told_profile(const Situation& /*truth*/) {}
    // The rules learned so far, when this side holds them (empty otherwise).
    virtual RuleBase learned() const = 0;
    // What the robot infers now of `user`'s `unknown` profile values (schema indices), from
    // that user's answers so far; empty when this side keeps no beliefs.
    virtual std::vector<AttributeBelief> beliefs(const std::string& user,
                                                 const std::vector<std::size_t>& unknown) {
        (void)user;
        (void)unknown;
        return {};
    }
};

// Today's robot: plans on the whole phase MDP (solve), breaks greedy ties uniformly
// from decision_stream(options.seed), and learns with `method` in process. A user the learned
// rules have rules about (`for user`) gets a plan of their own, solved when they next meet the
// robot after a re-plan.
std::unique_ptr<SimulatedRobot> in_process_robot(const Schema& schema, const RuleBase& users,
                                                 learn::Method method,
                                                 const SimulationOptions& options);

// Runs one method. `on_trace` (optional) sees every simulated trace, in order. `robot`
// (optional) decides and learns instead of in_process_robot(schema, users, method, options).
SimulationResult simulate(const Schema& schema, const RuleBase& users, learn::Method method,
                          const SimulationOptions& options,
                          const std::function<void(const Trace&)>& on_trace = {},
                          const std::function<void(std::size_t)>& on_progress = {},
                          SimulatedRobot* robot = nullptr);

} // namespace rapport::engine

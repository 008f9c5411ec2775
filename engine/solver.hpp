// MDP solvers: small function objects' worth of work each, returning what they computed.
#pragma once

#include "engine/mdp.hpp"
#include "rules/limits.hpp"

#include <optional>
#include <vector>

namespace rapport::engine {

struct SolverOptions {
    double discount = default_discount;
    // A cyclic solve returns values within this of the true ones (max norm), proved by its last
    // sweep V' = L V (engine/solver.cpp): with discount g < 1 and stochastic rows it stops once
    // g / (1 - g) (max(V' - V) - min(V' - V)) / 2 is within it, and returns V' shifted by
    // g / (1 - g) (max(V' - V) + min(V' - V)) / 2. With g >= 1 there is no such bound and it
    // stops once no value changed by more than the tolerance.
    double tolerance = 1e-9;
    std::size_t max_iterations = 100000;
    // From this many states policy iteration's first sweeps read V as floats (engine/solver.cpp,
    // coarse_distance): where V is large its reads at random cost less; below, floats gained
    // little and cost sweeps on slowly mixing MDPs (docs/performance.md). The values are
    // within the tolerance either way.
    std::uint64_t coarse_from_states = std::uint64_t{1} << 19;
    // Policy iteration's full sweeps read only the chosen choice of a state whose choice led the
    // others, at its last full backup, by more than the values have moved since can undo
    // (engine/solver.cpp, Decided): the same values and policy, fewer transitions read. Off
    // only to compare against the sweeps that read every choice.
    bool skip_decided = true;
    // Q per choice in Solution::q. Without it a solve writes V and the policy alone, and
    // choice_value() computes the Q of a choice from V where it is asked for.
    bool keep_q = true;
};

struct Solution {
    Values values;                    // V per state
    ChoiceValues q;                   // Q per choice, with SolverOptions::keep_q; else empty
    std::vector<std::int64_t> policy; // the chosen choice per state; -1 where there is none
    std::size_t sweeps = 0;           // passes over all states (evaluation sweeps included)
    std::size_t iterations = 0;       // improvement steps (policy iteration) or sweeps
    // Policy iteration: backups of a decided state that read its chosen choice alone, the
    // final greedy pass's included (SolverOptions::skip_decided); 0 otherwise.
    std::uint64_t decided = 0;
    double residual = 0;
    bool converged = true;              // false too where the values passed the largest double
    double discount = default_discount; // solved with; choice_value() computes Q with it
    // A cyclic solve's working memory (its second buffer of values, the policy's rows gathered
    // for its evaluation sweeps), kept so that solving into this Solution again touches no new
    // memory, as the backward pass does. Not part of the result.
    struct Scratch {
        std::vector<double> values, probability, reward;
        std::vector<std::int64_t> policy, column;
        std::vector<std::int64_t> gathered; // the policy start, column, probability, reward hold
        std::vector<std::uint64_t> start;
        std::vector<float> coarse, coarse_next; // V as floats, for policy iteration's coarse sweeps
        std::vector<double> lead;               // per state, for policy iteration's decided states
    } scratch;
};

// States in an order where every successor comes after its state; nullopt if there is a cycle.
std::optional<std::vector<std::uint64_t>> topological_order(const Mdp& mdp);

// Exact in one backward pass over a topological order (the paper's phase chain). Solving into
// an earlier Solution reuses its buffers: re-planning after every trace touches no new memory.
// Throws std::invalid_argument for an order that is not of the MDP's states, each once, and for
// a discount that is not finite. (That successors come first is the caller's to keep.)
Solution solve_backward(const Mdp& mdp, const std::vector<std::uint64_t>& order, double discount);
void solve_backward(const Mdp& mdp, const std::vector<std::uint64_t>& order, double discount,
                    Solution& into);
// Solving into an earlier Solution reuses its buffers (Solution::scratch among them). Each
// throws std::invalid_argument for a discount that is not finite or a tolerance that is not a
// number at least 0 (a NaN tolerance would never stop a solve).
Solution value_iteration(const Mdp& mdp, const SolverOptions& options);
void value_iteration(const Mdp& mdp, const SolverOptions& options, Solution& into);
Solution policy_iteration(const Mdp& mdp, const SolverOptions& options);
void policy_iteration(const Mdp& mdp, const SolverOptions& options, Solution& into);

// One backward pass when the MDP is acyclic, policy iteration otherwise (the faster of the two
// cyclic solvers, to the same tolerance). An MDP whose builder
// found its order (Mdp::order) is solved in that order, with no pass to find one.
Solution solve(const Mdp& mdp, const SolverOptions& options);
void solve(const Mdp& mdp, const SolverOptions& options, Solution& into);

// Q of a choice: Solution::q's if it was kept, else computed from V with the same arithmetic
// as the solver's (so the same bits). Throws std::out_of_range for a choice the MDP does not
// have and std::invalid_argument for a Solution of another MDP (best_actions too, and
// out_of_range for a state past the last).
double choice_value(const Mdp& mdp, const Solution& solution, std::int64_t choice);

// The actions whose Q is within `tolerance` of the best in a state, in declaration order:
// ties, which the simulator breaks at random.
std::vector<std::size_t> best_actions(const Mdp& mdp, const Solution& solution, std::uint64_t state,
                                      double tolerance = 1e-9);

} // namespace rapport::engine

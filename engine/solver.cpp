#include "engine/solver.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace rapport::engine {

namespace {

using Index = std::int64_t;

// Q of one choice under values V.
inline double q_of(const Mdp& m, Index c, const Values& v, double discount) {
    double expected = 0;
    for (Transitions::InnerIterator it(m.transitions, c); it; ++it)
        expected += it.value() * v[it.col()];
    return m.choice_reward[static_cast<std::size_t>(c)] + discount * expected;
}

// Q of a state's choices and its greedy choice, from V; returns the best Q (-inf if none).
double back_up(const Mdp& m, std::uint64_t st, Solution& s, double discount) {
    double best = -std::numeric_limits<double>::infinity();
    s.policy[st] = -1;
    for (Index c = m.first_choice[st]; c < m.first_choice[st + 1]; ++c) {
        s.q[c] = q_of(m, c, s.values, discount);
        if (s.q[c] > best) {
            best = s.q[c];
            s.policy[st] = c;
        }
    }
    return best;
}

// Fills Q and the greedy policy from V.
void finish(const Mdp& m, Solution& s, double discount) {
    s.q.resize(m.choices());
    s.policy.resize(m.states);
    for (std::uint64_t st = 0; st < m.states; ++st)
        back_up(m, st, s, discount);
}

} // namespace

std::optional<std::vector<std::uint64_t>> topological_order(const Mdp& m) {
    std::vector<std::uint32_t> incoming(m.states, 0);
    for (Index c = 0; c < m.choices(); ++c)
        for (Transitions::InnerIterator it(m.transitions, c); it; ++it)
            ++incoming[static_cast<std::size_t>(it.col())];
    std::vector<std::uint64_t> order;
    order.reserve(m.states);
    for (std::uint64_t s = 0; s < m.states; ++s)
        if (incoming[s] == 0) order.push_back(s);
    for (std::size_t k = 0; k < order.size(); ++k) {
        const std::uint64_t s = order[k];
        for (Index c = m.first_choice[s]; c < m.first_choice[s + 1]; ++c)
            for (Transitions::InnerIterator it(m.transitions, c); it; ++it)
                if (--incoming[static_cast<std::size_t>(it.col())] == 0)
                    order.push_back(static_cast<std::uint64_t>(it.col()));
    }
    if (order.size() != m.states) return std::nullopt;
    return order;
}

namespace {

// One backward pass, states as `visit` gives them (each state once, successors before their
// states): V, Q and the policy at once, so the pass is the only one over the transitions, and
// the only write of s's buffers (resizing keeps them when the sizes are the same).
template <typename ForEachState>
void backward(const Mdp& m, double discount, ForEachState for_each_state, Solution& s) {
    s.values.resize(static_cast<Index>(m.states));
    s.q.resize(m.choices());
    s.policy.resize(m.states);
    for_each_state([&](std::uint64_t st) {
        const double best = back_up(m, st, s, discount);
        s.values[static_cast<Index>(st)] = s.policy[st] >= 0 ? best : 0; // terminal: V = 0
    });
    s.sweeps = s.iterations = 1;
    s.residual = 0;
    s.converged = true;
}

// Whether every transition leads to a state of higher index: then the reverse index order is
// a topological one, with no order to compute (the phase MDP is built so).
bool leads_upwards(const Mdp& m) {
    const auto* outer = m.transitions.outerIndexPtr();
    const auto* inner = m.transitions.innerIndexPtr();
    for (std::uint64_t st = 0; st < m.states; ++st)
        for (auto k = outer[m.first_choice[st]]; k < outer[m.first_choice[st + 1]]; ++k)
            if (static_cast<std::uint64_t>(inner[k]) <= st) return false;
    return true;
}

} // namespace

void solve_backward(const Mdp& m, const std::vector<std::uint64_t>& order, double discount,
                    Solution& into) {
    backward(
        m, discount,
        [&](auto visit) {
            for (auto it = order.rbegin(); it != order.rend(); ++it)
                visit(*it);
        },
        into);
}

Solution solve_backward(const Mdp& m, const std::vector<std::uint64_t>& order, double discount) {
    Solution s;
    solve_backward(m, order, discount, s);
    return s;
}

Solution value_iteration(const Mdp& m, const SolverOptions& o) {
    Solution s;
    s.values = Values::Zero(static_cast<Index>(m.states));
    Values next(static_cast<Index>(m.states));
    s.converged = false;
    for (s.iterations = 0; s.iterations < o.max_iterations;) {
        double change = 0;
        for (std::uint64_t st = 0; st < m.states; ++st) {
            double best = m.first_choice[st] == m.first_choice[st + 1]
                              ? 0
                              : -std::numeric_limits<double>::infinity();
            for (Index c = m.first_choice[st]; c < m.first_choice[st + 1]; ++c)
                best = std::max(best, q_of(m, c, s.values, o.discount));
            next[static_cast<Index>(st)] = best;
            change = std::max(change, std::abs(best - s.values[static_cast<Index>(st)]));
        }
        s.values.swap(next);
        ++s.iterations;
        s.residual = change;
        if (change <= o.tolerance) {
            s.converged = true;
            break;
        }
    }
    s.sweeps = s.iterations;
    finish(m, s, o.discount);
    return s;
}

// Modified policy iteration: each improvement is a full Bellman sweep (Gauss-Seidel, in place)
// that also picks the greedy policy; it is followed by cheap evaluation sweeps of that policy
// alone (one choice per state instead of all). It stops, as value iteration does, when a full
// sweep changes no value by more than the tolerance, usually after far fewer full sweeps.
Solution policy_iteration(const Mdp& m, const SolverOptions& o) {
    constexpr std::size_t evaluation_sweeps = 50; // at most, per improvement
    Solution s;
    s.values = Values::Zero(static_cast<Index>(m.states));
    std::vector<std::int64_t> policy(m.states, -1);
    std::vector<std::pair<Index, double>> chosen; // the policy's transitions, state by state
    std::vector<std::size_t> chosen_start;
    std::vector<double> reward(m.states, 0);
    s.converged = false;
    for (s.iterations = 0; s.iterations < o.max_iterations;) {
        double change = 0;
        for (std::uint64_t st = 0; st < m.states; ++st) {
            if (m.first_choice[st] == m.first_choice[st + 1]) continue; // terminal: V = 0
            double best = -std::numeric_limits<double>::infinity();
            for (Index c = m.first_choice[st]; c < m.first_choice[st + 1]; ++c) {
                const double q = q_of(m, c, s.values, o.discount);
                if (q > best) {
                    best = q;
                    policy[st] = c;
                }
            }
            change = std::max(change, std::abs(best - s.values[static_cast<Index>(st)]));
            s.values[static_cast<Index>(st)] = best;
        }
        ++s.iterations;
        ++s.sweeps;
        s.residual = change;
        if (change <= o.tolerance) {
            s.converged = true;
            break;
        }
        // The policy's rows, gathered in state order so that evaluation reads them in sequence.
        chosen.clear();
        chosen_start.assign(1, 0);
        for (std::uint64_t st = 0; st < m.states; ++st) {
            if (policy[st] >= 0) {
                reward[st] = m.choice_reward[static_cast<std::size_t>(policy[st])];
                for (Transitions::InnerIterator it(m.transitions, policy[st]); it; ++it)
                    chosen.push_back({it.col(), it.value()});
            }
            chosen_start.push_back(chosen.size());
        }
        for (std::size_t sweep = 0; sweep < evaluation_sweeps; ++sweep) {
            double moved = 0;
            for (std::uint64_t st = 0; st < m.states; ++st) {
                if (policy[st] < 0) continue;
                double expected = 0;
                for (std::size_t k = chosen_start[st]; k < chosen_start[st + 1]; ++k)
                    expected += chosen[k].second * s.values[chosen[k].first];
                const double v = reward[st] + o.discount * expected;
                moved = std::max(moved, std::abs(v - s.values[static_cast<Index>(st)]));
                s.values[static_cast<Index>(st)] = v;
            }
            if (moved <= o.tolerance) break;
        }
    }
    finish(m, s, o.discount);
    return s;
}

void solve(const Mdp& m, const SolverOptions& o, Solution& into) {
    if (leads_upwards(m))
        backward(
            m, o.discount,
            [&](auto visit) {
                for (std::uint64_t st = m.states; st-- > 0;)
                    visit(st);
            },
            into);
    else if (const auto order = topological_order(m))
        solve_backward(m, *order, o.discount, into);
    else
        into = value_iteration(m, o);
}

Solution solve(const Mdp& m, const SolverOptions& o) {
    Solution s;
    solve(m, o, s);
    return s;
}

std::vector<std::size_t> best_actions(const Mdp& m, const Solution& s, std::uint64_t state,
                                      double tolerance) {
    std::vector<std::size_t> out;
    if (s.policy[state] < 0) return out;
    double best = -std::numeric_limits<double>::infinity();
    for (Index c = m.first_choice[state]; c < m.first_choice[state + 1]; ++c)
        best = std::max(best, s.q[c]);
    for (Index c = m.first_choice[state]; c < m.first_choice[state + 1]; ++c)
        if (s.q[c] >= best - tolerance * (1 + std::abs(best)))
            out.push_back(m.choice_action[static_cast<std::size_t>(c)]);
    std::sort(out.begin(), out.end());
    return out;
}

} // namespace rapport::engine

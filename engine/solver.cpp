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

// Fills Q and the greedy policy from V.
void finish(const Mdp& m, Solution& s, double discount) {
    s.q.resize(m.choices());
    s.policy.assign(m.states, -1);
    for (std::uint64_t st = 0; st < m.states; ++st) {
        double best = -std::numeric_limits<double>::infinity();
        for (Index c = m.first_choice[st]; c < m.first_choice[st + 1]; ++c) {
            s.q[c] = q_of(m, c, s.values, discount);
            if (s.q[c] > best) {
                best = s.q[c];
                s.policy[st] = c;
            }
        }
    }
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

Solution solve_backward(const Mdp& m, const std::vector<std::uint64_t>& order, double discount) {
    Solution s;
    s.values = Values::Zero(static_cast<Index>(m.states));
    for (auto it = order.rbegin(); it != order.rend(); ++it) {
        const std::uint64_t st = *it;
        if (m.first_choice[st] == m.first_choice[st + 1]) continue; // terminal: V = 0
        double best = -std::numeric_limits<double>::infinity();
        for (Index c = m.first_choice[st]; c < m.first_choice[st + 1]; ++c)
            best = std::max(best, q_of(m, c, s.values, discount));
        s.values[static_cast<Index>(st)] = best;
    }
    s.sweeps = s.iterations = 1;
    finish(m, s, discount);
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

Solution policy_iteration(const Mdp& m, const SolverOptions& o) {
    Solution s;
    s.values = Values::Zero(static_cast<Index>(m.states));
    std::vector<std::int64_t> policy(m.states, -1);
    for (std::uint64_t st = 0; st < m.states; ++st)
        if (m.first_choice[st] < m.first_choice[st + 1]) policy[st] = m.first_choice[st];
    s.converged = false;
    for (s.iterations = 0; s.iterations < o.max_iterations; ++s.iterations) {
        // Evaluate the policy: Gauss-Seidel sweeps until the values settle.
        for (std::size_t sweep = 0; sweep < o.max_iterations; ++sweep) {
            double change = 0;
            for (std::uint64_t st = 0; st < m.states; ++st) {
                if (policy[st] < 0) continue;
                const double v = q_of(m, policy[st], s.values, o.discount);
                change = std::max(change, std::abs(v - s.values[static_cast<Index>(st)]));
                s.values[static_cast<Index>(st)] = v;
            }
            ++s.sweeps;
            s.residual = change;
            if (change <= o.tolerance) break;
        }
        // Improve it, keeping the current choice unless another is strictly better.
        bool stable = true;
        for (std::uint64_t st = 0; st < m.states; ++st) {
            if (policy[st] < 0) continue;
            double best = q_of(m, policy[st], s.values, o.discount);
            for (Index c = m.first_choice[st]; c < m.first_choice[st + 1]; ++c) {
                const double q = q_of(m, c, s.values, o.discount);
                if (q > best + o.tolerance) {
                    best = q;
                    policy[st] = c;
                    stable = false;
                }
            }
        }
        if (stable) {
            s.converged = true;
            ++s.iterations;
            break;
        }
    }
    finish(m, s, o.discount);
    return s;
}

Solution solve(const Mdp& m, const SolverOptions& o) {
    if (const auto order = topological_order(m)) return solve_backward(m, *order, o.discount);
    return value_iteration(m, o);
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

#include "engine/solver.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace rapport::engine {

namespace {

using Index = std::int64_t;

// The arrays a Bellman backup reads, taken out of the MDP once per pass.
struct Rows {
    const std::int64_t* first_choice;
    const std::int64_t* outer;
    const std::int64_t* inner;
    const double* probability;
    const double* reward;

    explicit Rows(const Mdp& m)
        : first_choice(m.first_choice.data())
        , outer(m.transitions.outerIndexPtr())
        , inner(m.transitions.innerIndexPtr())
        , probability(m.transitions.valuePtr())
        , reward(m.choice_reward.data()) {}

    // Q of choice c under values v: the one expression every solver and choice_value() use,
    // so that a Q computed after a solve has the bits of one computed during it.
    double q(Index c, const double* v, double discount) const {
        double expected = 0;
        for (auto k = outer[c]; k < outer[c + 1]; ++k)
            expected += probability[k] * v[inner[k]];
        return reward[c] + discount * expected;
    }
};

inline double q_of(const Mdp& m, Index c, const Values& v, double discount) {
    return Rows(m).q(c, v.data(), discount);
}

// The greedy choice of a state from V (the first best in choice order; -1 if it has none),
// and its Q (-inf if none); with KeepQ, the Q of each of its choices in q too. Always inlined:
// g++ 12 called it once a state, which cost the backward pass 15%.
template <bool KeepQ>
[[gnu::always_inline]] inline double back_up(const Rows& rows, std::uint64_t st, const double* v,
                                             double discount, std::int64_t* policy, double* q) {
    double best = -std::numeric_limits<double>::infinity();
    Index chosen = -1;
    for (Index c = rows.first_choice[st]; c < rows.first_choice[st + 1]; ++c) {
        const double qc = rows.q(c, v, discount);
        if constexpr (KeepQ) q[c] = qc;
        if (qc > best) {
            best = qc;
            chosen = c;
        }
    }
    policy[st] = chosen;
    return best;
}

// Sizes the buffers a solve writes (resizing keeps them when the sizes are the same).
void size_for(const Mdp& m, bool keep_q, double discount, Solution& s) {
    s.values.resize(static_cast<Index>(m.states));
    s.q.resize(keep_q ? m.choices() : 0);
    s.policy.resize(m.states);
    s.discount = discount;
}

// The greedy policy (and Q, if kept) from V.
void finish(const Mdp& m, const SolverOptions& o, Solution& s) {
    size_for(m, o.keep_q, o.discount, s);
    const Rows rows(m);
    for (std::uint64_t st = 0; st < m.states; ++st)
        o.keep_q ? back_up<true>(rows, st, s.values.data(), o.discount, s.policy.data(), s.q.data())
                 : back_up<false>(rows, st, s.values.data(), o.discount, s.policy.data(), nullptr);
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
// states): V, the policy and (with KeepQ) Q at once, the only pass over the transitions.
template <bool KeepQ, typename ForEachState>
void backward_pass(const Mdp& m, double discount, ForEachState for_each_state, Solution& s) {
    const Rows rows(m);
    double* v = s.values.data();
    std::int64_t* policy = s.policy.data();
    double* q = s.q.data();
    for_each_state([&](std::uint64_t st) {
        const double best = back_up<KeepQ>(rows, st, v, discount, policy, q);
        v[st] = policy[st] >= 0 ? best : 0; // terminal: V = 0
    });
}

template <typename ForEachState>
void backward(const Mdp& m, double discount, bool keep_q, ForEachState for_each_state,
              Solution& s) {
    size_for(m, keep_q, discount, s);
    if (keep_q)
        backward_pass<true>(m, discount, for_each_state, s);
    else
        backward_pass<false>(m, discount, for_each_state, s);
    s.sweeps = s.iterations = 1;
    s.residual = 0;
    s.converged = true;
}

void backward_in(const Mdp& m, const std::vector<std::uint64_t>& order, double discount,
                 bool keep_q, Solution& into) {
    backward(
        m, discount, keep_q,
        [&](auto visit) {
            for (auto it = order.rbegin(); it != order.rend(); ++it)
                visit(*it);
        },
        into);
}

// Whether every transition leads to a state of higher index: then the reverse index order is
// a topological one, with no order to compute. (For an MDP of unknown order.)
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
    backward_in(m, order, discount, true, into);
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
    finish(m, o, s);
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
    finish(m, o, s);
    return s;
}

void solve(const Mdp& m, const SolverOptions& o, Solution& into) {
    const auto downwards = [&](auto visit) {
        for (std::uint64_t st = m.states; st-- > 0;)
            visit(st);
    };
    switch (m.order) {
    case StateOrder::upwards:
        return backward(m, o.discount, o.keep_q, downwards, into);
    case StateOrder::by_phase:
        return backward(
            m, o.discount, o.keep_q,
            [&](auto visit) {
                const std::uint64_t final = m.states - 1;
                visit(final);
                for (std::uint64_t phase = m.phases; phase-- > 0;)
                    for (std::uint64_t st = phase; st < final; st += m.phases)
                        visit(st);
            },
            into);
    case StateOrder::unknown:
        break;
    }
    if (leads_upwards(m))
        backward(m, o.discount, o.keep_q, downwards, into);
    else if (const auto order = topological_order(m))
        backward_in(m, *order, o.discount, o.keep_q, into);
    else
        into = value_iteration(m, o);
}

Solution solve(const Mdp& m, const SolverOptions& o) {
    Solution s;
    solve(m, o, s);
    return s;
}

double choice_value(const Mdp& m, const Solution& s, std::int64_t c) {
    return s.q.size() > 0 ? s.q[c] : q_of(m, c, s.values, s.discount);
}

std::vector<std::size_t> best_actions(const Mdp& m, const Solution& s, std::uint64_t state,
                                      double tolerance) {
    std::vector<std::size_t> out;
    if (s.policy[state] < 0) return out;
    double best = -std::numeric_limits<double>::infinity();
    for (Index c = m.first_choice[state]; c < m.first_choice[state + 1]; ++c)
        best = std::max(best, choice_value(m, s, c));
    for (Index c = m.first_choice[state]; c < m.first_choice[state + 1]; ++c)
        if (choice_value(m, s, c) >= best - tolerance * (1 + std::abs(best)))
            out.push_back(m.choice_action[static_cast<std::size_t>(c)]);
    std::sort(out.begin(), out.end());
    return out;
}

} // namespace rapport::engine

#include "engine/solver.hpp"

#include <algorithm>
#include <atomic>
#include <barrier>
#include <cmath>
#include <limits>
#include <thread>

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

namespace {

// ---- the cyclic solvers ---------------------------------------------------------------------
//
// Both sweep in place (Gauss-Seidel: a state's backup reads the values already updated in the
// same sweep). A Gauss-Seidel sweep F is a g-contraction in the max norm with V* as its fixed
// point, as a Jacobi sweep is, so for V' = F(V):
//   |V' - V*| <= g |V - V*| <= g (|V' - V| + |V' - V*|),  so  |V' - V*| <= g / (1 - g) |V' - V|.
// A solve stops when that bound is within the tolerance, after a sweep in exact arithmetic on
// the MDP's own double probabilities (below): SolverOptions::tolerance bounds the distance of
// the values returned to the true ones. (With two threads each reads the other's half as of
// the previous sweep; every value read is one of V or of V', so the same bound holds.)
//
// Most sweeps are made first in a compact copy of the transitions: 32-bit offsets and columns,
// float probabilities, accumulated in double (8 bytes an entry against 16). Rounding a
// probability to float moves it by at most 2^-24 of itself, so such a sweep is the exact one
// of an MDP a little off; it only brings V close to V* faster. The exact sweeps that follow
// start from there and the stopping rule is only ever applied to them, so the result is within
// the tolerance whatever the float sweeps did.

// Whether a sweep's largest change proves the values within the tolerance of V*. With no
// discount below 1 there is no contraction and so no bound: then the change itself, as before.
bool within_tolerance(double change, const SolverOptions& o) {
    if (o.discount < 1) return change * o.discount <= o.tolerance * (1 - o.discount);
    return change <= o.tolerance;
}

// The transitions as the compact sweeps read them; empty if 32 bits do not hold them.
struct Compact {
    std::vector<std::uint32_t> outer; // choices + 1 offsets into inner and probability
    std::vector<std::uint32_t> inner;
    std::vector<float> probability;

    explicit Compact(const Mdp& m) {
        const auto nnz = static_cast<std::uint64_t>(m.transitions.nonZeros());
        constexpr std::uint64_t limit = std::numeric_limits<std::uint32_t>::max();
        if (m.states > limit || nnz > limit || static_cast<std::uint64_t>(m.choices()) > limit)
            return;
        const auto* o = m.transitions.outerIndexPtr();
        const auto* in = m.transitions.innerIndexPtr();
        const double* p = m.transitions.valuePtr();
        outer.assign(o, o + m.choices() + 1);
        inner.assign(in, in + nnz);
        probability.assign(p, p + nnz);
    }
    bool usable() const { return !outer.empty(); }
};

// One view of a layout's arrays: the MDP's own (exact) or the compact one.
template <typename Offset, typename Column, typename Probability>
struct Layout {
    const std::int64_t* first_choice;
    const Offset* outer;
    const Column* inner;
    const Probability* probability;
    const double* reward;
};

Layout<std::int64_t, std::int64_t, double> exact_layout(const Mdp& m) {
    return {m.first_choice.data(), m.transitions.outerIndexPtr(), m.transitions.innerIndexPtr(),
            m.transitions.valuePtr(), m.choice_reward.data()};
}

Layout<std::uint32_t, std::uint32_t, float> compact_layout(const Mdp& m, const Compact& c) {
    return {m.first_choice.data(), c.outer.data(), c.inner.data(), c.probability.data(),
            m.choice_reward.data()};
}

// V as the sweeps read and write it: two threads sweep one V at once, each its own states but
// reading the other's as they come (relaxed atomic accesses, a plain load or store on x86-64),
// so that both read values updated in the same sweep as one thread would.
template <typename I>
double read(double* v, I at) {
    return std::atomic_ref<double>(v[at]).load(std::memory_order_relaxed);
}
template <typename I>
void write(double* v, I at, double value) {
    std::atomic_ref<double>(v[at]).store(value, std::memory_order_relaxed);
}

struct Change {
    double largest = 0;        // of a value in the sweep
    std::uint64_t changed = 0; // states whose chosen choice changed, where one is chosen
};

// A Bellman sweep of states [lo, hi) in place; with `policy`, the first best choice of each.
// States without a choice keep V = 0. The Q expression is Rows::q's (in the exact layout the
// same bits).
template <typename L>
Change bellman_sweep(const L& l, double* v, std::uint64_t lo, std::uint64_t hi, double discount,
                     std::int64_t* policy) {
    Change out;
    for (std::uint64_t st = lo; st < hi; ++st) {
        const Index c0 = l.first_choice[st], c1 = l.first_choice[st + 1];
        if (c0 == c1) continue;
        double best = -std::numeric_limits<double>::infinity();
        Index chosen = c0;
        for (Index c = c0; c < c1; ++c) {
            double expected = 0;
            for (auto k = l.outer[c]; k < l.outer[c + 1]; ++k)
                expected += static_cast<double>(l.probability[k]) * read(v, l.inner[k]);
            const double q = l.reward[c] + discount * expected;
            if (policy) {
                if (q > best) {
                    best = q;
                    chosen = c;
                }
            } else {
                best = std::max(best, q); // branchless where no policy is asked for
            }
        }
        if (policy) {
            out.changed += policy[st] != chosen;
            policy[st] = chosen;
        }
        out.largest = std::max(out.largest, std::abs(best - read(v, st)));
        write(v, st, best);
    }
    return out;
}

// Work below this many transitions a sweep stays on one thread: starting a thread and meeting
// at a barrier twice a sweep cost more than half of it saves.
constexpr std::int64_t two_thread_entries = 1 << 20;

// Where two threads split the states of a sweep: at the state where half of the `entries`
// transitions it reads lie before, `first_entry[st]` being the first of state st.
template <typename Offsets>
std::uint64_t split_at(std::uint64_t states, std::int64_t entries, Offsets first_entry) {
    std::uint64_t lo = 0, hi = states;
    while (lo < hi) {
        const std::uint64_t at = lo + (hi - lo) / 2;
        if (static_cast<std::int64_t>(first_entry(at)) < entries / 2)
            lo = at + 1;
        else
            hi = at;
    }
    return lo;
}

// Runs sweeps over `n` states, on one thread or on two (each its half, [0, mid) and [mid, n),
// split so that both have as many of the `entries` transitions to read), until `stop` says so
// or `budget` sweeps were made; returns how many were. `sweep(v, lo, hi)` sweeps states
// [lo, hi) of V in place and returns its Change; `stop` is given the Change of the whole sweep.
// With two threads both sweep the one V, so that, as on one, a backup reads the values
// already updated in its sweep wherever they are; a value read is then either the previous
// sweep's or this one's, which is all the stopping rule needs, but which of the two can
// depend on timing: the last bits of V may differ from run to run (never by more than the
// tolerance allows).
template <typename Sweep, typename Stop>
std::size_t run_sweeps(std::uint64_t n, std::int64_t entries, std::uint64_t mid, double* v,
                       std::size_t budget, Sweep sweep, Stop stop) {
    if (budget == 0) return 0;
    if (entries < two_thread_entries || std::thread::hardware_concurrency() < 2) {
        for (std::size_t k = 1;; ++k)
            if (stop(sweep(v, 0, n)) || k == budget) return k;
    }
    Change changes[2];
    std::size_t made = 0;
    bool done = false;
    const auto decide = [&]() noexcept {
        ++made;
        done = stop(Change{std::max(changes[0].largest, changes[1].largest),
                           changes[0].changed + changes[1].changed}) ||
               made == budget;
    };
    std::barrier swept(2, decide);
    const auto work = [&](int t) {
        const std::uint64_t lo = t == 0 ? 0 : mid, hi = t == 0 ? mid : n;
        do {
            changes[t] = sweep(v, lo, hi);
            swept.arrive_and_wait();
        } while (!done);
    };
    std::thread second(work, 1);
    work(0);
    second.join();
    return made;
}

std::uint64_t full_split(const Mdp& m) {
    const auto* outer = m.transitions.outerIndexPtr();
    return split_at(m.states, m.transitions.nonZeros(),
                    [&](std::uint64_t st) { return outer[m.first_choice[st]]; });
}

// Whether compact sweeps are of no more use: the change is within the tolerance, or it has not
// reached a new low in 10 sweeps (float probabilities, 2^-24 of themselves off, may be what it
// measures then; an in-place sweep's change falls unevenly, so one sweep's rise says nothing).
class CompactProgress {
public:
    bool done(double change, const SolverOptions& o) {
        if (change < lowest_) {
            lowest_ = change;
            since_ = 0;
        }
        return within_tolerance(change, o) || ++since_ > 10;
    }

private:
    double lowest_ = std::numeric_limits<double>::infinity();
    int since_ = 0;
};

// Sweeps in the compact layout while they bring V closer (they stop being of use once the
// change is within the tolerance, or when float rounding keeps it from falling), then exact
// ones until the stopping rule holds on one. `sweep_with(layout, v, lo, hi)` is one sweep.
template <typename SweepWith>
void sweep_to_tolerance(const Mdp& m, const SolverOptions& o, const Compact& compact,
                        SweepWith sweep_with, Solution& s) {
    const std::int64_t entries = m.transitions.nonZeros();
    const std::uint64_t mid = full_split(m);
    std::size_t left = o.max_iterations;
    if (compact.usable()) {
        const auto layout = compact_layout(m, compact);
        CompactProgress progress;
        s.compact_sweeps = run_sweeps(
            m.states, entries, mid, s.values.data(), left,
            [&](double* v, std::uint64_t lo, std::uint64_t hi) {
                return sweep_with(layout, v, lo, hi);
            },
            [&](Change c) {
                s.residual = c.largest;
                return progress.done(c.largest, o);
            });
        left -= s.compact_sweeps;
    }
    const auto layout = exact_layout(m);
    const std::size_t exact = run_sweeps(
        m.states, entries, mid, s.values.data(), left,
        [&](double* v, std::uint64_t lo, std::uint64_t hi) {
            return sweep_with(layout, v, lo, hi);
        },
        [&](Change c) {
            s.residual = c.largest;
            return s.converged = within_tolerance(c.largest, o);
        });
    s.sweeps = s.iterations = s.compact_sweeps + exact;
}

void start_cyclic(const Mdp& m, Solution& s) {
    s = Solution{};
    s.values = Values::Zero(static_cast<Index>(m.states));
    s.converged = false;
}

} // namespace

Solution value_iteration(const Mdp& m, const SolverOptions& o) {
    Solution s;
    start_cyclic(m, s);
    const Compact compact(m);
    sweep_to_tolerance(
        m, o, compact,
        [&](const auto& layout, double* v, std::uint64_t lo, std::uint64_t hi) {
            return bellman_sweep(layout, v, lo, hi, o.discount, nullptr);
        },
        s);
    if (m.states == 0) s.converged = true;
    finish(m, o, s);
    return s;
}

// Modified policy iteration: each improvement is a full Bellman sweep that also picks the
// greedy policy, followed by up to 50 cheap sweeps evaluating that policy alone (one choice per
// state instead of all, its rows gathered in state order with their double probabilities). It
// stops, as value iteration does, when a full exact sweep proves V within the tolerance; the
// full sweeps are compact ones first, as in value iteration.
Solution policy_iteration(const Mdp& m, const SolverOptions& o) {
    constexpr std::size_t evaluation_sweeps = 50; // at most, per improvement
    Solution s;
    start_cyclic(m, s);
    if (m.states == 0) {
        s.converged = true;
        finish(m, o, s);
        return s;
    }
    const Compact compact(m);
    std::vector<std::int64_t> policy(m.states, -1);
    // The policy's rows: per state, an offset into column and probability (its choice's
    // successors) and its reward (0 and no successors where it has no choice: V stays 0).
    std::vector<std::uint64_t> start(m.states + 1);
    std::vector<std::int64_t> column;
    std::vector<double> probability, reward(m.states, 0);
    const auto evaluate = [&](double* v, std::uint64_t lo, std::uint64_t hi) {
        Change out;
        for (std::uint64_t st = lo; st < hi; ++st) {
            double expected = 0;
            for (auto k = start[st]; k < start[st + 1]; ++k)
                expected += probability[k] * read(v, column[k]);
            const double value = reward[st] + o.discount * expected;
            out.largest = std::max(out.largest, std::abs(value - read(v, st)));
            write(v, st, value);
        }
        return out;
    };
    const auto gather = [&] {
        column.clear();
        probability.clear();
        for (std::uint64_t st = 0; st < m.states; ++st) {
            start[st] = column.size();
            if (policy[st] < 0) continue;
            reward[st] = m.choice_reward[static_cast<std::size_t>(policy[st])];
            for (Transitions::InnerIterator it(m.transitions, policy[st]); it; ++it) {
                column.push_back(it.col());
                probability.push_back(it.value());
            }
        }
        start[m.states] = column.size();
    };
    const std::int64_t entries = m.transitions.nonZeros();
    const std::uint64_t mid = full_split(m);
    const auto improve = [&](const auto& layout, std::size_t budget, bool exact) {
        // One full sweep, then (unless it proves convergence) the evaluation of its policy.
        Change full;
        const std::size_t made = run_sweeps(
            m.states, entries, mid, s.values.data(), 1,
            [&](double* v, std::uint64_t lo, std::uint64_t hi) {
                return bellman_sweep(layout, v, lo, hi, o.discount, policy.data());
            },
            [&](Change c) {
                full = c;
                s.residual = c.largest;
                s.converged = exact && within_tolerance(c.largest, o);
                return true;
            });
        s.sweeps += made;
        ++s.iterations;
        if (s.converged || budget <= 1) return full;
        gather();
        // On two threads where the policy's rows are many, split by them.
        const auto rows = static_cast<std::int64_t>(column.size());
        s.sweeps += run_sweeps(
            m.states, rows, split_at(m.states, rows, [&](std::uint64_t st) { return start[st]; }),
            s.values.data(), std::min(evaluation_sweeps, budget - 1), evaluate, [&](Change c) {
                // Evaluating a policy far closer than the improvement moved
                // V buys little: the next improvement moves it again.
                return within_tolerance(c.largest, o) || c.largest <= 0.01 * full.largest;
            });
        return full;
    };
    std::size_t left = o.max_iterations;
    if (compact.usable()) {
        const auto layout = compact_layout(m, compact);
        CompactProgress progress;
        while (left > 0) {
            const std::size_t before = s.sweeps;
            const Change change = improve(layout, left, false);
            left -= std::min(left, s.sweeps - before);
            s.compact_sweeps += 1;
            // A policy the compact sweep no longer changes is left to the exact sweeps to
            // finish: its evaluation is exact, so the compact sweeps' rounding would be all the
            // later changes measured.
            if (progress.done(change.largest, o) || change.changed == 0) break;
        }
    }
    const auto layout = exact_layout(m);
    while (left > 0 && !s.converged) {
        const std::size_t before = s.sweeps;
        improve(layout, left, true);
        left -= std::min(left, s.sweeps - before);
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
        into = policy_iteration(m, o);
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

#include "engine/solver.hpp"

#include <algorithm>
#include <barrier>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <thread>
#include <type_traits>

namespace rapport::engine {

namespace {

using Index = std::int64_t;

// row_sums for N rows of L successors each, one after another from at[0]: with L known the
// loops unroll into N * L independent reads of v, which the processor keeps in flight at once
// (the general loop below left it waiting on v: policy iteration took 1.1-1.6x as long with
// it, docs/performance.md).
template <int N, int L, typename Offset, typename Column, typename Value>
[[gnu::always_inline]] inline void fixed_row_sums(Offset at, const Column* column, const double* p,
                                                  const Value* v, double* expected) {
    double sum[N];
    for (int j = 0; j < N; ++j)
        sum[j] = 0;
#pragma GCC unroll 8
    for (int t = 0; t < L; ++t)
#pragma GCC unroll 8
        for (int j = 0; j < N; ++j)
            sum[j] += p[at + j * L + t] * v[column[at + j * L + t]];
    for (int j = 0; j < N; ++j)
        expected[j] = sum[j];
}

// Rows of one length up to this take fixed_row_sums (a random MDP of k successors a choice, or
// a deterministic one).
constexpr int fixed_row_length = 8;

// The sums of p[k] * v[column[k]] over rows 0, ..., N - 1 (row j being [at[j], at[j + 1]))
// into expected[0, N). Each row has its own sum, added in row order whatever N is, so a row
// summed in a block has the bits of one summed alone; N sums at once keep N rows' reads of v
// in flight where one sum's adds would wait on each other. V may be read as floats (policy
// iteration's coarse sweeps); the sums are doubles either way.
template <int N, typename Offset, typename Column, typename Value>
[[gnu::always_inline]] inline void row_sums(const Offset* at, const Column* column, const double* p,
                                            const Value* v, double* expected) {
    if constexpr (N > 1) {
        const Offset length = at[1] - at[0];
        bool same = length <= fixed_row_length;
        for (int j = 1; j < N; ++j)
            same &= at[j + 1] - at[j] == length;
        if (same) {
            const auto fixed = [&]<int L>(std::integral_constant<int, L>) {
                fixed_row_sums<N, L>(at[0], column, p, v, expected);
            };
            switch (length) {
            case 1:
                return fixed(std::integral_constant<int, 1>{});
            case 2:
                return fixed(std::integral_constant<int, 2>{});
            case 3:
                return fixed(std::integral_constant<int, 3>{});
            case 4:
                return fixed(std::integral_constant<int, 4>{});
            case 5:
                return fixed(std::integral_constant<int, 5>{});
            case 6:
                return fixed(std::integral_constant<int, 6>{});
            case 7:
                return fixed(std::integral_constant<int, 7>{});
            case 8:
                return fixed(std::integral_constant<int, 8>{});
            default:
                break; // no successors, or more than fixed_row_length
            }
        }
    }
    Offset common = at[1] - at[0];
    for (int j = 0; j < N; ++j) {
        expected[j] = 0;
        common = std::min(common, at[j + 1] - at[j]);
    }
    for (Offset t = 0; t < common; ++t)
        for (int j = 0; j < N; ++j)
            expected[j] += p[at[j] + t] * v[column[at[j] + t]];
    for (int j = 0; j < N; ++j)
        for (auto k = at[j] + common; k < at[j + 1]; ++k)
            expected[j] += p[k] * v[column[k]];
}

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

    // Q of choices c, ..., c + N - 1 under values v into out[0, N): the one expression every
    // solver and choice_value() use, so that a Q computed after a solve has the bits of one
    // computed during it, whatever N is (row_sums).
    template <int N, typename Value>
    [[gnu::always_inline]] void q_block(Index c, const Value* v, double discount,
                                        double* out) const {
        double expected[N];
        row_sums<N>(outer + c, inner, probability, v, expected);
        for (int j = 0; j < N; ++j)
            out[j] = reward[c + j] + discount * expected[j];
    }

    template <typename Value>
    double q(Index c, const Value* v, double discount) const {
        double out;
        q_block<1>(c, v, discount, &out);
        return out;
    }
};

inline double q_of(const Mdp& m, Index c, const Values& v, double discount) {
    return Rows(m).q(c, v.data(), discount);
}

// Choices whose Q is computed at once (Rows::q_block).
constexpr int choice_block = 4;

// The best Q of state st's choices under v (-inf if it has none) and, with Choose, the first
// choice that has it (-1 if none; without Choose a branchless max); with KeepQ, the Q of each
// of its choices in q too. Block choices' Q at once: choice_block for the cyclic solvers'
// full passes; 1 for the backward pass, whose MDPs have few choices of one successor each
// (blocks made it 1.05-2.7x slower). Always inlined: g++ 12 called back_up once a state, which
// cost the backward pass 15%.
// With RunnerUp, the best Q of the other choices into *runner_up (-inf if none; the best Q
// again if two choices share it).
template <int Block, bool KeepQ, bool Choose, bool RunnerUp = false, typename Value>
[[gnu::always_inline]] inline std::pair<double, Index>
best_choice(const Rows& rows, std::uint64_t st, const Value* v, double discount, double* q,
            double* runner_up = nullptr) {
    double best = -std::numeric_limits<double>::infinity();
    double second = best;
    Index chosen = -1;
    const auto take = [&](Index c, double qc) {
        if constexpr (KeepQ) q[c] = qc;
        if constexpr (Choose) {
            if (qc > best) {
                if constexpr (RunnerUp) second = best;
                best = qc;
                chosen = c;
            } else if constexpr (RunnerUp) {
                second = std::max(second, qc);
            }
        } else {
            best = std::max(best, qc);
        }
    };
    const Index c1 = rows.first_choice[st + 1];
    Index c = rows.first_choice[st];
    for (; c + Block <= c1; c += Block) {
        double block[Block];
        rows.q_block<Block>(c, v, discount, block);
        for (int j = 0; j < Block; ++j)
            take(c + j, block[j]);
    }
    for (; c < c1; ++c)
        take(c, rows.q(c, v, discount));
    if constexpr (RunnerUp) *runner_up = second;
    return {best, chosen};
}

// The greedy choice of a state from V into policy, and its Q (-inf if none).
template <int Block, bool KeepQ>
[[gnu::always_inline]] inline double back_up(const Rows& rows, std::uint64_t st, const double* v,
                                             double discount, std::int64_t* policy, double* q) {
    const auto [best, chosen] = best_choice<Block, KeepQ, true>(rows, st, v, discount, q);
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

} // namespace

// Depth first, so that a cyclic MDP is told by the first cycle met, after a few states, and not
// after a pass over every transition (solve() asks this of every MDP of unknown order): the
// reverse of the order in which the states are finished is a topological one.
std::optional<std::vector<std::uint64_t>> topological_order(const Mdp& m) {
    const auto* outer = m.transitions.outerIndexPtr();
    const auto* inner = m.transitions.innerIndexPtr();
    enum : std::uint8_t { unseen, on_path, finished };
    std::vector<std::uint8_t> mark(m.states, unseen);
    std::vector<std::pair<std::uint64_t, std::int64_t>> path; // a state, its next transition
    std::vector<std::uint64_t> order;
    order.reserve(m.states);
    const auto enter = [&](std::uint64_t st) {
        mark[st] = on_path;
        path.emplace_back(st, outer[m.first_choice[st]]);
    };
    for (std::uint64_t root = 0; root < m.states; ++root) {
        if (mark[root] != unseen) continue;
        enter(root);
        while (!path.empty()) {
            const auto [st, k] = path.back();
            if (k == outer[m.first_choice[st + 1]]) {
                mark[st] = finished;
                order.push_back(st);
                path.pop_back();
                continue;
            }
            ++path.back().second;
            const auto next = static_cast<std::uint64_t>(inner[k]);
            if (mark[next] == on_path) return std::nullopt;
            if (mark[next] == unseen) enter(next);
        }
    }
    std::reverse(order.begin(), order.end());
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
        const double best = back_up<1, KeepQ>(rows, st, v, discount, policy, q);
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
    s.decided = 0;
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

// A discount that is not a number makes every value NaN, and a tolerance that is not one never
// stops a cyclic solve (it would run max_iterations sweeps): a library caller hears of it.
void check_discount(double discount) {
    if (!std::isfinite(discount))
        throw std::invalid_argument("solver: the discount is not a finite number");
}

void check_options(const SolverOptions& o) {
    check_discount(o.discount);
    if (!(o.tolerance >= 0))
        throw std::invalid_argument("solver: the tolerance is not a number at least 0");
}

} // namespace

void solve_backward(const Mdp& m, const std::vector<std::uint64_t>& order, double discount,
                    Solution& into) {
    check_discount(discount);
    // The pass indexes V and the policy by the order's states.
    if (order.size() != m.states)
        throw std::invalid_argument("solve_backward: an order of " + std::to_string(order.size()) +
                                    " states for an MDP of " + std::to_string(m.states));
    // Each state once: a state left out would keep what an earlier solve wrote. Marked in the
    // Solution's scratch (not part of a result, so a refusal leaves the result as it was), so
    // that re-solving still touches no new memory.
    auto& seen = into.scratch.gathered;
    seen.assign(m.states, 0);
    for (const std::uint64_t st : order) {
        if (st >= m.states)
            throw std::invalid_argument("solve_backward: state " + std::to_string(st) +
                                        " of the order is past the last state");
        if (seen[st] != 0)
            throw std::invalid_argument("solve_backward: state " + std::to_string(st) +
                                        " is twice in the order");
        seen[st] = 1;
    }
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
// Both sweep from the previous sweep's values (Jacobi: V' = L V, L the Bellman operator of the
// MDP or of one policy) and stop by the bounds of MacQueen and Porteus (Puterman, Markov
// Decision Processes, 6.6.3) on the distance of V' to the fixed point V*.
//
// Proof. L is monotone (V <= W gives LV <= LW), and if every choice's probabilities sum to a
// mass in [m0, m1] then for a constant c >= 0
//   LV + b0 c <= L(V + c) <= LV + b1 c,   b0 = g m0, b1 = g m1,
// and for c < 0 the same with b0 and b1 exchanged (b0 = 0 if a state has no choice: its value
// stays 0; b1 < 1 is required). Let d and D be the least and the largest of V' - V over the
// states with a choice. If d >= 0 then V' >= V + d, so LV' >= L(V + d) >= V' + b0 d, and by
// induction L^n V' >= V' + (b0 + ... + b0^n) d: in the limit V* >= V' + b0 / (1 - b0) d. If
// d < 0 the same holds with b1. Likewise V* <= V' + b1 / (1 - b1) D if D >= 0, else with b0.
// So V* - V' lies in one interval [lo, hi] at every state with a choice, V' + (lo + hi) / 2 is
// within (hi - lo) / 2 of V*, and a solve stops and returns that once (hi - lo) / 2 is within
// the tolerance. Where the rows are stochastic (b0 = b1 = g), hi - lo = g / (1 - g) (D - d):
// the span of the change, which falls at g times the rate at which the chain mixes, not at g;
// it is never more than the max-norm bound g / (1 - g) max |V' - V| taken twice, so the rule
// never stops later than that one would.
//
// In place (Gauss-Seidel) sweeps would not keep this: a constant c added to V moves a state's
// new value by g c only if its successors are swept after it, and by as little as g^k c where
// it reads k states swept before it, so b0 falls towards 0 with the order and the interval
// keeps a width of the order of the change itself even when the change is the same everywhere.
// For them the bound is the max-norm one, and on the benchmark's MDPs Jacobi sweeps with the
// span reach it in a tenth of the sweeps.
//
// A compact copy of the transitions (32-bit columns, float probabilities: 8 bytes an entry
// against 16) made the first sweeps cheaper, but with this rule a solve makes some 20-40
// sweeps, and copying 10^7 entries into fresh memory (page faults included) cost more than the
// float sweeps saved; they also left V where rounding, not convergence, bounded their change,
// and 5 exact sweeps had to follow (docs/performance.md). The sweeps read the MDP's own arrays;
// policy iteration reads V itself as floats while far from V* (coarse_distance).
// (The rounding of the sweeps' own double sums, some 1e-16 of V, is not accounted for.)

// The contraction factors b0 and b1 of the proof above, from the MDP's own probabilities, and
// the largest |reward| (in the same pass over the choices), which bounds |V| with b1.
// Also what bounds how a change of V moves the difference of two choices' Q (Decided): |g|
// times the largest sum of |p| of a choice (`reach`) and times the spread of the choices'
// masses (`tilt`, 0 up to rounding where every row sums to 1), whether some state
// has no choice (its value stays 0), and the longest row, which bounds the rounding of a Q.
struct Contraction {
    double b0 = 0, b1 = 0;
    bool bounded = false; // b1 < 1: the bounds hold
    double largest_reward = 0;
    double reach = 0, tilt = 0;
    bool some_without_choice = false;
    Index longest_row = 0;

    Contraction(const Mdp& m, double discount) {
        const double* p = m.transitions.valuePtr();
        const auto* outer = m.transitions.outerIndexPtr();
        double lowest = std::numeric_limits<double>::infinity(), highest = 0, absolute = 0;
        for (Index c = 0; c < m.choices(); ++c) {
            double mass = 0, abs_mass = 0;
            for (auto k = outer[c]; k < outer[c + 1]; ++k) {
                mass += p[k];
                abs_mass += std::abs(p[k]);
            }
            lowest = std::min(lowest, mass);
            highest = std::max(highest, mass);
            absolute = std::max(absolute, abs_mass);
            longest_row = std::max<Index>(longest_row, outer[c + 1] - outer[c]);
            largest_reward =
                std::max(largest_reward, std::abs(m.choice_reward[static_cast<std::size_t>(c)]));
        }
        if (m.choices() > 0) tilt = std::abs(discount) * (highest - lowest);
        for (std::uint64_t st = 0; st < m.states; ++st)
            if (m.first_choice[st] == m.first_choice[st + 1]) some_without_choice = true;
        if (some_without_choice) lowest = 0;
        b0 = discount * std::min(lowest, highest);
        b1 = discount * highest;
        bounded = b1 < 1 && b0 >= 0;
        reach = std::abs(discount) * absolute;
    }
};

struct Change {
    double least = std::numeric_limits<double>::infinity();    // of V' - V over the states swept
    double largest = -std::numeric_limits<double>::infinity(); // with a choice
    std::uint64_t changed = 0; // states whose chosen choice changed, where one is chosen
    std::uint64_t decided = 0; // backups of a decided state's chosen choice alone (Decided)
    // Some change was NaN: values past the largest double (inf - inf), which min and max would
    // drop, so that the sweep looked as if nothing changed and the solve converged.
    bool overflowed = false;

    void add(double delta) {
        least = std::min(least, delta);
        largest = std::max(largest, delta);
        overflowed |= delta != delta;
    }
    Change merged(const Change& other) const {
        return {std::min(least, other.least), std::max(largest, other.largest),
                changed + other.changed, decided + other.decided, overflowed || other.overflowed};
    }
    double size() const { return largest < least ? 0 : std::max(-least, largest); }
};

// What a sweep's change proves: V* - V' within [low, high] at every state with a choice, so
// that V' + shift is within `distance` of V*. With no contraction (a discount of 1, or rows
// summing past 1 / g) nothing: the distance is then the change itself, and the shift 0.
struct Bound {
    double distance = 0, shift = 0;

    Bound(const Change& c, const Contraction& k) {
        if (c.largest < c.least) return; // no state with a choice
        if (!k.bounded) {
            distance = c.size();
            return;
        }
        const auto factor = [](double b) { return b / (1 - b); };
        const double low = c.least * factor(c.least >= 0 ? k.b0 : k.b1);
        const double high = c.largest * factor(c.largest >= 0 ? k.b1 : k.b0);
        distance = (high - low) / 2;
        shift = (high + low) / 2;
    }
};

// V and the buffer the next sweep writes: after each sweep they change places. A coarse sweep
// reads V as floats (`coarse`, written beside `next` into `coarse_next`).
struct Values2 {
    double* v;
    double* next;
    float* coarse = nullptr;
    float* coarse_next = nullptr;

    void swap() {
        std::swap(v, next);
        std::swap(coarse, coarse_next);
    }
};

// Stores a swept state's new value (and its float, in a coarse sweep) and its change from the
// value the sweep read, so that the bound is about the values the sweep did read.
template <bool Coarse>
[[gnu::always_inline]] inline void store(const Values2& at, std::uint64_t st, double value,
                                         Change& out) {
    if constexpr (Coarse) {
        out.add(value - at.coarse[st]);
        at.coarse_next[st] = static_cast<float>(value);
    } else {
        out.add(value - at.v[st]);
    }
    at.next[st] = value;
}

// How far rounding V to floats moves a value at most (e below); 0 without a bound on V or
// where V might not fit a float.
double float_blur(const Contraction& k) {
    if (!k.bounded) return 0;
    const double values = k.largest_reward / (1 - k.b1);
    if (!(values < 1e30)) return 0;
    return std::max(values * 0x1p-24, 0x1p-149);
}

// The distance to V* above which policy iteration's sweeps may read V as floats: five hundred
// times what rounding V to floats can add to the distance a sweep proves. Rounding moves each
// value read by at most e = max(|V| 2^-24, 2^-149) (the second for subnormal floats), with
// |V| <= max |r| / (1 - b1); the sweep's result then moves by b1 e and its change V' - V by
// (1 + b1) e, and the proved distance by b1 / (1 - b1) (1 + b1) e. The evaluation sweeps'
// targets (a hundredth of the last improvement's distance) stay five times above it. 0
// (never) below `from_states`, without a bound, or where V might not fit a float.
double coarse_distance(const Mdp& m, const Contraction& k, std::uint64_t from_states) {
    const double blur = float_blur(k);
    if (blur == 0 || m.states < from_states) return 0;
    return 500 * k.b1 / (1 - k.b1) * (1 + k.b1) * blur;
}

// Policy iteration's decided states. Late in a solve V moves little between full sweeps, and
// most states' chosen choice leads the others by far more than that can undo: a full backup of
// such a state computes the chosen choice's Q alone, from the policy's gathered rows (which the
// evaluation sweeps stream), and gives the bits the whole backup would (the one expression of
// q_block, the same row order; the best is unique). Action elimination on the choices' own
// rows, tried in sessions 15 and 17, read the kept rows where they lie and saved no time.
//
// Why it is exact. Let a sweep reading values R_s find state st's best choice b with
// Q_b(R_s) - Q_c(R_s) >= gap for every other c, and let a later sweep read R_t. Where every value
// of D = R_t - R_s lies in [lo, hi], with mid (lo + hi) / 2 and span hi - lo,
//   |(Q_b - Q_c)(R_t) - (Q_b - Q_c)(R_s)| = |g sum_j (p_bj - p_cj) D_j| <= tilt |mid| + reach span
// (split D_j into mid and a rest of at most span / 2; Contraction; the masses' own rounding,
// some row 2^-53, is within the slack below): a change the same at every state moves every Q
// alike. Each sweep's Change bounds what it writes against what it read (widened to 0 where
// some state keeps the value 0, and by float_blur either way after a sweep that read floats,
// whose successor may read them too), so D lies within the sums of the sweeps' bounds in
// between, and `drift`, the sum of tilt |mid| + reach span over the sweeps so far, grows by at
// least that difference's bound from s to t. A state is decided while
//   lead = gap - slack + drift(s) > drift(t),
// slack covering the rounding of the Q compared (each within (row + 2) 2^-53 of
// max |r| + reach max |V|, with |V| <= max |r| / (1 - reach), plus (row + 2) 2^-1074 where
// values are subnormal, whose rounding is absolute), of the leads and of drift's own sum (a
// share (n + 2) 2^-52 of it after n sweeps). Off where reach >= 1 (no bound on V).
struct Decided {
    double* lead = nullptr; // per state; -inf until a full backup of this solve
    double reach = 0, tilt = 0, slack = 0, blur = 0;
    bool widen_to_zero = false;
    double drift = 0;
    double moves = 0; // sweeps summed into drift

    bool on() const { return lead != nullptr; }
    double known() const { return drift * (1 + (moves + 2) * 0x1p-52); }
    void backed_up(std::uint64_t st, double best, double runner_up) {
        lead[st] = best - runner_up - slack + drift;
    }
    // After a sweep whose change is c (over the states with a choice; the others stay 0),
    // `coarse` if it read floats.
    void moved(const Change& c, bool coarse) {
        double lo = c.least, hi = c.largest;
        if (hi < lo) lo = hi = 0; // no state with a choice
        if (widen_to_zero) {
            lo = std::min(lo, 0.0);
            hi = std::max(hi, 0.0);
        }
        if (coarse) {
            lo -= blur;
            hi += blur;
        }
        drift += tilt * std::abs(lo + hi) / 2 + reach * (hi - lo);
        ++moves;
    }
    // After V' = V + shift at every state with a choice.
    void shifted(double shift) {
        Change c;
        c.add(shift);
        moved(c, false);
    }
};

Decided decided_states(const Mdp& m, const Contraction& k, bool wanted, std::vector<double>& lead) {
    Decided d;
    if (!wanted || !(k.reach < 1)) return d;
    const double values = k.largest_reward / (1 - k.reach);
    if (!(values < 1e300)) return d;
    lead.assign(m.states, -std::numeric_limits<double>::infinity());
    d.lead = lead.data();
    d.reach = k.reach;
    d.tilt = k.tilt;
    d.slack = 16 * static_cast<double>(k.longest_row + 2) *
              (0x1p-53 * (k.largest_reward + k.reach * values) + 0x1p-1074);
    d.blur = float_blur(k);
    d.widen_to_zero = k.some_without_choice;
    return d;
}

// The rows of the policy policy iteration evaluates (its gathered copy, state by state).
struct PolicyRows {
    const std::uint64_t* start;
    const std::int64_t* column;
    const double* probability;
    const double* reward;
};

// The values a sweep reads.
template <bool Coarse>
[[gnu::always_inline]] inline auto read(const Values2& at) {
    if constexpr (Coarse)
        return static_cast<const float*>(at.coarse);
    else
        return static_cast<const double*>(at.v);
}

// A Bellman sweep of states [lo, hi) from `at.v` (or, Coarse, `at.coarse`) into `at.next`; with
// Choose, the first best choice of each into `policy`. States without a choice keep V = 0.
template <bool Choose, bool Coarse = false>
Change bellman_sweep(const Rows& rows, const Values2& at, std::uint64_t lo, std::uint64_t hi,
                     double discount, std::int64_t* policy) {
    Change out;
    for (std::uint64_t st = lo; st < hi; ++st) {
        if (rows.first_choice[st] == rows.first_choice[st + 1]) continue;
        const auto [best, chosen] =
            best_choice<choice_block, false, Choose>(rows, st, read<Coarse>(at), discount, nullptr);
        if constexpr (Choose) {
            out.changed += policy[st] != chosen;
            policy[st] = chosen;
        }
        store<Coarse>(at, st, best, out);
    }
    return out;
}

// The chosen choices' Q of states st, ..., st + N - 1, from their gathered rows (row_sums: each
// summed as it would be alone), stored as their new values.
template <int N, bool Coarse>
[[gnu::always_inline]] inline void back_up_chosen(const PolicyRows& chosen, const Values2& at,
                                                  std::uint64_t st, double discount, Change& out) {
    double expected[N];
    row_sums<N>(chosen.start + st, chosen.column, chosen.probability, read<Coarse>(at), expected);
    for (int j = 0; j < N; ++j)
        store<Coarse>(at, st + j, chosen.reward[st + j] + discount * expected[j], out);
}

// Policy iteration's full sweep of states [lo, hi): bellman_sweep choosing, but a decided
// state's backup reads its chosen row alone (four such states' rows at once), and every other
// state's backup writes its lead.
template <bool Coarse>
Change improvement_sweep(const Rows& rows, const PolicyRows& chosen, Decided& decided,
                         const Values2& at, std::uint64_t lo, std::uint64_t hi, double discount,
                         std::int64_t* policy) {
    Change out;
    const auto* v = read<Coarse>(at);
    const double known = decided.known();
    const auto is_decided = [&](std::uint64_t st) { return decided.lead[st] > known; };
    for (std::uint64_t st = lo; st < hi;) {
        if (is_decided(st)) {
            if (st + choice_block <= hi && is_decided(st + 1) && is_decided(st + 2) &&
                is_decided(st + 3)) {
                back_up_chosen<choice_block, Coarse>(chosen, at, st, discount, out);
                out.decided += choice_block;
                st += choice_block;
            } else {
                back_up_chosen<1, Coarse>(chosen, at, st, discount, out);
                ++out.decided;
                ++st;
            }
            continue;
        }
        if (rows.first_choice[st] != rows.first_choice[st + 1]) {
            double runner_up;
            const auto [best, choice] = best_choice<choice_block, false, true, true>(
                rows, st, v, discount, nullptr, &runner_up);
            out.changed += policy[st] != choice;
            policy[st] = choice;
            decided.backed_up(st, best, runner_up);
            store<Coarse>(at, st, best, out);
        }
        ++st;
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
// or `budget` sweeps were made; returns how many were, `at.v` then holding the last sweep's
// values. `sweep(at, lo, hi)` sweeps states [lo, hi) from at.v into at.next and returns its
// Change; `stop` is given the Change of the whole sweep. Each sweep reads only the values of
// the one before, so two threads give the same bits as one.
template <typename Sweep, typename Stop>
std::size_t run_sweeps(std::uint64_t n, std::int64_t entries, std::uint64_t mid, Values2& at,
                       std::size_t budget, Sweep sweep, Stop stop) {
    if (budget == 0) return 0;
    if (entries < two_thread_entries || std::thread::hardware_concurrency() < 2) {
        for (std::size_t k = 1;; ++k) {
            const Change c = sweep(at, 0, n);
            at.swap();
            if (stop(c) || k == budget) return k;
        }
    }
    Change changes[2];
    std::size_t made = 0;
    bool done = false;
    const auto decide = [&]() noexcept {
        ++made;
        at.swap();
        done = stop(changes[0].merged(changes[1])) || made == budget;
    };
    std::barrier swept(2, decide);
    const auto work = [&](int t) {
        const std::uint64_t lo = t == 0 ? 0 : mid, hi = t == 0 ? mid : n;
        do {
            changes[t] = sweep(at, lo, hi);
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

// part(0, 0, mid) and part(1, mid, n) on two threads where the MDP is as large as the sweeps
// need for two (returns true); else part(0, 0, n).
template <typename Part>
bool in_halves(const Mdp& m, std::uint64_t mid, Part part) {
    if (m.transitions.nonZeros() < two_thread_entries || std::thread::hardware_concurrency() < 2) {
        part(0, 0, m.states);
        return false;
    }
    std::thread second(part, 1, mid, m.states);
    part(0, 0, mid);
    second.join();
    return true;
}

// The greedy policy (and Q, if kept) from V; on two threads, each its half of the states,
// where the sweeps are (its pass reads all the transitions, as a sweep does). Without Q, a
// state policy iteration left decided (its `decided.drift` then counting the values' last
// move too) keeps the choice its last full backup made, in `chosen`: the greedy one.
void finish(const Mdp& m, const SolverOptions& o, Solution& s, const Decided& decided = {},
            const std::int64_t* chosen = nullptr) {
    size_for(m, o.keep_q, o.discount, s);
    const Rows rows(m);
    const bool skip = !o.keep_q && decided.on();
    const double known = decided.known();
    std::uint64_t kept[2] = {0, 0};
    const auto part = [&](int half, std::uint64_t lo, std::uint64_t hi) {
        for (std::uint64_t st = lo; st < hi; ++st)
            if (o.keep_q) {
                back_up<choice_block, true>(rows, st, s.values.data(), o.discount, s.policy.data(),
                                            s.q.data());
            } else if (skip && decided.lead[st] > known) {
                s.policy[st] = chosen[st];
                ++kept[half];
            } else {
                back_up<choice_block, false>(rows, st, s.values.data(), o.discount, s.policy.data(),
                                             nullptr);
            }
    };
    in_halves(m, full_split(m), part);
    s.decided += kept[0] + kept[1];
}

// The state of a cyclic solve: V and a second buffer (both zero at first: states without a
// choice are never written), the factors of the bound.
struct Cyclic {
    Values2 at;
    Contraction contraction;

    Cyclic(const Mdp& m, const SolverOptions& o, Solution& s)
        : contraction(m, o.discount) {
        s.values.resize(static_cast<Index>(m.states));
        s.values.setZero();
        s.scratch.values.assign(m.states, 0);
        s.sweeps = s.iterations = s.decided = 0;
        s.residual = 0;
        s.converged = false;
        at = {s.values.data(), s.scratch.values.data()};
    }

    // Moves the last values into the solution, shifted to the middle of the last bound.
    void hand_over(const Mdp& m, double shift, Solution& s) {
        if (at.v != s.values.data()) std::copy(at.v, at.v + m.states, s.values.data());
        if (shift != 0)
            for (std::uint64_t st = 0; st < m.states; ++st)
                if (m.first_choice[st] != m.first_choice[st + 1])
                    s.values[static_cast<Index>(st)] += shift;
    }
};

} // namespace

Solution value_iteration(const Mdp& m, const SolverOptions& o) {
    Solution s;
    value_iteration(m, o, s);
    return s;
}

void value_iteration(const Mdp& m, const SolverOptions& o, Solution& s) {
    check_options(o);
    Cyclic run(m, o, s);
    const Rows rows(m);
    double shift = 0;
    s.sweeps = s.iterations = run_sweeps(
        m.states, m.transitions.nonZeros(), full_split(m), run.at, o.max_iterations,
        [&](const Values2& v, std::uint64_t lo, std::uint64_t hi) {
            return bellman_sweep<false>(rows, v, lo, hi, o.discount, nullptr);
        },
        [&](const Change& c) {
            if (c.overflowed) {
                s.residual = std::numeric_limits<double>::infinity();
                return true; // not converged
            }
            s.residual = c.size();
            const Bound bound(c, run.contraction);
            shift = bound.shift;
            return s.converged = bound.distance <= o.tolerance;
        });
    if (m.states == 0) s.converged = true;
    run.hand_over(m, s.converged ? shift : 0, s);
    finish(m, o, s);
}

// Modified policy iteration: each improvement is a full Bellman sweep that also picks the
// greedy policy, followed by up to 50 cheap sweeps evaluating that policy alone (one choice per
// state instead of all, its rows gathered in state order). It stops, as value iteration does,
// when a full sweep proves V within the tolerance.
Solution policy_iteration(const Mdp& m, const SolverOptions& o) {
    Solution s;
    policy_iteration(m, o, s);
    return s;
}

void policy_iteration(const Mdp& m, const SolverOptions& o, Solution& s) {
    check_options(o);
    constexpr std::size_t evaluation_sweeps = 50; // at most, per improvement
    Cyclic run(m, o, s);
    if (m.states == 0) {
        s.converged = true;
        finish(m, o, s);
        return;
    }
    const Rows rows(m);
    auto& policy = s.scratch.policy;
    policy.assign(m.states, -1);
    // The policy's rows: per state, an offset into column and probability (its choice's
    // successors) and its reward (0 and no successors where it has no choice: V stays 0).
    auto& start = s.scratch.start;
    start.resize(m.states + 1);
    auto& column = s.scratch.column;
    auto& probability = s.scratch.probability;
    auto& reward = s.scratch.reward;
    reward.assign(m.states, 0);
    // Coarse sweeps while the distance to V* is far above what reading V as floats can blur
    // (half the bytes of V to fetch at random: at 10^6 states a full sweep took 0.4-0.6x the
    // time, docs/performance.md); exact ones from the first that proves it is not.
    const double coarse_above = coarse_distance(m, run.contraction, o.coarse_from_states);
    bool coarse = coarse_above > 0;
    if (coarse) {
        s.scratch.coarse.assign(m.states, 0);
        s.scratch.coarse_next.assign(m.states, 0);
        run.at.coarse = s.scratch.coarse.data();
        run.at.coarse_next = s.scratch.coarse_next.data();
    }
    const auto evaluate = [&]<bool Coarse>(std::bool_constant<Coarse>, const Values2& at,
                                           std::uint64_t lo, std::uint64_t hi) {
        // Four states' rows at once.
        Change out;
        const PolicyRows chosen{start.data(), column.data(), probability.data(), reward.data()};
        std::uint64_t st = lo;
        for (; st + choice_block <= hi; st += choice_block)
            back_up_chosen<choice_block, Coarse>(chosen, at, st, o.discount, out);
        for (; st < hi; ++st)
            back_up_chosen<1, Coarse>(chosen, at, st, o.discount, out);
        return out;
    };
    // The policy the rows were gathered for (nothing yet).
    auto& gathered = s.scratch.gathered;
    gathered.assign(m.states, -1);
    bool any_gathered = false;
    const auto length = [&](std::int64_t c) {
        return c < 0 ? 0 : rows.outer[c + 1] - rows.outer[c];
    };
    const auto copy_row = [&](std::uint64_t st) {
        if (policy[st] < 0) return;
        reward[st] = rows.reward[policy[st]];
        const auto first = rows.outer[policy[st]], last = rows.outer[policy[st] + 1];
        std::copy(rows.inner + first, rows.inner + last, column.begin() + start[st]);
        std::copy(rows.probability + first, rows.probability + last,
                  probability.begin() + start[st]);
    };
    // After the first improvements few states change their choice: where each new row has the
    // old one's length every offset stays, and only those states' rows are copied (each copy
    // waits on memory: a whole gather of the 10^5-state benchmark MDP took some 7 ms, two
    // thirds of a full sweep). Rows of other lengths gather everything again.
    const auto regather = [&] {
        if (!any_gathered) return false;
        for (std::uint64_t st = 0; st < m.states; ++st)
            if (policy[st] != gathered[st] &&
                length(policy[st]) != static_cast<std::int64_t>(start[st + 1] - start[st]))
                return false;
        for (std::uint64_t st = 0; st < m.states; ++st)
            if (policy[st] != gathered[st]) copy_row(st);
        return true;
    };
    // On two threads where the sweeps are: reading each row's length waits on memory too.
    const std::uint64_t mid = full_split(m);
    const auto gather_all = [&] {
        // Each half's offsets from 0, then the second's moved past the first's entries.
        std::uint64_t entries[2] = {0, 0};
        const bool halved = in_halves(m, mid, [&](int half, std::uint64_t lo, std::uint64_t hi) {
            std::uint64_t counted = 0;
            for (std::uint64_t st = lo; st < hi; ++st) {
                start[st] = counted;
                counted += length(policy[st]);
            }
            entries[half] = counted;
        });
        if (halved)
            for (std::uint64_t st = mid; st < m.states; ++st)
                start[st] += entries[0];
        start[m.states] = entries[0] + entries[1];
        column.resize(start[m.states]);
        probability.resize(start[m.states]);
        in_halves(m, mid, [&](int, std::uint64_t lo, std::uint64_t hi) {
            for (std::uint64_t st = lo; st < hi; ++st)
                copy_row(st);
        });
    };
    const auto gather = [&] {
        if (!regather()) gather_all();
        std::copy(policy.begin(), policy.end(), gathered.begin());
        any_gathered = true;
    };
    const std::int64_t entries = m.transitions.nonZeros();
    Decided decided = decided_states(m, run.contraction, o.skip_decided, s.scratch.lead);
    double shift = 0;
    bool overflowed = false;
    std::size_t left = o.max_iterations;
    while (left > 0 && !s.converged) {
        // One full sweep, then (unless it proves convergence) the evaluation of its policy.
        double distance = 0;
        std::uint64_t changed = 0;
        // gather() may have moved the policy's rows.
        const PolicyRows chosen{start.data(), column.data(), probability.data(), reward.data()};
        s.sweeps += run_sweeps(
            m.states, entries, mid, run.at, 1,
            [&](const Values2& at, std::uint64_t lo, std::uint64_t hi) {
                if (decided.on())
                    return coarse ? improvement_sweep<true>(rows, chosen, decided, at, lo, hi,
                                                            o.discount, policy.data())
                                  : improvement_sweep<false>(rows, chosen, decided, at, lo, hi,
                                                             o.discount, policy.data());
                return coarse
                           ? bellman_sweep<true, true>(rows, at, lo, hi, o.discount, policy.data())
                           : bellman_sweep<true>(rows, at, lo, hi, o.discount, policy.data());
            },
            [&](const Change& c) {
                if (c.overflowed) {
                    overflowed = true;
                    s.residual = std::numeric_limits<double>::infinity();
                    return true;
                }
                if (decided.on()) decided.moved(c, coarse);
                s.residual = c.size();
                const Bound bound(c, run.contraction);
                distance = bound.distance;
                shift = bound.shift;
                changed = c.changed;
                s.decided += c.decided;
                s.converged = distance <= o.tolerance;
                return true;
            });
        ++s.iterations;
        --left;
        if (s.converged || overflowed || left == 0) break;
        coarse = coarse && distance > coarse_above;
        // Where the improvement changed almost no choice the policy is likely the last: its
        // values evaluated within the tolerance let the next full sweep prove it, where a
        // hundredth of the distance left one more improvement to make (each full sweep reads
        // every choice, an evaluation sweep one a state). Not while coarse: floats cannot
        // reach the tolerance.
        const bool settled = !coarse && changed * 1000 <= m.states;
        gather();
        // On two threads where the policy's rows are many, split by them.
        const auto policy_entries = static_cast<std::int64_t>(column.size());
        const std::size_t made = run_sweeps(
            m.states, policy_entries,
            split_at(m.states, policy_entries, [&](std::uint64_t st) { return start[st]; }), run.at,
            std::min(evaluation_sweeps, left),
            [&](const Values2& at, std::uint64_t lo, std::uint64_t hi) {
                return coarse ? evaluate(std::true_type{}, at, lo, hi)
                              : evaluate(std::false_type{}, at, lo, hi);
            },
            [&](const Change& c) {
                if (c.overflowed) return true; // the next full sweep stops the solve
                if (decided.on()) decided.moved(c, coarse);
                // The bound holds for the policy's own values as well; evaluating it far
                // closer than the improvement moved V buys little while the next
                // improvement moves it again.
                const double d = Bound(c, run.contraction).distance;
                return d <= o.tolerance || (!settled && d <= 0.01 * distance);
            });
        s.sweeps += made;
        left -= made;
    }
    const double applied = s.converged ? shift : 0;
    run.hand_over(m, applied, s);
    if (decided.on()) decided.shifted(applied);
    finish(m, o, s, decided, policy.data());
}

void solve(const Mdp& m, const SolverOptions& o, Solution& into) {
    check_options(o);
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
        policy_iteration(m, o, into);
}

Solution solve(const Mdp& m, const SolverOptions& o) {
    Solution s;
    solve(m, o, s);
    return s;
}

namespace {

// A Solution of this MDP: its values and policy (and Q, if kept) have the MDP's sizes.
void require_solution_of(const Mdp& m, const Solution& s) {
    if (static_cast<std::uint64_t>(s.values.size()) != m.states || s.policy.size() != m.states ||
        (s.q.size() != 0 && s.q.size() != m.choices()))
        throw std::invalid_argument("a Solution of " + std::to_string(s.values.size()) +
                                    " states for an MDP of " + std::to_string(m.states) +
                                    ": not a solution of this MDP");
}

// choice_value once the Solution and the choice are known to be the MDP's.
double value_of_choice(const Mdp& m, const Solution& s, std::int64_t c) {
    return s.q.size() > 0 ? s.q[c] : q_of(m, c, s.values, s.discount);
}

} // namespace

double choice_value(const Mdp& m, const Solution& s, std::int64_t c) {
    require_solution_of(m, s);
    if (c < 0 || c >= m.choices())
        throw std::out_of_range("choice " + std::to_string(c) + " of an MDP of " +
                                std::to_string(m.choices()) + " choices");
    return value_of_choice(m, s, c);
}

std::vector<std::size_t> best_actions(const Mdp& m, const Solution& s, std::uint64_t state,
                                      double tolerance) {
    require_solution_of(m, s);
    if (state >= m.states)
        throw std::out_of_range("state " + std::to_string(state) + " of an MDP of " +
                                std::to_string(m.states) + " states");
    std::vector<std::size_t> out;
    if (s.policy[state] < 0) return out;
    double best = -std::numeric_limits<double>::infinity();
    for (Index c = m.first_choice[state]; c < m.first_choice[state + 1]; ++c)
        best = std::max(best, value_of_choice(m, s, c));
    for (Index c = m.first_choice[state]; c < m.first_choice[state + 1]; ++c)
        if (value_of_choice(m, s, c) >= best - tolerance * (1 + std::abs(best)))
            out.push_back(m.choice_action[static_cast<std::size_t>(c)]);
    std::sort(out.begin(), out.end());
    return out;
}

} // namespace rapport::engine

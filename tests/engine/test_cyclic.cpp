// The cyclic solvers (Jacobi sweeps stopped by a span bound, on two threads where the MDP is
// large) against plain value iteration in double precision run far past the tolerance: values
// within the tolerance, the policies the same up to ties.
#include "engine/mdp.hpp"
#include "engine/solver.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <tuple>

using namespace rapport;
using namespace rapport::engine;

namespace {

// Random successors and probabilities; about one state in `terminal_one_in` without choices.
// With `clusters` > 1 the states fall into that many blocks and a successor leaves its state's
// block only with probability `leave`: a chain that mixes slowly, so that the span of a
// sweep's change falls hardly faster than the discount. With `varied`, each choice has 1 to
// 2 * `successors` of them, so that rows of one length and of several meet in a block.
Mdp random_cyclic_mdp(std::uint64_t states, std::size_t actions, std::size_t successors,
                      std::uint64_t terminal_one_in, std::mt19937_64& rng,
                      std::uint64_t clusters = 1, double leave = 1, bool varied = false) {
    MdpBuilder b(states, actions);
    std::uniform_real_distribution<double> unit(0, 1);
    std::vector<std::pair<std::uint64_t, double>> next(successors);
    const std::uint64_t block = states / clusters;
    for (std::uint64_t s = 0; s < states; ++s) {
        if (rng() % terminal_one_in == 0) continue;
        const std::uint64_t first = std::min(s / block, clusters - 1) * block;
        const std::uint64_t size = s / block >= clusters - 1 ? states - first : block;
        for (std::size_t a = 0; a < actions; ++a) {
            if (varied) next.resize(1 + rng() % (2 * successors));
            double total = 0;
            for (auto& [j, p] : next) {
                j = unit(rng) < leave ? rng() % states : first + rng() % size;
                p = 0.05 + unit(rng);
                total += p;
            }
            for (auto& [j, p] : next)
                p /= total;
            b.add_choice(s, a, 2 * unit(rng) - 1, next);
        }
    }
    return b.build();
}

// Jacobi value iteration as the solver made it before (double, from the previous sweep's
// values), run until its values are provably within 1e-12 of the fixed point.
std::vector<double> reference_values(const Mdp& m, double g) {
    std::vector<double> v(m.states, 0), next(m.states, 0);
    for (;;) {
        double change = 0;
        for (std::uint64_t s = 0; s < m.states; ++s) {
            double best = m.first_choice[s] == m.first_choice[s + 1] ? 0 : -1e300;
            for (auto c = m.first_choice[s]; c < m.first_choice[s + 1]; ++c) {
                double expected = 0;
                for (Transitions::InnerIterator it(m.transitions, c); it; ++it)
                    expected += it.value() * v[static_cast<std::size_t>(it.col())];
                best = std::max(best, m.choice_reward[static_cast<std::size_t>(c)] + g * expected);
            }
            next[s] = best;
            change = std::max(change, std::abs(best - v[s]));
        }
        v.swap(next);
        if (change * g / (1 - g) <= 1e-12) return v;
    }
}

// Choices whose order changes late, at each state its own sweep, by how far V moved since: a
// bound on that move must cover it. Two worlds of n states (`rising` false): A's rewards are
// about 1, B's about 0; each state may stay in its world (3 successors there) or cross to the
// other at a cost drawn up to 1, and as A's values rise above B's, B's states turn to
// crossing. One world whose values all rise alike (`rising` true; with `to_end`, n / 10 states
// without a choice besides): each state may take a reward of 1 for a row that keeps only `kept` of
// its mass in the world, the rest going to a state without a choice, whose value stays 0 (with
// `to_end`), or lost; or up to `extra` less for a row that keeps it all. Every state takes the
// first at first, so V rises alike everywhere (no span a bound could lean on), and each turns
// to the second once V has risen by what its lower reward costs.
Mdp late_choices_mdp(std::uint64_t n, bool rising, double kept, bool to_end, double extra,
                     std::mt19937_64& rng) {
    const std::uint64_t ends = rising && to_end ? n / 10 : 0;
    MdpBuilder b(rising ? n + ends : 2 * n, 2);
    std::uniform_real_distribution<double> unit(0, 1);
    std::vector<std::pair<std::uint64_t, double>> row;
    const auto successors = [&](std::uint64_t first, double mass) {
        row.clear();
        for (int k = 0; k < 3; ++k)
            row.emplace_back(first + rng() % n, 0.2 + unit(rng));
        double total = 0;
        for (const auto& [j, p] : row)
            total += p;
        for (auto& [j, p] : row)
            p *= mass / total;
        if (to_end && mass < 1) row.emplace_back(n + rng() % ends, 1 - mass);
        return row;
    };
    for (std::uint64_t s = 0; s < (rising ? n : 2 * n); ++s) {
        if (rising) {
            b.add_choice(s, 0, 1 - extra * unit(rng), successors(0, 1));
            b.add_choice(s, 1, 1, successors(0, kept));
            continue;
        }
        const bool in_a = s < n;
        b.add_choice(s, 0, (in_a ? 1 : 0) + 0.1 * unit(rng), successors(in_a ? 0 : n, 1));
        b.add_choice(s, 1, (in_a ? 1 : 0) - unit(rng), successors(in_a ? n : 0, 1));
    }
    return b.build();
}

} // namespace

TEST_CASE("the cyclic solvers are within the tolerance of the fixed point") {
    struct Case {
        std::uint64_t states;
        std::size_t actions, successors;
        double discount;
        std::uint64_t terminal_one_in = 7; // no terminal states: the bounds' factors are both g
        std::uint64_t clusters = 1;
        double leave = 1;
    };
    // The 30,000-state MDPs are large enough (1.0 to 1.2 million transitions) for the sweeps to run
    // on two threads; the clustered ones mix slowly (the span falls at about g (1 - leave)).
    const std::vector<Case> cases = {{40, 3, 2, 0.5},
                                     {500, 5, 3, 0.9},
                                     {3000, 10, 5, 0.95},
                                     {2000, 4, 1, 0.99},
                                     {30000, 8, 5, 0.9},
                                     {500, 5, 3, 0.9, 1u << 30},
                                     {3000, 10, 5, 0.95, 1u << 30},
                                     {30000, 8, 5, 0.95, 1u << 30},
                                     {300, 3, 3, 0.999, 1u << 30},
                                     {600, 4, 3, 0.99, 1u << 30, 4, 0.002},
                                     {600, 4, 3, 0.999, 1u << 30, 6, 0.0005},
                                     {600, 4, 3, 0.99, 9, 4, 0.002},
                                     {400, 3, 2, 0.999, 1u << 30, 400, 0}};
    for (std::uint64_t seed = 1; seed <= 3; ++seed)
        for (const Case& k : cases) {
            if (k.states > 10000 && seed > 1) continue; // one large MDP is enough
            std::mt19937_64 rng(seed);
            const Mdp m = random_cyclic_mdp(k.states, k.actions, k.successors, k.terminal_one_in,
                                            rng, k.clusters, k.leave);
            REQUIRE_FALSE(topological_order(m));
            const std::vector<double> ref = reference_values(m, k.discount);
            for (const double tolerance : {1e-3, 1e-6, 1e-9}) {
                SolverOptions o;
                o.discount = k.discount;
                o.tolerance = tolerance;
                const Solution vi = value_iteration(m, o), pi = policy_iteration(m, o),
                               chosen = solve(m, o);
                // Policy iteration with coarse sweeps (V read as floats) at every size.
                o.coarse_from_states = 0;
                const Solution coarse = policy_iteration(m, o);
                for (const Solution* s : {&vi, &pi, &chosen, &coarse}) {
                    const std::string what = (s == &vi       ? "VI"
                                              : s == &pi     ? "PI"
                                              : s == &coarse ? "PI, coarse"
                                                             : "solve") +
                                             std::string(" seed ") + std::to_string(seed) + ", " +
                                             std::to_string(k.states) + " states, g " +
                                             std::to_string(k.discount) + ", clusters " +
                                             std::to_string(k.clusters) + ", tolerance " +
                                             std::to_string(tolerance);
                    CAPTURE(what);
                    REQUIRE(s->converged);
                    double worst = 0;
                    for (std::uint64_t st = 0; st < m.states; ++st)
                        worst = std::max(
                            worst, std::abs(s->values[static_cast<Eigen::Index>(st)] - ref[st]));
                    CHECK(worst <= tolerance + 1e-12);
                    // Q from values within the tolerance is within g * tolerance of the true
                    // Q, so the chosen action is within twice that of the best: a tie at that
                    // tolerance, or the reference's own best where it has a clear one.
                    Solution reference = *s;
                    for (std::uint64_t st = 0; st < m.states; ++st)
                        reference.values[static_cast<Eigen::Index>(st)] = ref[st];
                    reference.q.resize(0);
                    std::size_t different = 0;
                    for (std::uint64_t st = 0; st < m.states; ++st) {
                        if (s->policy[st] < 0) {
                            different += m.first_choice[st] != m.first_choice[st + 1];
                            continue;
                        }
                        const auto tied = best_actions(m, reference, st, 2 * tolerance);
                        const auto action =
                            m.choice_action[static_cast<std::size_t>(s->policy[st])];
                        different += std::find(tied.begin(), tied.end(), action) == tied.end();
                    }
                    CHECK(different == 0);
                }
                // Sweeps count what they say: value iteration's are its iterations; policy
                // iteration's include the evaluation sweeps between its improvements.
                CHECK(vi.sweeps == vi.iterations);
                CHECK(pi.sweeps > pi.iterations);
                CHECK(chosen.values == pi.values);
            }
        }
}

TEST_CASE("a cyclic solve stops at its sweep budget and says it did not converge") {
    std::mt19937_64 rng(5);
    const Mdp m = random_cyclic_mdp(200, 3, 3, 1000, rng);
    SolverOptions o;
    o.discount = 0.99;
    o.tolerance = 1e-12;
    o.max_iterations = 5;
    for (const Solution& s : {value_iteration(m, o), policy_iteration(m, o)}) {
        CHECK_FALSE(s.converged);
        CHECK(s.sweeps <= 5);
        CHECK(s.residual > 0);
    }
}

// A sweep sums several choices' rows at once; each must have the bits of choice_value(), which
// sums one row alone: the values after k + 1 sweeps are the best choice_value() from those after
// k. Rows of unequal length (successors drawn twice are merged) and choice counts that are not
// a multiple of the block meet every path, the 30,000-state MDP the two threads.
TEST_CASE("a sweep's Q has the bits of choice_value") {
    // Rows of one length (summed by the unrolled path, fixed_row_sums) and of varied lengths,
    // up to twice the longest the unrolled path takes (the general one).
    for (const auto& [states, actions, varied] :
         {std::tuple<std::uint64_t, std::size_t, bool>{50, 3, false},
          {300, 6, false},
          {200, 9, false},
          {30000, 8, false},
          {300, 9, true},
          {30000, 8, true}}) {
        CAPTURE(varied);
        std::mt19937_64 rng(states + actions);
        const Mdp m = random_cyclic_mdp(states, actions,
                                        varied         ? 8
                                        : states < 100 ? 4
                                                       : 5,
                                        5, rng, 1, 1, varied);
        SolverOptions o;
        o.discount = 0.9;
        o.tolerance = 1e-15;
        o.keep_q = false;
        for (std::size_t k = 1; k <= 3; ++k) {
            o.max_iterations = k;
            const Solution before = value_iteration(m, o);
            o.max_iterations = k + 1;
            const Solution after = value_iteration(m, o);
            REQUIRE_FALSE(after.converged);
            std::uint64_t compared = 0;
            for (std::uint64_t st = 0; st < m.states; ++st) {
                if (m.first_choice[st] == m.first_choice[st + 1]) continue;
                double best = -std::numeric_limits<double>::infinity();
                for (auto c = m.first_choice[st]; c < m.first_choice[st + 1]; ++c)
                    best = std::max(best, choice_value(m, before, c));
                CHECK(after.values[static_cast<Eigen::Index>(st)] == best);
                ++compared;
            }
            CHECK(compared > states / 2);
        }
    }
}

TEST_CASE("a cyclic solve into an earlier solution equals one afresh, in the memory it had") {
    // The reused solution holds another MDP's values, policy and gathered rows, of other sizes
    // (terminal states among them, whose values no sweep writes); none may leak into the next.
    std::mt19937_64 rng(11);
    Solution reused;
    for (const bool keep_q : {false, true})
        for (const std::uint64_t states : {300, 40, 1000, 1000, 30000, 30000}) {
            CAPTURE(states);
            const Mdp m = random_cyclic_mdp(states, 4, 3, 6, rng);
            SolverOptions o;
            o.discount = 0.95;
            o.tolerance = 1e-8;
            o.keep_q = keep_q;
            for (const bool policy : {true, false}) {
                const Solution fresh = policy ? policy_iteration(m, o) : value_iteration(m, o);
                const auto* values = reused.values.data();
                const auto* other = reused.scratch.values.data();
                const bool same_size = reused.values.size() == static_cast<Eigen::Index>(states);
                if (policy)
                    policy_iteration(m, o, reused);
                else
                    value_iteration(m, o, reused);
                CHECK(reused.values == fresh.values);
                CHECK(reused.q == fresh.q);
                CHECK(reused.policy == fresh.policy);
                CHECK(reused.sweeps == fresh.sweeps);
                CHECK(reused.iterations == fresh.iterations);
                CHECK(reused.converged);
                if (same_size) { // solved again at its size: no new memory
                    CHECK(reused.values.data() == values);
                    CHECK(reused.scratch.values.data() == other);
                }
            }
            solve(m, o, reused); // solve() takes the same path
            CHECK(reused.values == policy_iteration(m, o).values);
        }
}

// Policy iteration's first sweeps may read V as floats (coarse sweeps), its last ones read
// doubles: the values must reach the tolerance all the same, far below what floats can hold
// (the first test case), also where V is so small that floats are subnormal and round by a
// fixed step, not by a share of the value; an MDP whose values do not fit a float must be
// solved as doubles throughout. Value iteration never reads floats: the reference here. A
// budget keeps a solver that stayed coarse from running for long.
TEST_CASE("policy iteration reads V as floats only far from the fixed point and where they fit") {
    std::mt19937_64 rng(17);
    const Mdp m = random_cyclic_mdp(3000, 5, 4, 40, rng);
    for (const auto& [scale, tolerance] : {std::pair{1e38, 1e28},      // V up to 2e39: past 3.4e38
                                           std::pair{1e-44, 1e-55}}) { // V of subnormal floats
        CAPTURE(scale);
        Mdp scaled = m;
        for (double& r : scaled.choice_reward)
            r *= scale;
        SolverOptions o;
        o.discount = 0.95;
        o.tolerance = tolerance;
        o.max_iterations = 2000;
        o.coarse_from_states = 0;
        const Solution vi = value_iteration(scaled, o), pi = policy_iteration(scaled, o);
        REQUIRE(vi.converged);
        REQUIRE(pi.converged);
        double worst = 0;
        for (std::uint64_t st = 0; st < scaled.states; ++st) {
            const auto i = static_cast<Eigen::Index>(st);
            REQUIRE(std::isfinite(pi.values[i]));
            worst = std::max(worst, std::abs(pi.values[i] - vi.values[i]));
        }
        CHECK(worst <= 2 * tolerance);
        CHECK(pi.policy == vi.policy);
    }
}

// Policy iteration gathers its policy's rows for the evaluation sweeps (on two threads where
// the MDP is large) and, once few states change their choice, copies only theirs again:
// whatever it copied, the rows it evaluated with last must be those of the policy it gathered
// for, state by state.
TEST_CASE("policy iteration evaluates the rows of the policy it gathered") {
    Solution s; // re-solved into across MDPs of two sizes
    for (const bool varied : {false, true})
        for (const std::uint64_t seed : {1, 2, 3}) {
            CAPTURE(varied);
            CAPTURE(seed);
            std::mt19937_64 rng(seed);
            // Over 1 << 20 transitions (1.07 and some 1.3 million), so the rows are gathered on
            // two threads; rows of varied length make most gathers whole ones again.
            const Mdp m = varied ? random_cyclic_mdp(34000, 8, 5, 9, rng, 1, 1, true)
                                 : random_cyclic_mdp(30000, 8, 5, 9, rng);
            REQUIRE(m.transitions.nonZeros() > (1 << 20));
            SolverOptions o;
            o.discount = 0.99;
            o.tolerance = 1e-10;
            for (const std::size_t budget : {2, 20, 60, 100000}) {
                o.max_iterations = budget;
                policy_iteration(m, o, s);
                const auto& k = s.scratch;
                REQUIRE(k.gathered.size() == m.states);
                // States whose gathered row, offsets or reward are not their choice's (counted,
                // not checked one by one: a million checks are slow under the sanitizers).
                std::uint64_t rows = 0, wrong = 0;
                for (std::uint64_t st = 0; st < m.states; ++st) {
                    const std::int64_t c = k.gathered[st];
                    if (c < 0) {
                        wrong += k.start[st + 1] != k.start[st];
                        continue;
                    }
                    ++rows;
                    bool same = k.reward[st] == m.choice_reward[static_cast<std::size_t>(c)];
                    auto at = k.start[st];
                    for (Transitions::InnerIterator it(m.transitions, c); it; ++it, ++at)
                        same &= at < k.start[st + 1] && k.column[at] == it.col() &&
                                k.probability[at] == it.value();
                    wrong += !same || at != k.start[st + 1];
                }
                CHECK(wrong == 0);
                CHECK(rows > m.states / 2);
            }
            CHECK(s.converged);
            CHECK(s.iterations > 3); // improvements after the first gather: rows copied again
        }
}

// Policy iteration's full sweeps back up only the chosen choice of a state that is decided (its
// choice led the others by more than the values have moved since can undo; engine/solver.cpp,
// Decided), and its final greedy pass without Q keeps a decided state's choice. Values, Q,
// policy and counts must be those of the sweeps that read every choice, to the bit: on MDPs
// whose choices keep changing late (rewards on a grid of quarters, so that choices tie or
// nearly tie; chains that mix slowly), with states without a choice (their value stays 0
// whatever the others do), rows that sum to less than 1 (a change the same everywhere then
// moves choices' Q unlike), rows of varied length, V read as floats, two threads, and solves
// cut short by their budget.
TEST_CASE("policy iteration's decided states give the bits of the sweeps that read every choice") {
    struct Case {
        std::uint64_t states;
        std::size_t actions, successors;
        double discount;
        std::uint64_t terminal_one_in;
        std::uint64_t clusters = 1;
        double leave = 1;
        bool varied = false;
        double least_mass = 1; // rows scaled to a mass in [least_mass, 1]
        bool quarters = false; // rewards rounded to quarters
    };
    const std::vector<Case> cases = {
        {3000, 6, 4, 0.95, 9},
        {3000, 6, 4, 0.99, 1u << 30, 4, 0.01},
        {3000, 6, 4, 0.95, 1u << 30, 1, 1, false, 0.6},
        {3000, 6, 4, 0.95, 12, 1, 1, true, 0.8, true},
        {2000, 8, 3, 0.9, 1u << 30, 1, 1, false, 1, true},
        {2000, 8, 3, 0.99, 1u << 30, 8, 0.02, false, 0.9, true},
        {34000, 8, 5, 0.95, 9, 1, 1, true}, // 1.3 million transitions: two threads
    };
    std::vector<std::pair<Mdp, double>> mdps; // and the discount
    for (const Case& k : cases) {
        std::mt19937_64 rng(k.states + k.actions);
        Mdp m = random_cyclic_mdp(k.states, k.actions, k.successors, k.terminal_one_in, rng,
                                  k.clusters, k.leave, k.varied);
        std::uniform_real_distribution<double> mass(k.least_mass, 1);
        for (Eigen::Index c = 0; c < m.transitions.outerSize(); ++c) {
            const double scale = mass(rng);
            for (Transitions::InnerIterator it(m.transitions, c); it; ++it)
                it.valueRef() *= scale;
        }
        if (k.quarters)
            for (double& r : m.choice_reward)
                r = std::round(r * 4) / 4;
        mdps.emplace_back(std::move(m), k.discount);
    }
    // Two worlds; one world whose leaky rows keep 0.8 of their mass (V rising alike everywhere
    // moves the choices' Q apart); one whose send 0.3 of it to states without a choice. In both
    // V rises from 1 to about 4 under the leaky rows, and a state turns once 0.2 or 0.3 times
    // that rise exceeds its cost, drawn up to 0.8.
    std::mt19937_64 rng(99);
    mdps.emplace_back(late_choices_mdp(1500, false, 1, false, 0, rng), 0.95);
    mdps.emplace_back(late_choices_mdp(1500, true, 0.8, false, 0.8, rng), 0.95);
    mdps.emplace_back(late_choices_mdp(1500, true, 0.7, true, 0.8, rng), 0.95);
    for (const auto& [m, discount] : mdps) {
        for (const bool keep_q : {false, true})
            for (const std::uint64_t coarse_from : {std::uint64_t{1} << 19, std::uint64_t{0}})
                for (const std::size_t budget : {4, 30, 100000}) {
                    if (m.states > 10000 && budget != 100000) continue; // the large one once
                    const std::string what =
                        std::to_string(m.states) + " states, g " + std::to_string(discount) +
                        ", keep_q " + std::to_string(keep_q) + ", coarse from " +
                        std::to_string(coarse_from) + ", budget " + std::to_string(budget);
                    CAPTURE(what);
                    SolverOptions o;
                    o.discount = discount;
                    o.tolerance = 1e-9;
                    o.keep_q = keep_q;
                    o.coarse_from_states = coarse_from;
                    o.max_iterations = budget;
                    o.skip_decided = false;
                    const Solution full = policy_iteration(m, o);
                    o.skip_decided = true;
                    const Solution decided = policy_iteration(m, o);
                    CHECK(decided.values == full.values);
                    CHECK(decided.q == full.q);
                    CHECK(decided.policy == full.policy);
                    CHECK(decided.sweeps == full.sweeps);
                    CHECK(decided.iterations == full.iterations);
                    CHECK(decided.residual == full.residual);
                    CHECK(decided.converged == full.converged);
                    CHECK(full.decided == 0);
                    if (budget == 100000) { // improvements after the first: states decided
                        CHECK(full.converged);
                        CHECK(full.iterations >= 3);
                        CHECK(decided.decided > m.states / 2);
                    }
                }
    }
}

namespace {

// Solves with and without decided states; the values' bits, Q and policy must be the same.
void same_as_full_sweeps(const Mdp& m, SolverOptions o) {
    o.skip_decided = false;
    const Solution full = policy_iteration(m, o);
    o.skip_decided = true;
    const Solution decided = policy_iteration(m, o);
    CHECK(std::memcmp(decided.values.data(), full.values.data(), m.states * sizeof(double)) == 0);
    CHECK(decided.q == full.q);
    CHECK(decided.policy == full.policy);
    CHECK(decided.sweeps == full.sweeps);
}

// State 0 (W) loops on itself with reward 1; state 1 has no choice. Each of the n other states
// may go to state 1 with reward 1 or to W with reward 1 - gap, gaps spread over (0, 0.5]: every
// state with a choice moves by 1 in the first sweep (no span), but W's successors gain g where
// state 1's gain nothing, so with g = 0.5 every state but the last turns to W.
Mdp to_a_state_without_choice(int n) {
    MdpBuilder b(2 + static_cast<std::uint64_t>(n), 2);
    b.add_choice(0, 0, 1, {{0, 1.0}});
    for (int i = 0; i < n; ++i) {
        b.add_choice(2 + static_cast<std::uint64_t>(i), 0, 1, {{1, 1.0}});
        b.add_choice(2 + static_cast<std::uint64_t>(i), 1, 1 - 0.5 * (i + 1) / n, {{0, 1.0}});
    }
    return b.build();
}

// Each state may take a tiny reward r on a row of half the mass, or nothing on a whole row: the
// first sweep's change is r everywhere, which proves convergence at once, and the final shift
// (some r g / (1 - g), far above r) turns every state to the whole row.
Mdp shifted_at_once(std::uint64_t n, double r, std::mt19937_64& rng) {
    MdpBuilder b(n, 2);
    for (std::uint64_t s = 0; s < n; ++s) {
        b.add_choice(s, 0, r, {{rng() % n, 0.25}, {rng() % n, 0.25}});
        b.add_choice(s, 1, 0, {{rng() % n, 0.5}, {rng() % n, 0.5}});
    }
    return b.build();
}

// States 0 and 1 loop on themselves with rewards that round to floats downwards and upwards;
// each of the n others goes to one or the other, at rewards whose difference is spread just
// around what V read as floats misleads a sweep by.
Mdp rounded_by_floats(int n) {
    MdpBuilder b(2 + static_cast<std::uint64_t>(n), 2);
    const double high = 1 + 0.49 * 0x1p-23, low = 2 + 0.51 * 0x1p-22, r = 1.5 + 0.49 * 0x1p-23;
    b.add_choice(0, 0, high, {{0, 1.0}});
    b.add_choice(1, 0, low, {{1, 1.0}});
    for (int i = 0; i < n; ++i) {
        const double gap = 0.75 - 4e-7 + 8e-7 * i / (n - 1);
        b.add_choice(2 + static_cast<std::uint64_t>(i), 0, r, {{0, 1.0}});
        b.add_choice(2 + static_cast<std::uint64_t>(i), 1, r - gap, {{1, 1.0}});
    }
    return b.build();
}

} // namespace

// Each part of the bound on how far the values moved, where it alone keeps a state undecided
// (an independent review's MDPs): the widening to 0 for states without a choice, the final
// shift, the float rounding of coarse sweeps; a negative discount (the bound takes |g|); and
// subnormal values, whose rounding is absolute, not relative.
TEST_CASE("policy iteration's decided states: each part of the bound holds where it matters") {
    SolverOptions o;
    o.keep_q = false;
    o.discount = 0.5;
    for (const std::size_t budget : {1, 3}) {
        o.max_iterations = budget;
        same_as_full_sweeps(to_a_state_without_choice(64), o);
    }
    std::mt19937_64 rng(1);
    o = {};
    o.discount = 0.9;
    for (const bool keep_q : {false, true}) {
        o.keep_q = keep_q;
        same_as_full_sweeps(shifted_at_once(400, 2e-10, rng), o);
    }
    o = {};
    o.discount = 0.5;
    o.keep_q = false;
    o.max_iterations = 2;
    o.coarse_from_states = 0;
    same_as_full_sweeps(rounded_by_floats(2000), o);
    for (const double discount : {-0.5, -0.9}) {
        CAPTURE(discount);
        std::mt19937_64 again(7);
        o = {};
        o.discount = discount;
        o.keep_q = false;
        same_as_full_sweeps(random_cyclic_mdp(2000, 6, 4, 1u << 30, again), o);
    }
    // Two states loop with reward 8 d (d the least subnormal); a third may take 7 d to reach
    // both or 8 d to reach one: the full pass finds both choices' Q equal after the shift.
    const double d = 0x1p-1074;
    for (const double g : {0.3, 0.45, 0.6, 0.7, 0.8, 0.9})
        for (const double p : {0.25, 0.5, 0.7})
            for (int k = 1; k <= 40; ++k) {
                MdpBuilder b(3, 2);
                b.add_choice(0, 0, k * d, {{0, 1.0}});
                b.add_choice(1, 0, k * d, {{1, 1.0}});
                b.add_choice(2, 0, (k - 1) * d, {{0, p}, {1, 1 - p}});
                b.add_choice(2, 1, k * d, {{0, 1.0}});
                o = {};
                o.discount = g;
                o.keep_q = false;
                same_as_full_sweeps(b.build(), o);
            }
}

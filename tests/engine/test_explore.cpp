// Exploration policies (engine/explore.hpp): the spec parser, the closed-form distributions of
// greedy and epsilon against their frequencies, Thompson's estimate against its frequency, the
// robust learner's posterior, and the simulator's use of them.
#include "engine/explore.hpp"
#include "engine/simulator.hpp"
#include "grammar/reader.hpp"
#include "learn/learner.hpp"
#include "tests/support/video_world.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <fstream>
#include <numeric>

using namespace rapport;
using namespace rapport::engine;

namespace {

std::string parse_error(const std::string& spec) {
    try {
        parse_exploration(spec);
    } catch (const std::invalid_argument& e) {
        return e.what();
    }
    return "(accepted)";
}

// Four open actions; the third (index 2) is the best.
std::vector<OpenAction> four() {
    return {{0, 0.2, 0.2, {}}, {1, -0.5, -0.5, {}}, {2, 0.9, 0.9, {}}, {3, 0.1, 0.1, {}}};
}

double sum(const std::vector<double>& v) {
    return std::accumulate(v.begin(), v.end(), 0.0);
}

// The frequency of each index over `n` choices with generators seeded 1..n, and the largest
// distance from `expected` in binomial standard errors.
double worst_z(const Exploration& e, const std::vector<OpenAction>& open, Ties ties,
               const std::vector<double>& expected, int n) {
    std::vector<double> count(open.size(), 0);
    for (int s = 1; s <= n; ++s) {
        std::mt19937_64 random(static_cast<std::uint64_t>(s));
        ++count[choose(e, open, random, ties).index];
    }
    double worst = 0;
    for (std::size_t k = 0; k < open.size(); ++k) {
        const double p = expected[k];
        const double se = std::sqrt(std::max(p * (1 - p), 1e-12) / n);
        worst = std::max(worst, std::abs(count[k] / n - p) / se);
    }
    return worst;
}

using testing::VideoWorld;

} // namespace

TEST_CASE("exploration specs: greedy, epsilon:E, thompson; anything else is refused, said") {
    CHECK(parse_exploration("greedy").kind == Exploration::Kind::greedy);
    CHECK(parse_exploration("thompson").kind == Exploration::Kind::thompson);
    const auto e = parse_exploration("epsilon:0.25");
    CHECK(e.kind == Exploration::Kind::epsilon);
    CHECK(e.epsilon == 0.25);
    CHECK(parse_exploration("epsilon:0").epsilon == 0);
    CHECK(parse_exploration("epsilon:1").epsilon == 1);
    CHECK(parse_exploration("epsilon:1e-2").epsilon == 0.01);
    CHECK(exploration_name(parse_exploration("epsilon:0.1")) == "epsilon:0.1");
    CHECK(exploration_name(parse_exploration("thompson")) == "thompson");
    CHECK(parse_error("Greedy") ==
          "expected greedy, epsilon:E (E a number in [0, 1]) or thompson, found 'Greedy'");
    CHECK(parse_error("") ==
          "expected greedy, epsilon:E (E a number in [0, 1]) or thompson, found ''");
    CHECK(parse_error("epsilon").find("found 'epsilon'") != std::string::npos);
    CHECK(parse_error("thompson:1").find("found 'thompson:1'") != std::string::npos);
    for (const char* bad : {"epsilon:", "epsilon:1.5", "epsilon:-0.1", "epsilon:nan", "epsilon:inf",
                            "epsilon:0.1x", "epsilon: 0.1", "epsilon:0x1p-2"}) {
        CAPTURE(bad);
        CHECK(parse_error(bad) ==
              "expected epsilon:E with E a number in [0, 1] (as epsilon:0.1), found '" +
                  std::string(bad) + "'");
    }
}

TEST_CASE("greedy: the first of the ties with probability 1, or each of k ties with 1/k") {
    std::mt19937_64 random(1);
    const std::mt19937_64 before = random;
    auto open = four();
    const auto c = choose({}, open, random);
    CHECK(c.index == 2);
    CHECK(c.probability == 1);
    CHECK(c.distribution == std::vector<double>{0, 0, 1, 0});
    CHECK_FALSE(c.estimated);
    CHECK(random == before); // Ties::first draws nothing
    open[0].q = 0.9 - 1e-12; // within the planner's tolerance
    CHECK(greedy_ties(open) == std::vector<std::size_t>{0, 2});
    CHECK(choose({}, open, random).index == 0);
    const auto u = choose({}, open, random, Ties::uniform);
    CHECK(u.probability == 0.5);
    CHECK(u.distribution == std::vector<double>{0.5, 0, 0.5, 0});
    CHECK(worst_z({}, open, Ties::uniform, u.distribution, 4000) < 4);
    CHECK_THROWS_AS(choose({}, {}, random), std::invalid_argument);
}

TEST_CASE("under unknown values: expectations over the completions, and greedy prefers the tie "
          "whose answer tells them apart") {
    // Two completions, 0.75 and 0.25. Action 0 is liked in the first only, action 1 nowhere
    // ruled (reward 0), action 2 disliked in both, action 3 open in the first only.
    const std::vector<Completion> completed{{{0}, 0.75}, {{1}, 0.25}};
    const auto open_in = [](const Situation& s) -> std::vector<OpenAction> {
        if (s[0] == 0)
            return {{0, 1, 1, {}, 0}, {1, 0.5, 0, {}, 0}, {2, -1, -1, {}, 0}, {3, 2, 2, {}, 0}};
        return {{0, -1, -1, {}, 0}, {1, 0.5, 0, {}, 0}, {2, -1, -1, {}, 0}};
    };
    const auto open = expected_open(completed, open_in);
    REQUIRE(open.size() == 3);
    CHECK(open[0].action == 0);
    CHECK(open[0].q == doctest::Approx(0.5));
    CHECK(open[0].reward == doctest::Approx(0.5));
    CHECK(open[1].q == doctest::Approx(0.5));
    CHECK(open[1].reward == 0);
    CHECK(open[2].q == doctest::Approx(-1));
    // Action 0's answer: a yes with 0.9 in the first, 0.1 in the second (completion_flip):
    // H(0.75 * 0.9 + 0.25 * 0.1) - H(0.9), in nats. The others predict the same everywhere.
    const auto h = [](double p) { return -p * std::log(p) - (1 - p) * std::log(1 - p); };
    CHECK(open[0].information == doctest::Approx(h(0.7) - h(0.9)));
    CHECK(open[1].information == doctest::Approx(0).epsilon(1e-12));
    CHECK(open[2].information == doctest::Approx(0).epsilon(1e-12));
    // Actions 0 and 1 tie on q; 0 tells the completions apart, 1 does not (it comes first
    // when reordered, so that declaration order alone would pick it).
    CHECK(greedy_ties(open) == std::vector<std::size_t>{0});
    std::vector<OpenAction> reordered{open[1], open[0], open[2]};
    std::mt19937_64 random(1);
    CHECK(choose({}, reordered, random).index == 1);
    const auto u = choose({}, reordered, random, Ties::uniform);
    CHECK(u.index == 1);
    CHECK(u.probability == 1);
    // With whole profiles (every information 0) the q ties stay.
    for (auto& o : reordered)
        o.information = 0;
    CHECK(greedy_ties(reordered) == std::vector<std::size_t>{0, 1});
    CHECK(expected_open({}, open_in).empty());
}

TEST_CASE("epsilon: p(a) = E/n + (1 - E)[a greedy], and the choices follow it") {
    const auto open = four();
    const Exploration e = parse_exploration("epsilon:0.3");
    std::mt19937_64 random(5);
    const auto c = choose(e, open, random);
    const std::vector<double> expected{0.075, 0.075, 0.075 + 0.7, 0.075};
    for (std::size_t k = 0; k < 4; ++k)
        CHECK(c.distribution[k] == doctest::Approx(expected[k]).epsilon(1e-12));
    CHECK(sum(c.distribution) == doctest::Approx(1));
    CHECK(c.probability == c.distribution[c.index]);
    // Frequencies within 4 binomial standard errors of the formula (one in ~16,000 to fail by
    // chance; a policy off by 0.02 fails at 20,000 draws).
    CHECK(worst_z(e, open, Ties::first, expected, 20000) < 4);
    // And not within it of another E: the test can tell.
    CHECK(worst_z(parse_exploration("epsilon:0.4"), open, Ties::first, expected, 20000) > 4);
    // With ties broken at random, greedy's share is split.
    auto tied = open;
    tied[3].q = 0.9;
    const auto t = choose(e, tied, random, Ties::uniform);
    CHECK(t.distribution[2] == doctest::Approx(0.075 + 0.35));
    CHECK(t.distribution[3] == doctest::Approx(0.075 + 0.35));
    CHECK(sum(t.distribution) == doctest::Approx(1));
    // The ends: epsilon:1 is uniform, epsilon:0 is greedy and draws as greedy does.
    CHECK(choose(parse_exploration("epsilon:1"), open, random).probability == 0.25);
    std::mt19937_64 x(9), y(9);
    CHECK(choose(parse_exploration("epsilon:0"), tied, x, Ties::uniform).index ==
          choose({}, tied, y, Ties::uniform).index);
    CHECK(x == y);
}

TEST_CASE("thompson: the estimate of a choice's probability matches its frequency") {
    // Equal values but for the immediate reward: X ~ Beta(2, 1) against Y ~ Beta(1, 1), and
    // P(X > Y) = 2/3. A third action far behind is never chosen.
    std::vector<OpenAction> open{
        {0, 0.5, 0.0, {{1, 2, 1}}}, {1, 0.5, 0.0, {}}, {2, -5.0, -1.0, {{1, 1, 1}}}};
    const Exploration t = parse_exploration("thompson");
    std::mt19937_64 random(3);
    const auto c = choose(t, open, random);
    CHECK(c.estimated);
    CHECK(sum(c.distribution) == doctest::Approx(1));
    CHECK(c.distribution[2] == 0);
    // The estimate's standard error as documented: sqrt(p (1 - p) / 1001).
    CHECK(c.standard_error ==
          doctest::Approx(std::sqrt(c.probability * (1 - c.probability) / 1001)));
    const double se = std::sqrt(2.0 / 9 / 1001);
    CHECK(std::abs(c.distribution[0] - 2.0 / 3) < 4 * se);
    // Over many decisions, the frequency of each choice is the average estimate.
    const int n = 3000;
    double chose_first = 0, estimated = 0;
    for (int s = 1; s <= n; ++s) {
        std::mt19937_64 r(static_cast<std::uint64_t>(s));
        const auto d = choose(t, open, r, Ties::first, 200);
        chose_first += d.index == 0;
        estimated += d.distribution[0];
    }
    CHECK(std::abs(chose_first / n - 2.0 / 3) < 4 * std::sqrt(2.0 / 9 / n));
    CHECK(std::abs(estimated / n - 2.0 / 3) < 0.01);
    // A mixture: half Beta(50, 1), half Beta(1, 50) against a certain 0.5 (Beta(1e4, 1e4)):
    // chosen about half of the time.
    open = {{0, 0, 0, {{0.5, 50, 1}, {0.5, 1, 50}}}, {1, 0, 0, {{1, 1e4, 1e4}}}};
    const auto m = choose(t, open, random);
    CHECK(std::abs(m.distribution[0] - 0.5) < 4 * std::sqrt(0.25 / 1001));
}

TEST_CASE("a decision is reproducible from the generator's state") {
    std::vector<OpenAction> open{{0, 0.1, 0.1, {{1, 3, 2}}}, {1, 0.1, 0.1, {{1, 2, 3}}}};
    for (const char* spec : {"epsilon:0.5", "thompson"}) {
        CAPTURE(spec);
        const auto e = parse_exploration(spec);
        std::mt19937_64 a(42), b(42);
        for (int k = 0; k < 50; ++k) {
            const auto x = choose(e, open, a);
            const auto y = choose(e, open, b);
            CHECK(x.index == y.index);
            CHECK(x.distribution == y.distribution);
        }
        CHECK(a == b);
        // Another seed gives other choices somewhere.
        std::mt19937_64 c(43), d(42);
        int differ = 0;
        for (int k = 0; k < 50; ++k)
            differ += choose(e, open, c).index != choose(e, open, d).index;
        CHECK(differ > 0);
    }
}

TEST_CASE("the robust learner's posterior: a mixture over its sets, from its counts") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    auto robust = learn::make_learner(learn::Algorithm::robust, schema, {});
    CHECK_FALSE(learn::robust_posteriors(*learn::make_learner(learn::Algorithm::direct, schema, {}),
                                         Situation(schema.size(), 0)));
    Situation s(schema.size(), 0);
    const auto fresh = *learn::robust_posteriors(*robust, s);
    REQUIRE(fresh.size() == schema.activity().actions.size());
    CHECK(fresh[0] == learn::ChancePosterior{{1, 1, 1}});
    // Three yes for action 0 in s: every set's cell of s has Beta(0.05 + 3, 0.05).
    for (int k = 0; k < 3; ++k)
        robust->consume({0, s, 0, 0, 1.0, "t", 0, 0, 0, ""});
    const auto after = *learn::robust_posteriors(*robust, s);
    double weight = 0;
    for (const auto& c : after[0]) {
        weight += c.weight;
        CHECK(c.alpha == doctest::Approx(3.05));
        CHECK(c.beta == doctest::Approx(0.05));
    }
    CHECK(weight == doctest::Approx(1));
    CHECK(after[1] == learn::ChancePosterior{{1, 1, 1}});
    // Elsewhere, a set whose cell differs gives the unseen combination's Beta(1 + l, 1 + c - l),
    // and the empty set (always matching) still the counts.
    Situation other = s;
    other[0] = 1;
    const auto there = *learn::robust_posteriors(*robust, other);
    const double l = 3.05 / 3.1;
    bool unseen = false;
    for (const auto& c : there[0])
        unseen =
            unseen || (std::abs(c.alpha - (1 + l)) < 1e-9 && std::abs(c.beta - (2 - l)) < 1e-9);
    CHECK(unseen);
}

TEST_CASE("the simulator: greedy is the run it always was, exploration logs its probabilities") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    SimulationOptions o;
    o.traces = 150;
    o.seed = 4;
    // Every trace's user and first context, and every robot obsel's probability.
    auto run = [&](const char* spec, learn::Method method) {
        o.explore = parse_exploration(spec);
        std::vector<std::string> who;
        std::vector<double> probabilities;
        std::vector<std::string> actions;
        const auto r = simulate(schema, w.users, method, o, [&](const Trace& t) {
            std::string u = t.user;
            for (const auto& [name, value] : t.obsels[0].attrs)
                u += " " + name + "=" + value;
            who.push_back(u);
            for (const auto& obsel : t.obsels)
                if (obsel.kind == ObselKind::robot) {
                    REQUIRE(obsel.probability);
                    probabilities.push_back(*obsel.probability);
                    actions.push_back(obsel.action);
                }
        });
        return std::tuple(r, who, probabilities, actions);
    };
    const auto [greedy, greedy_who, greedy_p, greedy_actions] =
        run("greedy", learn::Method::generalised);
    for (const double p : greedy_p)
        CHECK(p == 1.0 / std::round(1 / p)); // 1/k among k ties
    const auto [epsilon, epsilon_who, epsilon_p, epsilon_actions] =
        run("epsilon:0.5", learn::Method::generalised);
    // The same users and contexts, other decisions.
    CHECK(epsilon_who == greedy_who);
    CHECK(epsilon_actions != greedy_actions);
    std::size_t below_half = 0, certain = 0;
    for (const double p : epsilon_p) {
        CHECK(p > 0);
        CHECK(p <= 1);
        below_half += p < 0.5;
        certain += p == 1; // the last untried action of a phase
    }
    CHECK(below_half > 0);                 // some uniform choices of a non-greedy action
    CHECK(certain < epsilon_p.size() / 2); // 18% for this seed
    // Exploring costs negative answers in the first block.
    CHECK(epsilon.blocks.front().negative_actions > greedy.blocks.front().negative_actions);
    // Thompson, with the robust learner's own posterior and with one fed alongside another
    // method: reproducible from the seed, the same users.
    const auto [t1, t1_who, t1_p, t1_actions] = run("thompson", learn::Method::robust);
    const auto [t2, t2_who, t2_p, t2_actions] = run("thompson", learn::Method::robust);
    CHECK(t1_who == greedy_who);
    CHECK(t1_actions == t2_actions);
    CHECK(t1_p == t2_p);
    for (const double p : t1_p) {
        CHECK(p > 0);
        CHECK(p <= 1);
    }
    const auto [g, g_who, g_p, g_actions] = run("thompson", learn::Method::generalised);
    CHECK(g_who == greedy_who);
    CHECK(g_actions != greedy_actions);
}

TEST_CASE("a planned phase's open actions: valid, not refused, in order, with their values") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    RuleBase rules;
    rules.activity = 0;
    const Situation s(schema.size(), 0);
    const auto plan = plan_phase(schema, rules, s, 0, Combine::most_specific, 0.9);
    const auto& phase = schema.activity().phases[0];
    REQUIRE(phase.actions.size() >= 2);
    std::vector<bool> refused(schema.activity().actions.size(), false);
    refused[phase.actions[0]] = true;
    std::vector<learn::ChancePosterior> posteriors(refused.size());
    posteriors[phase.actions[1]] = {{1, 7, 2}};
    const auto open = open_actions(plan, refused, &posteriors);
    REQUIRE(open.size() == phase.actions.size() - 1);
    CHECK(open[0].action == phase.actions[1]);
    CHECK(open[0].q == plan.q[1]);
    CHECK(open[0].reward == plan.actions[1].reward);
    CHECK(open[0].posterior == learn::ChancePosterior{{1, 7, 2}});
    CHECK(open_actions(plan, {}).size() == phase.actions.size());
}

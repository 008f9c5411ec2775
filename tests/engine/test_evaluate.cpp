// Off-policy evaluation (engine/evaluate.hpp): IPS and DR are exact on a log in the logging
// policy's exact proportions, IPS of the logging policy itself is the logged yes rate, traces
// without probabilities count for the direct method only, the bootstrap interval holds the
// estimate and narrows with data, and a rule base against itself differs by exactly 0.
#include "engine/evaluate.hpp"
#include "engine/simulator.hpp"
#include "grammar/reader.hpp"
#include "tests/support/read_models.hpp"
#include "tests/support/video_world.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <fstream>

using namespace rapport;
using namespace rapport::engine;

namespace {

Domain domain_of(const std::string& text) {
    return testing::read_domain(text);
}

RuleBase rules_of(const std::string& text, const Domain& domain) {
    Diagnostics d;
    auto rules = grammar::read_rules({"test.rules", text}, domain, d);
    REQUIRE_FALSE(d.has_errors());
    return *rules;
}

const char* small_domain = R"(
profile { age: child | adult }
feedback { yes = +1  no = -1 }
activity a {
    context { time: day | night }
    phase p: x | y
}
)";

Trace one_proposal(const std::string& id, const std::string& age, const std::string& time,
                   const std::string& action, std::optional<double> probability, bool yes) {
    Trace t;
    t.id = id;
    t.user = age;
    t.activity = "a";
    t.profile = {{"age", age}};
    Obsel env;
    env.kind = ObselKind::env;
    env.attrs = {{"time", time}};
    Obsel robot;
    robot.kind = ObselKind::robot;
    robot.action = action;
    robot.probability = probability;
    Obsel user;
    user.kind = ObselKind::user;
    user.feedback = yes ? "yes" : "no";
    t.obsels = {env, robot, user};
    return t;
}

struct Video : testing::VideoWorld {
    // The traces of a simulated run.
    std::vector<Trace> log(std::size_t traces, std::uint64_t seed, const std::string& explore,
                           const RuleBase* follow = nullptr) const {
        const Schema schema(domain, users.activity);
        SimulationOptions o;
        o.traces = traces;
        o.block = traces;
        o.seed = seed;
        o.explore = parse_exploration(explore);
        o.follow = follow;
        std::vector<Trace> out;
        simulate(schema, users, learn::Method::generalised, o,
                 [&](const Trace& t) { out.push_back(t); });
        return out;
    }
};

const char* partial_rules = R"(rules for video_projection
reward move_living_room when age = child => 1
reward propose_episode when daytime != evening => 1
reward set_volume_low when noise = low => 1
)";

} // namespace

TEST_CASE("IPS and DR are exact on a log in the logging policy's exact proportions") {
    // mu(x) = 1/4, mu(y) = 3/4 in every situation: per situation one trace of x and three of y
    // is the expectation over the logging policy, so an unbiased estimator gives the truth.
    const Domain domain = domain_of(small_domain);
    const Schema schema(domain, 0);
    // Users like x when a child, y at night. The target rewards x for a child and ties x and y
    // otherwise: child 1 and 1, adult by day 0, adult at night 1/2: a yes rate of 2.5 / 4, and
    // a mean feedback of (1 + 1 - 1 + 0) / 4.
    const RuleBase target = rules_of("rules for a\nreward x when age = child => 1\n", domain);
    std::vector<Trace> traces;
    int n = 0;
    for (const std::string age : {"child", "adult"})
        for (const std::string time : {"day", "night"}) {
            const bool x_liked = age == "child", y_liked = time == "night";
            traces.push_back(
                one_proposal("t" + std::to_string(n++), age, time, "x", 0.25, x_liked));
            for (int k = 0; k < 3; ++k)
                traces.push_back(
                    one_proposal("t" + std::to_string(n++), age, time, "y", 0.75, y_liked));
        }
    const auto log = read_first_proposals(traces, schema);
    REQUIRE(log.proposals.size() == 16);
    CHECK(log.without_probability == 0);
    // DR is exact for any fixed model: without cross-fitting, where one model serves all.
    EvaluationOptions one_model;
    one_model.folds = 1;
    const auto e = evaluate(schema, log, target, nullptr, one_model);
    CHECK(e.target.ips.yes_rate == doctest::Approx(0.625).epsilon(1e-12));
    CHECK(e.target.ips.mean_feedback == doctest::Approx(0.25).epsilon(1e-12));
    CHECK(e.target.dr.yes_rate == doctest::Approx(0.625).epsilon(1e-12));
    CHECK(e.target.dr.mean_feedback == doctest::Approx(0.25).epsilon(1e-12));
    // The logged yes rate is another figure: 2 yes (child x) + 6 (night y) of 16.
    CHECK(e.target.ips.yes_rate != doctest::Approx(8.0 / 16));
    // IPS needs no model: cross-fitted or not, the same.
    CHECK(evaluate(schema, log, target, nullptr, {}).target.ips.yes_rate == e.target.ips.yes_rate);
}

TEST_CASE("a first proposal left unanswered gives no sample, later ones of its phase neither") {
    const Domain domain = domain_of(small_domain);
    const Schema schema(domain, 0);
    Trace t = one_proposal("t", "child", "day", "x", 0.5, true);
    t.obsels.pop_back(); // x unanswered, then y answered: not a first proposal
    Obsel robot;
    robot.kind = ObselKind::robot;
    robot.action = "y";
    robot.probability = 1;
    Obsel user;
    user.kind = ObselKind::user;
    user.feedback = "yes";
    t.obsels.push_back(robot);
    t.obsels.push_back(user);
    const auto log = read_first_proposals({t}, schema);
    CHECK(log.traces == 1);
    CHECK(log.unanswered == 1);
    CHECK(log.proposals.empty());
    CHECK(log.rewards.size() == 1); // y's answer still teaches the model
}

TEST_CASE("IPS of the logging policy itself is the logged first proposals' yes rate") {
    const Video v;
    const Schema schema(v.domain, v.users.activity);
    const RuleBase logging = rules_of(partial_rules, v.domain);
    const auto traces = v.log(300, 3, "greedy", &logging);
    // The logged rate, read from the traces directly: the answer after each phase's first
    // proposal (the simulator answers every action at once).
    const Activity& activity = schema.activity();
    std::size_t first = 0, yes = 0;
    for (const auto& t : traces) {
        std::optional<std::size_t> phase;
        for (std::size_t i = 0; i + 1 < t.obsels.size(); ++i) {
            if (t.obsels[i].kind != ObselKind::robot) continue;
            const std::size_t a = *activity.action_index(t.obsels[i].action);
            std::size_t p = 0;
            while (std::find(activity.phases[p].actions.begin(), activity.phases[p].actions.end(),
                             a) == activity.phases[p].actions.end())
                ++p;
            if (phase && *phase == p) continue;
            phase = p;
            ++first;
            yes += t.obsels[i + 1].feedback == "yes";
        }
    }
    REQUIRE(first == 300 * activity.phases.size());
    const auto log = read_first_proposals(traces, schema);
    CHECK(log.proposals.size() == first);
    const auto e = evaluate(schema, log, logging, nullptr, {});
    const double logged = static_cast<double>(yes) / static_cast<double>(first);
    CHECK(e.target.ips.yes_rate == doctest::Approx(logged).epsilon(1e-12));
    CHECK(e.target.ips.mean_feedback == doctest::Approx(2 * logged - 1).epsilon(1e-12));
    // And the simulator's own figure of the same run.
    const SimulationOptions o = [&] {
        SimulationOptions s;
        s.traces = s.block = 300;
        s.seed = 3;
        s.follow = &logging;
        return s;
    }();
    const auto run = simulate(schema, v.users, learn::Method::generalised, o);
    CHECK(run.blocks.front().phases == first);
    CHECK(run.blocks.front().first_accepted == yes);
}

TEST_CASE("traces without logged probabilities count for the direct method only") {
    const Video v;
    const Schema schema(v.domain, v.users.activity);
    const RuleBase target = rules_of(partial_rules, v.domain);
    const auto traces = v.log(200, 5, "epsilon:0.2");
    std::vector<Trace> stripped = traces, logged_only;
    std::size_t without = 0;
    for (std::size_t i = 0; i < stripped.size(); ++i) {
        if (i % 2 == 0) {
            for (auto& o : stripped[i].obsels)
                o.probability.reset();
            ++without;
        } else {
            logged_only.push_back(traces[i]);
        }
    }
    const auto full = read_first_proposals(traces, schema);
    const auto part = read_first_proposals(stripped, schema);
    const auto only = read_first_proposals(logged_only, schema);
    CHECK(part.traces_without_probability == without);
    CHECK(part.without_probability == part.proposals.size() - only.proposals.size());
    const auto e_full = evaluate(schema, full, target, nullptr, {});
    const auto e_part = evaluate(schema, part, target, nullptr, {});
    const auto e_only = evaluate(schema, only, target, nullptr, {});
    // The direct method uses every sample, and the model learns from every answer.
    CHECK(e_part.target.direct.samples == full.proposals.size());
    CHECK(e_part.target.direct.yes_rate == e_full.target.direct.yes_rate);
    // IPS and DR only the samples with a probability: IPS (which needs no model) is then that
    // of the traces with probabilities alone.
    CHECK(e_part.target.ips.samples == only.proposals.size());
    CHECK(e_part.target.dr.samples == only.proposals.size());
    CHECK(e_part.target.ips.yes_rate == doctest::Approx(e_only.target.ips.yes_rate));
    CHECK(e_part.target.ips.yes_rate != doctest::Approx(e_full.target.ips.yes_rate));
    CHECK(e_part.target.dr.yes_rate != doctest::Approx(e_full.target.dr.yes_rate));
    // With no probability at all, IPS and DR have no sample.
    for (auto& t : stripped)
        for (auto& o : t.obsels)
            o.probability.reset();
    const auto none = read_first_proposals(stripped, schema);
    const auto e_none = evaluate(schema, none, target, nullptr, {});
    CHECK(e_none.target.ips.samples == 0);
    CHECK(e_none.target.dr.samples == 0);
    CHECK(e_none.target.direct.samples == full.proposals.size());
}

TEST_CASE("the bootstrap interval holds the point estimate and narrows with more traces") {
    const Video v;
    const Schema schema(v.domain, v.users.activity);
    const RuleBase target = rules_of(partial_rules, v.domain);
    double width_small[3], width_large[3];
    for (const std::size_t n : {150, 1200}) {
        const auto log = read_first_proposals(v.log(n, 7, "epsilon:0.2"), schema);
        const auto e = evaluate(schema, log, target, nullptr, {});
        const Estimate* each[3] = {&e.target.direct, &e.target.ips, &e.target.dr};
        for (int k = 0; k < 3; ++k) {
            CAPTURE(k);
            CHECK(each[k]->low < each[k]->yes_rate);
            CHECK(each[k]->yes_rate < each[k]->high);
            CHECK(each[k]->mean_low < each[k]->mean_feedback);
            CHECK(each[k]->mean_feedback < each[k]->mean_high);
            (n == 150 ? width_small : width_large)[k] = each[k]->high - each[k]->low;
        }
    }
    // Eight times the traces: about a third of the width.
    for (int k = 0; k < 3; ++k) {
        CAPTURE(k);
        CHECK(width_large[k] < 0.6 * width_small[k]);
    }
}

TEST_CASE("a rule base against itself: a difference of exactly 0, interval and all") {
    const Video v;
    const Schema schema(v.domain, v.users.activity);
    const RuleBase target = rules_of(partial_rules, v.domain);
    const RuleBase same = rules_of(partial_rules, v.domain);
    const RuleBase empty = rules_of("rules for video_projection\n", v.domain);
    const auto log = read_first_proposals(v.log(200, 9, "epsilon:0.2"), schema);
    const auto e = evaluate(schema, log, target, &same, {});
    REQUIRE(e.difference);
    for (const Estimate* d : {&e.difference->direct, &e.difference->ips, &e.difference->dr}) {
        CHECK(d->yes_rate == 0);
        CHECK(d->low == 0);
        CHECK(d->high == 0);
        CHECK(d->mean_feedback == 0);
        CHECK(d->mean_low == 0);
        CHECK(d->mean_high == 0);
    }
    // Against another rule base the difference is the two estimates' and has an interval.
    const auto other = evaluate(schema, log, target, &empty, {});
    CHECK(other.difference->dr.yes_rate ==
          doctest::Approx(other.target.dr.yes_rate - other.baseline->dr.yes_rate));
    CHECK(other.difference->dr.low < other.difference->dr.high);
    CHECK(other.difference->dr.yes_rate > 0); // the partial rules are better than chance
}

TEST_CASE("DR's interval is the delete-a-block jackknife's, its models refitted per block") {
    // The half-width is Student's t (blocks - 1 degrees of freedom) times the jackknife's standard
    // error over the estimates of the log without each block of contiguous traces, cross-fitted
    // models refitted on what is left: so it holds the models' own variance, which a bootstrap
    // with the models kept fixed left out.
    const Video v;
    const Schema schema(v.domain, v.users.activity);
    const RuleBase empty = rules_of("rules for video_projection\n", v.domain);
    const auto log = read_first_proposals(v.log(120, 11, "epsilon:0.2"), schema);
    EvaluationOptions o;
    o.jackknife = 4;
    const auto e = evaluate(schema, log, empty, nullptr, o);
    std::vector<double> left_out;
    for (std::size_t g = 0; g < o.jackknife; ++g) {
        // Trace indices kept, so that the folds (trace % 5) stay those of the whole log.
        EvaluationLog part = log;
        const auto block = [&](std::size_t trace) { return trace * o.jackknife / 120; };
        part.proposals.clear();
        for (const auto& fp : log.proposals)
            if (block(fp.trace) != g) part.proposals.push_back(fp);
        part.rewards.clear();
        part.reward_traces.clear();
        for (std::size_t i = 0; i < log.rewards.size(); ++i)
            if (block(log.reward_traces[i]) != g) {
                part.rewards.push_back(log.rewards[i]);
                part.reward_traces.push_back(log.reward_traces[i]);
            }
        left_out.push_back(evaluate(schema, part, empty, nullptr, o).target.dr.yes_rate);
    }
    double mean = 0, ss = 0;
    for (const double x : left_out)
        mean += x / 4;
    for (const double x : left_out)
        ss += (x - mean) * (x - mean);
    const double t3 = 3.182446305284263; // Student's t, 3 degrees of freedom, 97.5%
    const double half = t3 * std::sqrt(3.0 / 4.0 * ss);
    REQUIRE(half > 0);
    CHECK(e.target.dr.high - e.target.dr.yes_rate == doctest::Approx(half).epsilon(1e-9));
    CHECK(e.target.dr.yes_rate - e.target.dr.low == doctest::Approx(half).epsilon(1e-9));
    // IPS keeps its bootstrap percentile interval: not symmetric about the estimate.
    CHECK(e.target.ips.high - e.target.ips.yes_rate !=
          doctest::Approx(e.target.ips.yes_rate - e.target.ips.low).epsilon(1e-9));
    o.jackknife = 1;
    CHECK_THROWS_AS(evaluate(schema, log, empty, nullptr, o), std::invalid_argument);
}

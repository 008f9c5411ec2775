// Issue 21's simulator: profile values hidden from the robot (--hide-profile) and inferred from
// the answers, users with likes of their own (gen world --exceptions), and the oracle told
// those exceptions.
#include "engine/simulator.hpp"
#include "engine/state_space.hpp"
#include "grammar/printer.hpp"
#include "grammar/reader.hpp"
#include "rules/generate.hpp"
#include "tests/support/read_models.hpp"
#include "tests/support/video_world.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <map>
#include <set>
#include <tuple>

using namespace rapport;
using namespace rapport::engine;

namespace {

using testing::VideoWorld;

std::vector<std::string> traces_of(const Schema& schema, const RuleBase& users,
                                   learn::Method method, const SimulationOptions& o) {
    std::vector<std::string> out;
    simulate(schema, users, method, o, [&](const Trace& t) {
        std::string s = t.id + " " + t.user;
        for (const auto& [k, v] : t.profile)
            s += " " + k + "=" + v;
        for (const auto& obsel : t.obsels)
            s += " " + obsel.action + obsel.feedback;
        out.push_back(std::move(s));
    });
    return out;
}

} // namespace

TEST_CASE("hide-profile 0 is the run without it; a seed gives the same hidden run") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    SimulationOptions o;
    o.traces = 150;
    o.population = 8;
    const auto plain = traces_of(schema, w.users, learn::Method::generalised, o);
    o.hide_profile = 0;
    o.record_inferred = true;
    CHECK(traces_of(schema, w.users, learn::Method::generalised, o) == plain);
    o.hide_profile = 0.5;
    const auto hidden = traces_of(schema, w.users, learn::Method::generalised, o);
    CHECK(hidden != plain);
    CHECK(traces_of(schema, w.users, learn::Method::generalised, o) == hidden);
    // Hidden values are left out of the robot's traces, once per user: a user's traces all give
    // the same attributes.
    std::map<std::string, std::size_t> given;
    std::size_t shorter = 0;
    simulate(schema, w.users, learn::Method::generalised, o, [&](const Trace& t) {
        const auto [it, fresh] = given.try_emplace(t.user, t.profile.size());
        CHECK(it->second == t.profile.size());
        shorter += t.profile.size() < schema.profile_size();
    });
    CHECK(shorter > 0);
    // Without a population, per trace; a trace that hides a value is a user of its own.
    o.population = 0;
    std::size_t partial = 0, whole = 0;
    simulate(schema, w.users, learn::Method::direct, o, [&](const Trace& t) {
        if (t.profile.size() < schema.profile_size()) {
            ++partial;
            CHECK(t.user == "sim-" + t.id);
        } else {
            ++whole;
            CHECK(t.user.starts_with("sim-"));
        }
    });
    CHECK(partial > 20);
    CHECK(whole > 20);
}

TEST_CASE("hidden profile values are inferred from the user's answers") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    SimulationOptions o;
    o.traces = 600;
    o.population = 30;
    // About half the users have a value hidden; the others' answers teach the group rules
    // (with every value hidden nothing is ever learned: no reward's situation is whole).
    o.hide_profile = 0.3;
    o.record_inferred = true;
    const auto r = simulate(schema, w.users, learn::Method::oracle, o);
    // After each user's 10th trace, the likeliest value of each attribute is the true one for
    // most users (uniform beliefs would pick the first value: right for 1 in 2 or 3).
    std::map<std::string, bool> right;
    std::size_t entries = 0;
    for (const auto& i : r.inferred) {
        ++entries;
        CHECK(i.probability > 0);
        CHECK(i.probability <= 1 + 1e-12);
        if (i.user_trace != 10) continue;
        auto [it, fresh] = right.try_emplace(i.user, true);
        it->second = it->second && i.likeliest == i.truth;
    }
    CHECK(entries > o.traces / 4);
    REQUIRE(right.size() >= 10);
    const auto n =
        std::count_if(right.begin(), right.end(), [](const auto& p) { return p.second; });
    CHECK(static_cast<double>(n) >= 0.9 * static_cast<double>(right.size()));
    // And the robot decides by them: once they are inferred, no negative action at all.
    CHECK(r.blocks.back().negative_actions == 0);
}

TEST_CASE("learn_true_profile: the learners are told the hidden values, the robot is not") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    SimulationOptions o;
    o.traces = 300;
    o.population = 20;
    // Without hidden values there is nothing to tell: the run without it.
    const auto plain = traces_of(schema, w.users, learn::Method::oracle, o);
    o.learn_true_profile = true;
    CHECK(traces_of(schema, w.users, learn::Method::oracle, o) == plain);
    // With every value hidden, no reward's situation is ever whole: no reward is learned (the
    // oracle's `important` lines are what it is told), unless the learner is told the values.
    o.hide_profile = 1;
    o.learn_true_profile = false;
    const auto blind = simulate(schema, w.users, learn::Method::oracle, o);
    o.learn_true_profile = true;
    const auto told = simulate(schema, w.users, learn::Method::oracle, o);
    const auto rewards = [](const SimulationResult& r) {
        return std::count_if(r.learned.statements.begin(), r.learned.statements.end(),
                             [](const Statement& s) { return s.kind == StatementKind::reward; });
    };
    CHECK(rewards(blind) == 0);
    CHECK(rewards(told) > 0);
    // The robot's traces still leave every value out.
    std::size_t given = 0;
    simulate(schema, w.users, learn::Method::oracle, o,
             [&](const Trace& t) { given += t.profile.size(); });
    CHECK(given == 0);
    // Told, the robot's rules and beliefs get to where it decides well.
    const auto negatives = [](const SimulationResult& r, std::size_t b) {
        return r.blocks.at(b).negative_actions;
    };
    CHECK(negatives(told, told.blocks.size() - 1) < negatives(told, 0));
    CHECK(negatives(told, told.blocks.size() - 1) < negatives(blind, blind.blocks.size() - 1));
}

TEST_CASE("learn_true_profile reaches the learner only: decisions and beliefs as without it") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    SimulationOptions o;
    o.traces = 300;
    o.population = 20;
    o.hide_profile = 0.5;
    o.record_inferred = true;
    const auto inferred = [&](learn::Method m) {
        std::vector<std::tuple<std::string, std::size_t, std::uint8_t, double>> out;
        for (const auto& i : simulate(schema, w.users, m, o).inferred)
            out.emplace_back(i.user, i.user_trace, i.likeliest, i.probability);
        return out;
    };
    // The omniscient robot learns nothing: told or not, the same run, beliefs included.
    const auto blind = traces_of(schema, w.users, learn::Method::omniscient, o);
    const auto blind_inferred = inferred(learn::Method::omniscient);
    o.learn_true_profile = true;
    CHECK(traces_of(schema, w.users, learn::Method::omniscient, o) == blind);
    CHECK(inferred(learn::Method::omniscient) == blind_inferred);
    // A learner that never re-plans decides and infers by its first rules: the same run too.
    o.replan_every = o.traces + 1;
    for (const auto m : {learn::Method::generalised, learn::Method::robust}) {
        o.learn_true_profile = false;
        const auto plain = traces_of(schema, w.users, m, o);
        o.learn_true_profile = true;
        CHECK(traces_of(schema, w.users, m, o) == plain);
    }
}

TEST_CASE("gen world --exceptions: K users of N with one or two likes of their own") {
    WorldOptions o;
    o.seed = 4;
    const World plain = generate_world(o);
    o.population = 20;
    // --population alone changes nothing.
    CHECK(grammar::print_rules(generate_world(o).users, plain.domain) ==
          grammar::print_rules(plain.users, plain.domain));
    o.exceptions = 6;
    const World w = generate_world(o);
    const Schema schema(w.domain, 0);
    const SimulatedUsers group(schema, plain.users), users(schema, w.users);
    std::map<std::string, std::set<std::size_t>> phases;
    std::vector<Statement> group_likes;
    for (const auto& s : w.users.statements) {
        if (s.user.empty()) {
            group_likes.push_back(s);
            continue;
        }
        CHECK(s.kind == StatementKind::like);
        CHECK(s.condition == Condition::any(schema));
        CHECK(in_population(s.user, 20));
        CHECK(phases[s.user].insert(schema.activity().actions[s.action].phase).second);
    }
    // The group's likes are the world's without exceptions.
    CHECK(group_likes == plain.users.statements);
    CHECK(phases.size() == 6);
    for (const auto& [user, own] : phases) {
        CHECK(own.size() >= 1);
        CHECK(own.size() <= 2);
        // In some situation the user's answer differs from the group's: a real exception.
        std::size_t differs = 0;
        const StateSpace space(schema);
        for (std::uint64_t k = 0; k < space.situations(); ++k)
            for (std::size_t a = 0; a < schema.activity().actions.size(); ++a)
                differs += users.likes(a, space.situation(k), user) !=
                           group.likes(a, space.situation(k), user);
        CHECK(differs > 0);
    }
    CHECK(grammar::print_rules(generate_world(o).users, w.domain) ==
          grammar::print_rules(w.users, w.domain));
    o.exceptions = 21;
    CHECK_THROWS_AS(generate_world(o), std::invalid_argument);
    o.population = 0;
    o.exceptions = 1;
    CHECK_THROWS_AS(generate_world(o), std::invalid_argument);
}

TEST_CASE("the oracle told the exceptions beats the plain oracle for an exceptional user") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    Diagnostics d;
    const auto users = grammar::read_rules({"own.rules", grammar::print_rules(w.users, w.domain) +
                                                             "like propose_historic for user u2\n"
                                                             "like set_light_high for user u2\n"},
                                           w.domain, d);
    REQUIRE(users);
    SimulationOptions o;
    o.traces = 600;
    o.population = 6;
    // Negative actions of u2 and of the others, over each one's traces after their 20th.
    const auto negatives = [&](learn::Method method) {
        std::map<std::string, std::size_t> seen;
        std::pair<std::size_t, std::size_t> out{0, 0};
        const auto r = simulate(schema, *users, method, o, [&](const Trace& t) {
            if (++seen[t.user] <= 20) return;
            std::size_t no = 0;
            for (const auto& obsel : t.obsels)
                no += obsel.feedback == "no";
            (t.user == "u2" ? out.first : out.second) += no;
        });
        // Its rules about u2 are the user's own.
        const bool about_u2 = std::any_of(r.learned.statements.begin(), r.learned.statements.end(),
                                          [](const Statement& s) { return s.user == "u2"; });
        CHECK(about_u2 == (method == learn::Method::oracle_exceptions));
        return out;
    };
    const auto plain = negatives(learn::Method::oracle);
    const auto told = negatives(learn::Method::oracle_exceptions);
    // The plain oracle averages u2 into the group's cells and keeps proposing the group's
    // genre and light to u2; the one told learns u2's own.
    CHECK(told.first < plain.first);
    CHECK(told.first <= 2);
    // The others lose nothing by it (u2's answers no longer muddle the group's cells).
    CHECK(told.second <= plain.second);
}

namespace {

// Two genders, two noise levels, one phase of two films: small enough to follow each answer.
Domain tv_domain() {
    return testing::read_domain(R"(profile { gender: male | female }
feedback { yes = +1  no = -1 }
activity watch {
    context { noise: quiet | loud }
    phase film: sports | drama
}
)");
}

// The robot's side of one trace: begin with the context, each obsel observed, then end.
void interact(SimulatedRobot& robot, const Schema& schema, const std::string& user,
              const std::string& gender, const std::string& noise,
              const std::vector<std::pair<std::string, std::string>>& answers) {
    static int id = 0;
    Trace trace;
    trace.id = "t" + std::to_string(++id);
    trace.user = user;
    trace.activity = schema.activity().name;
    if (!gender.empty()) trace.profile.emplace_back("gender", gender);
    Obsel env;
    env.kind = ObselKind::env;
    env.attrs.emplace_back("noise", noise);
    env.at = "2024-01-01T00:00:00Z";
    trace.obsels.push_back(env);
    robot.begin(trace);
    for (const auto& [action, feedback] : answers) {
        Obsel act;
        act.kind = ObselKind::robot;
        act.action = action;
        act.at = env.at;
        Obsel reply;
        reply.kind = ObselKind::user;
        reply.feedback = feedback;
        reply.at = env.at;
        for (auto* o : {&act, &reply}) {
            robot.observe(*o);
            trace.obsels.push_back(*o);
        }
    }
    robot.end(trace);
}

} // namespace

TEST_CASE("a hidden user's rewards wait until their values are inferred, then are learned from") {
    const Domain domain = tv_domain();
    const Schema schema(domain, 0);
    SimulationOptions o;
    o.population = 3;
    o.hide_profile =
        0.5; // above 0, the robot keeps its users' answers; the traces say what is hidden
    auto robot = in_process_robot(schema, RuleBase{}, learn::Method::direct, o);
    // The group: a man likes sports in the quiet, a woman does not.
    interact(*robot, schema, "k1", "male", "quiet", {{"sports", "yes"}});
    interact(*robot, schema, "k2", "female", "quiet", {{"sports", "no"}, {"drama", "yes"}});
    const auto loud_male = [&] {
        for (const auto& s : robot->learned().statements)
            if (s.kind == StatementKind::reward && s.value > 0 &&
                s.condition.mask(0) == ValueMask{1} && s.condition.mask(1) == ValueMask{2})
                return true;
        return false;
    };
    // h, a man whose gender is hidden: in the loud, where no rule tells the genders apart,
    // then twice in the quiet. After the first quiet yes he is a man with 0.9, after the
    // second with 0.988: only then are his three answers learned from, the loud one too.
    interact(*robot, schema, "h", "", "loud", {{"sports", "yes"}});
    interact(*robot, schema, "h", "", "quiet", {{"sports", "yes"}});
    CHECK_FALSE(loud_male());
    const auto belief = robot->beliefs("h", {0});
    REQUIRE(belief.size() == 1);
    CHECK(belief[0].probability[0] == doctest::Approx(0.9));
    interact(*robot, schema, "h", "", "quiet", {{"sports", "yes"}});
    CHECK(loud_male());
}

TEST_CASE("learn_true_profile: a trace with hidden values that ends untold is refused") {
    const Domain domain = tv_domain();
    const Schema schema(domain, 0);
    SimulationOptions o;
    o.population = 3;
    o.hide_profile = 0.5;
    o.learn_true_profile = true;
    auto robot = in_process_robot(schema, RuleBase{}, learn::Method::direct, o);
    // A whole profile needs no telling.
    CHECK_NOTHROW(interact(*robot, schema, "k1", "male", "quiet", {{"sports", "yes"}}));
    // A hidden one does, before each trace's end: told once, then not.
    robot->told_profile({1, 0});
    CHECK_NOTHROW(interact(*robot, schema, "h", "", "quiet", {{"sports", "no"}}));
    CHECK_THROWS_WITH_AS(interact(*robot, schema, "h", "", "quiet", {{"sports", "no"}}),
                         doctest::Contains("told_profile"), std::logic_error);
}

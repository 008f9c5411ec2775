// The experiment of paper §VII: the protocol of docs/architecture.md#the-simulator and the paper's
// headline shape.
#include "engine/dynamics.hpp"
#include "engine/mdp.hpp"
#include "engine/planner.hpp"
#include "engine/simulator.hpp"
#include "engine/solver.hpp"
#include "engine/state_space.hpp"
#include "grammar/printer.hpp"
#include "grammar/reader.hpp"
#include "rules/generate.hpp"
#include "tests/support/video_world.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <set>

using namespace rapport;
using namespace rapport::engine;

namespace {

using testing::VideoWorld;

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.size() % 2 ? v[v.size() / 2] : (v[v.size() / 2 - 1] + v[v.size() / 2]) / 2;
}

} // namespace

TEST_CASE("a user's own likes of a phase replace the group's of that phase for that user") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    Diagnostics d;
    const auto own = grammar::read_rules(
        {"own.rules", grammar::print_rules(w.users, w.domain) +
                          "like propose_comedy for user u7\n"
                          "like set_volume_low for user u7 when noise = high\n"},
        w.domain, d);
    REQUIRE(own);
    const SimulatedUsers group(schema, w.users), users(schema, *own);
    const Activity& activity = schema.activity();
    const auto genre = *activity.phase_index("genre");
    const auto volume = *activity.phase_index("volume");
    const auto comedy = *activity.action_index("propose_comedy");
    const auto low = *activity.action_index("set_volume_low");
    const StateSpace space(schema);
    std::size_t differs = 0;
    for (std::uint64_t sit = 0; sit < space.situations(); ++sit) {
        const Situation s = space.situation(sit);
        const bool high = schema.attribute(2).values[s[2]] == "high";
        for (std::size_t a = 0; a < activity.actions.size(); ++a) {
            const std::size_t p = activity.actions[a].phase;
            // Every other user, and u7 in the phases u7 has no likes in, answer as the group.
            CHECK(users.likes(a, s) == group.likes(a, s));
            CHECK(users.likes(a, s, "u8") == group.likes(a, s));
            const bool u7 = p == genre    ? a == comedy
                            : p == volume ? a == low && high
                                          : group.likes(a, s);
            CHECK(users.likes(a, s, "u7") == u7);
            differs += u7 != group.likes(a, s);
        }
    }
    CHECK(differs > 0);
}

TEST_CASE("a population: N persistent users u1..uN, each with one profile") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    SimulationOptions o;
    o.traces = 300;
    o.population = 5;
    std::map<std::string, std::vector<std::pair<std::string, std::string>>> profiles;
    std::set<std::string> contexts;
    simulate(schema, w.users, learn::Method::generalised, o, [&](const Trace& t) {
        const auto [it, fresh] = profiles.try_emplace(t.user, t.profile);
        CHECK(it->second == t.profile); // a user keeps their profile
        std::string c;
        for (const auto& [k, v] : t.obsels[0].attrs)
            c += k + "=" + v + ";";
        contexts.insert(c);
    });
    CHECK(profiles.size() == 5);
    for (const auto& [user, profile] : profiles)
        CHECK((user == "u1" || user == "u2" || user == "u3" || user == "u4" || user == "u5"));
    CHECK(contexts.size() > 20); // contexts still vary from trace to trace
    // The same seed draws the same population; another seed another one.
    std::map<std::string, std::vector<std::pair<std::string, std::string>>> again, other;
    o.traces = 100;
    simulate(schema, w.users, learn::Method::direct, o,
             [&](const Trace& t) { again.try_emplace(t.user, t.profile); });
    for (const auto& [user, profile] : again)
        CHECK(profiles.at(user) == profile);
    o.seed = 2;
    simulate(schema, w.users, learn::Method::direct, o,
             [&](const Trace& t) { other.try_emplace(t.user, t.profile); });
    CHECK(other != again);
}

TEST_CASE("simulated users answer exactly as their like rules say") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    const SimulatedUsers users(schema, w.users);
    SimulationOptions o;
    o.traces = 200;
    std::size_t yes = 0, no = 0;
    simulate(schema, w.users, learn::Method::generalised, o, [&](const Trace& t) {
        Situation s(schema.size());
        for (const auto& [k, v] : t.profile)
            s[*schema.find(k)] =
                static_cast<std::uint8_t>(*schema.attribute(*schema.find(k)).value_index(v));
        for (const auto& [k, v] : t.obsels[0].attrs)
            s[*schema.find(k)] =
                static_cast<std::uint8_t>(*schema.attribute(*schema.find(k)).value_index(v));
        for (std::size_t k = 1; k + 1 < t.obsels.size(); k += 2) {
            const std::size_t a = *schema.activity().action_index(t.obsels[k].action);
            // Independently of SimulatedUsers: any like statement of the action that matches.
            bool liked = false;
            for (const auto& st : w.users.statements)
                liked = liked || (st.action == a && st.condition.matches(s));
            CHECK((t.obsels[k + 1].feedback == "yes") == liked);
            CHECK(users.likes(a, s) == liked);
            (liked ? yes : no)++;
        }
    });
    CHECK(yes > 100);
    CHECK(no > 10);
}

TEST_CASE("every algorithm sees the same users and contexts; a seed gives the same run") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    SimulationOptions o;
    o.traces = 300;
    o.seed = 7;
    std::vector<std::vector<std::string>> seen(3);
    int k = 0;
    for (const learn::Method a :
         {learn::Method::direct, learn::Method::generalised, learn::Method::oracle}) {
        simulate(schema, w.users, a, o, [&](const Trace& t) {
            std::string who = t.user;
            for (const auto& [name, value] : t.obsels[0].attrs)
                who += " " + name + "=" + value;
            seen[k].push_back(who);
        });
        ++k;
    }
    CHECK(seen[0] == seen[1]);
    CHECK(seen[1] == seen[2]);
    CHECK(std::set<std::string>(seen[0].begin(), seen[0].end()).size() >
          100); // really drawn at random
    const auto a = simulate(schema, w.users, learn::Method::generalised, o);
    const auto b = simulate(schema, w.users, learn::Method::generalised, o);
    REQUIRE(a.blocks.size() == b.blocks.size());
    for (std::size_t i = 0; i < a.blocks.size(); ++i)
        CHECK(a.blocks[i].negative_actions == b.blocks[i].negative_actions);
    o.seed = 8;
    const auto c = simulate(schema, w.users, learn::Method::generalised, o);
    std::size_t differ = 0;
    for (std::size_t i = 0; i < a.blocks.size(); ++i)
        differ += a.blocks[i].negative_actions != c.blocks[i].negative_actions;
    CHECK(differ > 0);
}

TEST_CASE("the oracle reaches a block with no negative action") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    SimulationOptions o;
    o.traces = 500;
    const auto r = simulate(schema, w.users, learn::Method::oracle, o);
    CHECK(std::any_of(r.blocks.begin(), r.blocks.end(),
                      [](const BlockFigures& b) { return b.negative_actions == 0; }));
    REQUIRE(r.converged_after);
}

TEST_CASE(
    "the paper's headline: generalised makes fewer negative actions early and converges sooner") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    std::vector<double> first_direct, first_generalised, conv_direct, conv_generalised;
    for (std::uint64_t seed = 1; seed <= 5; ++seed) {
        SimulationOptions o;
        o.seed = seed;
        const auto d = simulate(schema, w.users, learn::Method::direct, o);
        const auto g = simulate(schema, w.users, learn::Method::generalised, o);
        first_direct.push_back(static_cast<double>(d.blocks[0].negative_actions));
        first_generalised.push_back(static_cast<double>(g.blocks[0].negative_actions));
        conv_direct.push_back(d.converged_after ? static_cast<double>(*d.converged_after) : 1e9);
        conv_generalised.push_back(g.converged_after ? static_cast<double>(*g.converged_after)
                                                     : 1e9);
        // Each block's figures add up.
        for (const auto& b : g.blocks) {
            CHECK(b.traces == 100);
            CHECK(b.positive_traces <= b.traces);
            CHECK(b.negative_actions <= b.actions);
            CHECK(b.actions >= b.traces * schema.activity().phases.size());
        }
    }
    CHECK(median(first_generalised) < median(first_direct));
    CHECK(median(conv_generalised) < median(conv_direct));
}

TEST_CASE("noise flips answers and a phase that runs out of actions counts as failed") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    SimulationOptions o;
    o.traces = 400;
    o.noise = 0.3;
    const auto r = simulate(schema, w.users, learn::Method::direct, o);
    std::size_t failed = 0, negative = 0;
    for (const auto& b : r.blocks) {
        failed += b.failed_phases;
        negative += b.negative_actions;
    }
    CHECK(failed > 0); // the single-action phase `start` fails whenever its yes is flipped
    CHECK_FALSE(r.converged_after);
    o.noise = 0;
    const auto clean = simulate(schema, w.users, learn::Method::direct, o);
    std::size_t clean_failed = 0;
    for (const auto& b : clean.blocks)
        clean_failed += b.failed_phases;
    CHECK(clean_failed == 0);
}

TEST_CASE("the omniscient baseline makes no negative action without noise, and some with it") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    SimulationOptions o;
    o.traces = 300;
    const auto clean = simulate(schema, w.users, learn::Method::omniscient, o);
    for (const auto& b : clean.blocks)
        CHECK(b.negative_actions == 0);
    o.noise = 0.1;
    const auto noisy = simulate(schema, w.users, learn::Method::omniscient, o);
    std::size_t negative = 0;
    for (const auto& b : noisy.blocks)
        negative += b.negative_actions;
    CHECK(negative > 0);
}

namespace {

// Every situation of a schema, the first attribute the lowest digit.
std::vector<Situation> all_situations(const Schema& schema) {
    std::vector<Situation> out;
    Situation s(schema.size(), 0);
    for (;;) {
        out.push_back(s);
        std::size_t i = 0;
        while (i < s.size() && ++s[i] == schema.cardinality(i))
            s[i++] = 0;
        if (i == s.size()) return out;
    }
}

// The negative actions of one run's first block and per block from the third block on.
struct RunFigures {
    double first_block_pct = 0, later_per_block = 0;
    std::optional<std::size_t> converged_after;
};

RunFigures figures(const SimulationResult& r) {
    RunFigures f;
    const auto& first = r.blocks.front();
    f.first_block_pct =
        100.0 * static_cast<double>(first.negative_actions) / static_cast<double>(first.actions);
    double later = 0;
    for (std::size_t b = 2; b < r.blocks.size(); ++b)
        later += static_cast<double>(r.blocks[b].negative_actions);
    f.later_per_block = later / static_cast<double>(r.blocks.size() - 2);
    f.converged_after = r.converged_after;
    return f;
}

} // namespace

TEST_CASE("gen world: one to three deciding attributes and one liked action per phase") {
    for (std::uint64_t seed = 1; seed <= 6; ++seed) {
        WorldOptions o;
        o.seed = seed;
        const World w = generate_world(o);
        // Deterministic for a seed.
        const World again = generate_world(o);
        CHECK(grammar::print_rules(w.users, w.domain) ==
              grammar::print_rules(again.users, again.domain));
        const Schema schema(w.domain, 0);
        const SimulatedUsers users(schema, w.users);
        const auto situations = all_situations(schema);
        for (const Phase& phase : schema.activity().phases) {
            // The attributes that some like rule of the phase tests.
            std::set<std::size_t> deciding;
            for (const auto& st : w.users.statements)
                if (std::find(phase.actions.begin(), phase.actions.end(), st.action) !=
                    phase.actions.end())
                    for (std::size_t x = 0; x < schema.size(); ++x)
                        if (!st.condition.is_any(schema, x)) deciding.insert(x);
            CHECK(deciding.size() >= 1);
            CHECK(deciding.size() <= 3);
            for (const Situation& s : situations) {
                std::size_t liked = 0;
                for (const std::size_t a : phase.actions)
                    liked += users.likes(a, s);
                CHECK(liked == 1);
            }
        }
    }
    // And another seed, another world.
    WorldOptions one, two;
    two.seed = 2;
    const World first = generate_world(one), second = generate_world(two);
    CHECK(grammar::print_rules(first.users, first.domain) !=
          grammar::print_rules(second.users, second.domain));
}

TEST_CASE("gen world: each knob gives the worlds it promises") {
    struct Family {
        const char* name;
        WorldOptions o;
    };
    std::vector<Family> families;
    auto add = [&](const char* name, auto set) {
        WorldOptions o;
        set(o);
        families.push_back({name, o});
    };
    add("profile only", [](WorldOptions& o) {
        o.attributes = 6;
        o.profile = 2;
        o.decide_from = DecideFrom::profile;
        o.min_deciders = 2;
    });
    add("context only", [](WorldOptions& o) {
        o.attributes = 5;
        o.profile = 1;
        o.decide_from = DecideFrom::context;
        o.min_values = 3;
        o.max_values = 5;
    });
    add("both", [](WorldOptions& o) {
        o.attributes = 8;
        o.profile = 4;
        o.decide_from = DecideFrom::both;
        o.max_deciders = 3;
        o.min_actions = 6;
        o.max_actions = 8;
    });
    add("no profile", [](WorldOptions& o) {
        o.attributes = 3;
        o.profile = 0;
        o.min_deciders = 3;
    });
    add("skewed", [](WorldOptions& o) {
        o.min_actions = 4;
        o.max_actions = 6;
        o.unliked = 2;
        o.favourite = 60;
    });
    add("multi-liked", [](WorldOptions& o) {
        o.attributes = 6;
        o.min_actions = 4;
        o.max_actions = 5;
        o.phases = 5;
        o.multi_liked = 2;
        o.max_liked = 3;
    });
    std::size_t multi_seen = 0;
    for (const Family& f : families) {
        for (std::uint64_t seed = 1; seed <= 5; ++seed) {
            WorldOptions o = f.o;
            o.seed = seed;
            INFO(f.name << ", seed " << seed);
            REQUIRE(world_options_error(o).empty());
            const World w = generate_world(o);
            CHECK(grammar::print_rules(w.users, w.domain) ==
                  grammar::print_rules(generate_world(o).users, w.domain));
            const Schema schema(w.domain, 0);
            CHECK(schema.size() == o.attributes);
            CHECK(schema.profile_size() == o.profile.value_or((o.attributes + 1) / 2));
            for (std::size_t x = 0; x < schema.size(); ++x) {
                CHECK(schema.cardinality(x) >= o.min_values);
                CHECK(schema.cardinality(x) <= o.max_values);
            }
            const SimulatedUsers users(schema, w.users);
            const auto situations = all_situations(schema);
            std::size_t multi_phases = 0;
            for (const Phase& phase : schema.activity().phases) {
                CHECK(phase.actions.size() >= o.min_actions);
                CHECK(phase.actions.size() <= o.max_actions);
                std::set<std::size_t> deciding;
                for (const auto& st : w.users.statements)
                    if (std::find(phase.actions.begin(), phase.actions.end(), st.action) !=
                        phase.actions.end())
                        for (std::size_t x = 0; x < schema.size(); ++x)
                            if (!st.condition.is_any(schema, x)) deciding.insert(x);
                CHECK(deciding.size() >= o.min_deciders);
                CHECK(deciding.size() <= o.max_deciders);
                const auto profile = static_cast<std::size_t>(
                    std::count_if(deciding.begin(), deciding.end(),
                                  [&](std::size_t x) { return x < schema.profile_size(); }));
                if (o.decide_from == DecideFrom::profile) CHECK(profile == deciding.size());
                if (o.decide_from == DecideFrom::context) CHECK(profile == 0);
                if (o.decide_from == DecideFrom::both) {
                    CHECK(profile >= 1);
                    CHECK(profile < deciding.size());
                }
                std::map<std::size_t, std::size_t> liked_in; // action -> situations
                std::size_t most = 0;
                for (const Situation& s : situations) {
                    std::size_t liked = 0;
                    for (const std::size_t a : phase.actions)
                        if (users.likes(a, s)) {
                            ++liked;
                            ++liked_in[a];
                        }
                    CHECK(liked >= 1);
                    most = std::max(most, liked);
                }
                CHECK(most <= (o.multi_liked > 0 ? o.max_liked : 1));
                multi_phases += most > 1;
                CHECK(phase.actions.size() - liked_in.size() >= o.unliked);
                if (o.favourite > 0 && situations.size() >= 50) {
                    std::size_t top = 0;
                    for (const auto& [a, n] : liked_in)
                        top = std::max(top, n);
                    // The favourite's share is drawn: 60% expected, well above an even share.
                    CHECK(static_cast<double>(top) >= 0.4 * static_cast<double>(situations.size()));
                }
            }
            CHECK(multi_phases <= o.multi_liked);
            multi_seen += multi_phases;
        }
    }
    CHECK(multi_seen > 0);
    // Knobs that contradict each other, refused with a reason.
    auto refused = [](auto set) {
        WorldOptions o;
        set(o);
        return world_options_error(o);
    };
    CHECK(refused([](WorldOptions& o) { o.min_values = 4; }) ==
          "--min-values 4 is more than --values 3");
    CHECK(refused([](WorldOptions& o) { o.min_actions = 5; }) ==
          "--min-actions 5 is more than --actions 4");
    CHECK(refused([](WorldOptions& o) {
              o.profile = 0;
              o.decide_from = DecideFrom::profile;
          }) == "--decide-from profile needs a profile attribute, and the world has none");
    CHECK(refused([](WorldOptions& o) {
              o.attributes = 4;
              o.profile = 2;
              o.decide_from = DecideFrom::context;
              o.min_deciders = 3;
          }) == "--min-deciders 3: only 2 attributes to draw from (--decide-from context)");
    CHECK(refused([](WorldOptions& o) {
              o.decide_from = DecideFrom::both;
              o.max_deciders = 1;
          }).find("--max-deciders of at least 2") != std::string::npos);
    CHECK(refused([](WorldOptions& o) { o.unliked = 2; }).find("no action to like") !=
          std::string::npos);
    CHECK(refused([](WorldOptions& o) {
              o.multi_liked = 1;
              o.max_liked = 4;
              o.unliked = 1;
          }).find("no phase has more than 3 actions") != std::string::npos);
    WorldOptions none;
    none.attributes = 0;
    CHECK_THROWS_AS(generate_world(none), std::invalid_argument);
}

// A few of the worlds that scripts/random-worlds judges twenty of (docs/experiment.md): the
// robust learner converges, stays near the oracle early, and sits at the omniscient floor
// under noise.
TEST_CASE("robust on generated worlds: near the oracle early, at the floor under noise") {
    std::vector<double> early_ratio, noisy_ratio;
    for (std::uint64_t world = 1; world <= 4; ++world) {
        WorldOptions wo;
        wo.seed = world;
        const World w = generate_world(wo);
        const Schema schema(w.domain, 0);
        std::vector<double> robust_first, oracle_first, robust_noisy, floor_noisy;
        for (std::uint64_t seed = 1; seed <= 3; ++seed) {
            SimulationOptions o;
            o.seed = seed;
            o.traces = 600;
            const auto robust = figures(simulate(schema, w.users, learn::Method::robust, o));
            const auto oracle = figures(simulate(schema, w.users, learn::Method::oracle, o));
            const auto floor = figures(simulate(schema, w.users, learn::Method::omniscient, o));
            INFO("world " << world << ", seed " << seed);
            REQUIRE(robust.converged_after);
            CHECK(*robust.converged_after <= 200);
            CHECK(floor.first_block_pct == 0);
            robust_first.push_back(robust.first_block_pct);
            oracle_first.push_back(oracle.first_block_pct);
            o.noise = 0.1;
            robust_noisy.push_back(
                figures(simulate(schema, w.users, learn::Method::robust, o)).later_per_block);
            floor_noisy.push_back(
                figures(simulate(schema, w.users, learn::Method::omniscient, o)).later_per_block);
        }
        early_ratio.push_back(median(robust_first) / median(oracle_first));
        noisy_ratio.push_back(median(robust_noisy) / median(floor_noisy));
    }
    INFO("robust / oracle, first block, per world: " << early_ratio[0] << " " << early_ratio[1]
                                                     << " " << early_ratio[2] << " "
                                                     << early_ratio[3]);
    INFO("robust / omniscient under noise 0.1: " << noisy_ratio[0] << " " << noisy_ratio[1] << " "
                                                 << noisy_ratio[2] << " " << noisy_ratio[3]);
    // Looser than the 1.2 of twenty worlds and ten seeds: four worlds and three seeds are few.
    CHECK(median(early_ratio) <= 1.5);
    CHECK(median(noisy_ratio) <= 1.1);
}

// `rapport simulate --via` drives a server whose robot plans each phase with plan_phase, while
// the simulator solves the whole phase MDP backward: for the same rules (learned ones, with
// ties and dynamics) their values must give the same greedy ties in every state.
TEST_CASE("the simulator's whole-MDP values and the robot's plan_phase give the same ties") {
    const VideoWorld w;
    const Schema schema(w.domain, 0);
    const StateSpace space(schema);
    const Dynamics world(schema, RuleBase{});
    SimulationOptions o;
    o.traces = 150;
    std::size_t tied_states = 0; // over both learners: the generalised one soon has none
    for (const auto method : {learn::Method::direct, learn::Method::generalised}) {
        const RuleBase learned = simulate(schema, w.users, method, o).learned;
        REQUIRE_FALSE(learned.statements.empty());
        const auto compiled = compile_rewards(space, learned, Combine::most_specific);
        const Mdp mdp = build_phase_mdp(space, compiled, &world);
        const Solution solved = solve_backward(mdp, *topological_order(mdp), default_discount);
        double largest = 0;
        std::size_t states = 0, with_ties = 0;
        for (std::uint64_t sit = 0; sit < space.situations(); ++sit)
            for (std::size_t p = 0; p < schema.activity().phases.size(); ++p) {
                const Situation s = space.situation(sit);
                const auto plan =
                    plan_phase(schema, learned, s, p, Combine::most_specific, default_discount);
                const auto robot = open_actions(plan, {});
                std::vector<OpenAction> simulator;
                const std::uint64_t st = space.state(sit, p);
                for (std::int64_t c = mdp.first_choice[st]; c < mdp.first_choice[st + 1]; ++c)
                    simulator.push_back({mdp.choice_action[static_cast<std::size_t>(c)],
                                         solved.q[c],
                                         mdp.choice_reward[static_cast<std::size_t>(c)],
                                         {}});
                REQUIRE(robot.size() == simulator.size());
                for (std::size_t k = 0; k < robot.size(); ++k) {
                    CHECK(robot[k].action == simulator[k].action);
                    CHECK(robot[k].reward == simulator[k].reward);
                    largest = std::max(largest, std::abs(robot[k].q - simulator[k].q));
                }
                if (robot.empty()) continue;
                ++states;
                const auto ties = greedy_ties(robot);
                with_ties += ties.size() > 1;
                CHECK(ties == greedy_ties(simulator));
            }
        MESSAGE(std::string(learn::method_name(method))
                << ": " << states << " states, " << with_ties << " with ties, largest |dQ| "
                << largest);
        tied_states += with_ties;
        CHECK(largest < 1e-12);
    }
    CHECK(tied_states > 0); // the comparison reaches ties
}

// The engine: tiny MDPs solved by hand, solvers against each other, the compiler against a
// brute-force evaluation of the rules, and the table files.
#include "engine/compiler.hpp"
#include "engine/dynamics.hpp"
#include "engine/mdp.hpp"
#include "engine/npy.hpp"
#include "engine/planner.hpp"
#include "engine/solver.hpp"
#include "grammar/reader.hpp"
#include "tests/support/random_models.hpp"
#include "tests/support/read_models.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>

using namespace rapport;
using namespace rapport::engine;

namespace {

using testing::read_domain;
using testing::read_rules;

Mdp random_mdp(std::uint64_t states, std::size_t actions, std::size_t successors,
               std::mt19937_64& rng) {
    MdpBuilder b(states, actions);
    std::uniform_real_distribution<double> reward(-1, 1);
    for (std::uint64_t s = 0; s < states; ++s)
        for (std::size_t a = 0; a < actions; ++a) {
            std::vector<std::pair<std::uint64_t, double>> next;
            double left = 1;
            for (std::size_t k = 0; k < successors; ++k) {
                const double p = k + 1 == successors ? left : left * 0.5;
                next.emplace_back(rng() % states, p);
                left -= p;
            }
            b.add_choice(s, a, reward(rng), next);
        }
    return b.build();
}

} // namespace

TEST_CASE("a tiny chain solved by hand") {
    //   s0 --a(+1)--> s1 --c(+2)--> s2 (terminal)
    //      --b(+3)------------------^
    // With discount 0.5: V(s1) = 2, Q(s0,a) = 1 + 0.5 * 2 = 2, Q(s0,b) = 3: b is chosen.
    MdpBuilder b(3, 3);
    b.add_choice(0, 0, 1, {{1, 1.0}});
    b.add_choice(0, 1, 3, {{2, 1.0}});
    b.add_choice(1, 2, 2, {{2, 1.0}});
    const Mdp m = b.build();
    SolverOptions o;
    o.discount = 0.5;
    for (const Solution& s : {solve(m, o), value_iteration(m, o), policy_iteration(m, o)}) {
        CHECK(s.values[0] == doctest::Approx(3));
        CHECK(s.values[1] == doctest::Approx(2));
        CHECK(s.values[2] == 0);
        CHECK(m.choice_action[static_cast<std::size_t>(s.policy[0])] == 1);
        CHECK(s.policy[2] == -1);
    }
    CHECK(solve(m, o).sweeps == 1); // acyclic: one backward pass
}

TEST_CASE("solving into an earlier solution equals solving afresh") {
    // Reused buffers hold another MDP's values, Q and policy, of other sizes; none may leak.
    std::mt19937_64 rng(3);
    Solution reused;
    for (int round = 0; round < 20; ++round) {
        const std::uint64_t states = 2 + rng() % 40;
        MdpBuilder chain(states, 3);
        for (std::uint64_t s = 0; s + 1 < states; ++s)
            for (std::size_t a = 0; a < 3; ++a)
                if (rng() % 3 != 0) // some states have no choice: V = 0, no policy
                    chain.add_choice(s, a, static_cast<double>(rng() % 7) - 3,
                                     {{s + 1 + rng() % (states - s - 1), 1.0}});
        const Mdp m = chain.build();
        const Solution fresh = solve(m, {});
        solve(m, {}, reused);
        CHECK(reused.values == fresh.values);
        CHECK(reused.q == fresh.q);
        CHECK(reused.policy == fresh.policy);
        std::vector<std::uint64_t> order(states);
        for (std::uint64_t s = 0; s < states; ++s)
            order[s] = s;
        solve_backward(m, order, 0.95, reused);
        CHECK(reused.values == fresh.values);
        CHECK(reused.policy == fresh.policy);
    }
}

TEST_CASE("a cycle solved by hand") {
    //   stay (+1) loops on s0; go (+0) moves to s1, where loop (+2) loops.
    //   V(s1) = 2 / (1 - 0.9) = 20; Q(s0, go) = 0.9 * 20 = 18 > Q(s0, stay) = 1 / 0.1 = 10.
    MdpBuilder b(2, 3);
    b.add_choice(0, 0, 1, {{0, 1.0}});
    b.add_choice(0, 1, 0, {{1, 1.0}});
    b.add_choice(1, 2, 2, {{1, 1.0}});
    const Mdp m = b.build();
    CHECK_FALSE(topological_order(m));
    SolverOptions o;
    o.discount = 0.9;
    o.tolerance = 1e-10;
    for (const Solution& s : {value_iteration(m, o), policy_iteration(m, o)}) {
        CHECK(s.converged);
        CHECK(s.values[1] == doctest::Approx(20).epsilon(1e-6));
        CHECK(s.values[0] == doctest::Approx(18).epsilon(1e-6));
        CHECK(m.choice_action[static_cast<std::size_t>(s.policy[0])] == 1);
    }
}

TEST_CASE("ties are reported as ties") {
    MdpBuilder b(2, 3);
    b.add_choice(0, 0, 1, {{1, 1.0}});
    b.add_choice(0, 1, 0, {{1, 1.0}});
    b.add_choice(0, 2, 1, {{1, 1.0}});
    const Mdp m = b.build();
    const Solution s = solve(m, {});
    CHECK(best_actions(m, s, 0) == std::vector<std::size_t>{0, 2});
}

TEST_CASE("value and policy iteration agree on random MDPs") {
    std::mt19937_64 rng(11);
    for (int round = 0; round < 30; ++round) {
        const Mdp m = random_mdp(50 + rng() % 100, 1 + rng() % 5, 1 + rng() % 4, rng);
        SolverOptions o;
        o.discount = 0.9;
        o.tolerance = 1e-11;
        const Solution vi = value_iteration(m, o);
        const Solution pi = policy_iteration(m, o);
        REQUIRE(vi.converged);
        REQUIRE(pi.converged);
        CHECK((vi.values - pi.values).cwiseAbs().maxCoeff() < 1e-8);
        for (std::uint64_t s = 0; s < m.states; ++s) {
            // The same action, or one tied with it.
            const auto tied = best_actions(m, vi, s, 1e-7);
            const auto chosen = m.choice_action[static_cast<std::size_t>(pi.policy[s])];
            CHECK(std::find(tied.begin(), tied.end(), chosen) != tied.end());
        }
    }
}

TEST_CASE("compiled rewards agree with a brute-force evaluation, random domains and rule bases") {
    testing::RandomModels random(2024);
    std::size_t compared = 0, rewarded = 0, forbidden = 0;
    for (int round = 0; round < 300; ++round) {
        const Domain domain = random.domain();
        const Schema schema(domain, random.uniform(0, domain.activities.size() - 1));
        const StateSpace space(schema);
        if (space.states() > 5000) continue;
        const RuleBase rules = random.rule_base(schema);
        for (const Combine combine : {Combine::most_specific, Combine::sum}) {
            const CompiledRewards table = compile_rewards(space, rules, combine);
            for (std::uint64_t sit = 0; sit < space.situations(); ++sit) {
                const Situation s = space.situation(sit);
                for (std::size_t p = 0; p < space.phases(); ++p) {
                    const auto row = static_cast<Eigen::Index>(space.state(sit, p));
                    for (const auto& a : evaluate_phase(schema, rules, s, p, combine)) {
                        const auto col = static_cast<Eigen::Index>(a.action);
                        CHECK(table.valid(row, col) == a.valid);
                        CHECK(table.rewards(row, col) == static_cast<float>(a.reward));
                        ++compared;
                        rewarded += a.reward != 0;
                        forbidden += !a.valid;
                    }
                    // Actions of other phases are never valid here.
                    for (std::size_t a = 0; a < schema.activity().actions.size(); ++a)
                        if (schema.activity().actions[a].phase != p)
                            CHECK_FALSE(table.valid(row, static_cast<Eigen::Index>(a)));
                }
            }
            CHECK_FALSE(table.valid.row(static_cast<Eigen::Index>(space.final_state())).any());
        }
    }
    CHECK(compared > 10000);
    CHECK(rewarded > compared / 20);
    CHECK(forbidden > compared / 50);
}

TEST_CASE("compiled tables for a user agree with evaluate_phase; the group's ignore user rules") {
    testing::RandomModels random(2612);
    std::size_t compared = 0, own = 0;
    for (int round = 0; round < 200; ++round) {
        const Domain domain = random.domain();
        const Schema schema(domain, random.uniform(0, domain.activities.size() - 1));
        const StateSpace space(schema);
        if (space.states() > 5000) continue;
        const RuleBase rules = random.rule_base(schema, true);
        RuleBase group = rules;
        std::erase_if(group.statements, [](const Statement& s) { return !s.user.empty(); });
        for (const Combine combine : {Combine::most_specific, Combine::sum}) {
            const CompiledRewards groups = compile_rewards(space, group, combine);
            const CompiledRewards none = compile_rewards(space, rules, combine);
            CHECK((none.valid == groups.valid).all());
            CHECK(none.rewards == groups.rewards);
            const CompiledRewards u1 = compile_rewards(space, rules, combine, "u1");
            for (std::uint64_t sit = 0; sit < space.situations(); ++sit)
                for (std::size_t p = 0; p < space.phases(); ++p) {
                    const auto row = static_cast<Eigen::Index>(space.state(sit, p));
                    for (const auto& a :
                         evaluate_phase(schema, rules, space.situation(sit), p, combine, "u1")) {
                        const auto col = static_cast<Eigen::Index>(a.action);
                        CHECK(u1.valid(row, col) == a.valid);
                        CHECK(u1.rewards(row, col) == static_cast<float>(a.reward));
                        ++compared;
                        own += !a.decided.empty() && !a.decided.front()->user.empty();
                    }
                }
        }
    }
    CHECK(compared > 5000);
    CHECK(own > compared / 50); // the users' rules decided often enough to be tested
}

TEST_CASE("compiling into earlier tables equals compiling afresh") {
    // The earlier tables hold another rule base's rewards and mask, of the same shape or not
    // (each domain is compiled twice in a row, with two rule bases); none may leak.
    testing::RandomModels random(77);
    CompiledRewards reused;
    std::size_t same_shape = 0;
    for (int round = 0; round < 100; ++round) {
        const Domain domain = random.domain();
        const Schema schema(domain, random.uniform(0, domain.activities.size() - 1));
        const StateSpace space(schema);
        if (space.states() > 5000) continue;
        for (int twice = 0; twice < 2; ++twice) {
            const RuleBase rules = random.rule_base(schema);
            const Combine combine = twice == 0 ? Combine::most_specific : Combine::sum;
            same_shape += reused.rewards.rows() == static_cast<Eigen::Index>(space.states());
            compile_rewards(space, rules, combine, reused);
            const CompiledRewards fresh = compile_rewards(space, rules, combine);
            REQUIRE(reused.rewards.rows() == fresh.rewards.rows());
            REQUIRE(reused.rewards.cols() == fresh.rewards.cols());
            CHECK((reused.rewards.array() == fresh.rewards.array()).all());
            CHECK((reused.valid == fresh.valid).all());
        }
    }
    CHECK(same_shape > 20);
}

TEST_CASE("forbid always wins; the most specific reward decides; equal ones are averaged") {
    const Domain domain =
        read_domain("profile { age: child | adult  mood: calm | lively | tired }\n"
                    "feedback { yes = +1 }\nactivity a { phase p: go | stay }");
    const Schema schema(domain, 0);
    const RuleBase rules =
        read_rules("rules for a\n"
                   "forbid stay when age = child\n"
                   "reward stay => +1\n"
                   "reward go => -1\n"
                   "reward go when age = adult => +0.5\n"
                   "reward go when mood = calm => +1\n" // 2 situations, as specific as...
                   "reward go when age = child and mood != calm => +0.25\n" // ...this one
                   ,
                   domain);
    auto at = [&](const char* age, const char* mood, Combine combine = Combine::most_specific) {
        Situation s{static_cast<std::uint8_t>(*schema.attribute(0).value_index(age)),
                    static_cast<std::uint8_t>(*schema.attribute(1).value_index(mood))};
        return evaluate_phase(schema, rules, s, 0, combine);
    };
    CHECK_FALSE(at("child", "calm")[1].valid); // forbid beats the +1 reward
    CHECK(at("adult", "calm")[1].reward == 1);
    CHECK(at("adult", "tired")[0].reward == doctest::Approx(0.5));   // age = adult (3) beats * (6)
    CHECK(at("child", "lively")[0].reward == doctest::Approx(0.25)); // 2 situations beats 6
    CHECK(at("adult", "calm")[0].reward == doctest::Approx(1)); // mood = calm (2) beats age (3)
    CHECK(at("child", "calm")[0].reward == doctest::Approx(1));
    CHECK(at("adult", "calm", Combine::sum)[0].reward == doctest::Approx(-1 + 0.5 + 1));
    // Equally specific rules are averaged.
    const RuleBase pair =
        read_rules("rules for a\nreward go when age = child and mood = calm => +1\n"
                   "reward go when mood = calm => -0.5\nreward go when age = adult => +1\n",
                   domain);
    Situation child_calm{0, 0};
    CHECK(evaluate_phase(schema, pair, child_calm, 0, Combine::most_specific)[0].reward == 1);
    const Domain flat = read_domain(
        "profile { x: a | b  y: c | d }\nfeedback { yes = +1 }\nactivity t { phase p: go }");
    const Schema fs(flat, 0);
    const RuleBase even =
        read_rules("rules for t\nreward go when x = a => +1\nreward go when y = c => -0.5\n", flat);
    const auto r = evaluate_phase(fs, even, Situation{0, 0}, 0, Combine::most_specific)[0];
    CHECK(r.reward == doctest::Approx(0.25));
    CHECK(r.decided.size() == 2);
    const StateSpace space(fs);
    CHECK(compile_rewards(space, even, Combine::most_specific).rewards(0, 0) ==
          doctest::Approx(0.25));
}

TEST_CASE("a user's rules apply only for that user, and beat every group rule where they match") {
    const Domain domain =
        read_domain("profile { age: child | adult  mood: calm | lively | tired }\n"
                    "feedback { yes = +1 }\nactivity a { phase p: go | stay | nap }");
    const Schema schema(domain, 0);
    const RuleBase rules = read_rules("rules for a\n"
                                      "reward go when age = adult and mood = calm => +1\n"
                                      "reward go => +0.5\n"
                                      "reward stay => -1\n"
                                      "forbid nap when age = child\n"
                                      "reward go for user u4 => -0.25\n"
                                      "reward stay for user u4 when mood = calm => +1\n"
                                      "forbid nap for user u4 when mood = tired\n"
                                      "reward nap for user u9 => +1\n",
                                      domain);
    auto at = [&](const char* age, const char* mood, std::string_view user,
                  Combine combine = Combine::most_specific) {
        Situation s{static_cast<std::uint8_t>(*schema.attribute(0).value_index(age)),
                    static_cast<std::uint8_t>(*schema.attribute(1).value_index(mood))};
        return evaluate_phase(schema, rules, s, 0, combine, user);
    };
    // The group, and a user no rule is about, get the group's rules only.
    for (const std::string_view user : {std::string_view{}, std::string_view{"u5"}}) {
        CHECK(at("adult", "calm", user)[0].reward == doctest::Approx(1));
        CHECK(at("adult", "tired", user)[0].reward == doctest::Approx(0.5));
        CHECK(at("adult", "calm", user)[1].reward == doctest::Approx(-1));
        CHECK(at("adult", "tired", user)[2].valid);
        CHECK(at("adult", "tired", user)[2].reward == 0);
    }
    // u4's `go` rule covers every situation, yet beats the group's most specific one.
    CHECK(at("adult", "calm", "u4")[0].reward == doctest::Approx(-0.25));
    CHECK(at("adult", "calm", "u4")[0].matched.size() == 3);
    CHECK(at("adult", "calm", "u4")[0].decided.size() == 1);
    CHECK(at("adult", "calm", "u4")[0].decided.front()->user == "u4");
    // Where u4's own rule does not match, the group's decide.
    CHECK(at("adult", "calm", "u4")[1].reward == doctest::Approx(1));
    CHECK(at("adult", "lively", "u4")[1].reward == doctest::Approx(-1));
    // Forbids add up: the group's for children, u4's when tired.
    CHECK_FALSE(at("child", "calm", "u4")[2].valid);
    CHECK_FALSE(at("adult", "tired", "u4")[2].valid);
    CHECK(at("adult", "lively", "u4")[2].valid);
    CHECK(at("adult", "lively", "u9")[2].reward == doctest::Approx(1));
    // Summed, a user's rules are summed in with the group's.
    CHECK(at("adult", "calm", "u4", Combine::sum)[0].reward == doctest::Approx(1 + 0.5 - 0.25));
    CHECK(has_rules_for(rules, "u4"));
    CHECK_FALSE(has_rules_for(rules, "u5"));
    CHECK_FALSE(has_rules_for(rules, ""));

    // The tables say what evaluate_phase says, for the group and for each user.
    const StateSpace space(schema);
    for (const Combine combine : {Combine::most_specific, Combine::sum})
        for (const std::string_view user : {"", "u4", "u9", "u5"}) {
            INFO("user '", std::string(user), "'");
            const auto compiled = compile_rewards(space, rules, combine, user);
            for (std::uint64_t sit = 0; sit < space.situations(); ++sit) {
                const auto expected =
                    evaluate_phase(schema, rules, space.situation(sit), 0, combine, user);
                for (const auto& a : expected) {
                    const auto row = static_cast<Eigen::Index>(space.state(sit, 0));
                    const auto column = static_cast<Eigen::Index>(a.action);
                    CHECK(compiled.valid(row, column) == a.valid);
                    CHECK(compiled.rewards(row, column) == doctest::Approx(a.reward));
                }
            }
        }
    // Planning for u4 chooses by u4's rules: `stay` when calm, where the group would `go`.
    const Situation adult_calm{1, 0};
    CHECK(plan_situation(schema, rules, adult_calm, Combine::most_specific, 0.95).phases[0].best ==
          std::vector<std::size_t>{0});
    CHECK(plan_situation(schema, rules, adult_calm, Combine::most_specific, 0.95, "u4")
              .phases[0]
              .best == std::vector<std::size_t>{1});
}

TEST_CASE(".npy files have the NumPy header and the table's bytes") {
    RewardTable t(2, 3);
    t << 1, -0.5f, 0, 0.25f, 2, -1;
    const std::string bytes = npy_bytes(t);
    REQUIRE(bytes.size() > 10);
    CHECK(bytes.substr(0, 8) == std::string("\x93NUMPY\x01\x00", 8));
    const std::size_t header_length =
        static_cast<unsigned char>(bytes[8]) | (static_cast<unsigned char>(bytes[9]) << 8);
    CHECK((10 + header_length) % 64 == 0);
    const std::string header = bytes.substr(10, header_length);
    CHECK(header.starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }"));
    CHECK(header.back() == '\n');
    CHECK(bytes.size() == 10 + header_length + 6 * sizeof(float));
    float values[6];
    std::memcpy(values, bytes.data() + 10 + header_length, sizeof values);
    CHECK(values[1] == -0.5f);
    CHECK(values[3] == 0.25f);
    CHECK(values[5] == -1);
    ValidMask m(1, 3);
    m << true, false, true;
    const std::string mb = npy_bytes(m);
    const std::size_t mh =
        static_cast<unsigned char>(mb[8]) | (static_cast<unsigned char>(mb[9]) << 8);
    CHECK(mb.substr(10, mh).starts_with(
        "{'descr': '|b1', 'fortran_order': False, 'shape': (1, 3), }"));
    CHECK(mb.substr(10 + mh) == std::string("\x01\x00\x01", 3));
}

TEST_CASE("the table solver and the per-situation planner agree on the example world") {
    auto slurp = [](const char* name) {
        std::ifstream in(std::string(RAPPORT_SOURCE_DIR) + "/examples/video_projection/" + name);
        return std::string(std::istreambuf_iterator<char>(in), {});
    };
    const Domain domain = read_domain(slurp("video.domain"));
    // The users' likes as rewards, plus noise: a rule base with many ties and some forbids.
    std::string text = "rules for video_projection\nforbid propose_drama when age = child\n"
                       "reward move_kitchen => -0.5\nreward propose_sports when age = adult and "
                       "gender = male => +1\n"
                       "reward propose_sports when age in {child, teenage} => -1\n";
    const RuleBase rules = read_rules(text, domain);
    const Schema schema(domain, 0);
    const StateSpace space(schema);
    CHECK(space.states() == 1621);
    const auto compiled = compile_rewards(space, rules, Combine::most_specific);
    const Mdp mdp = build_phase_mdp(space, compiled);
    const Solution s = solve(mdp, {});
    CHECK(s.sweeps == 1);
    SolverOptions o;
    o.tolerance = 1e-12;
    const Solution vi = value_iteration(mdp, o);
    CHECK((vi.values - s.values).cwiseAbs().maxCoeff() < 1e-9);
    for (std::uint64_t sit = 0; sit < space.situations(); ++sit) {
        const auto plan =
            plan_situation(schema, rules, space.situation(sit), Combine::most_specific, 0.95);
        for (std::size_t p = 0; p < space.phases(); ++p) {
            CHECK(best_actions(mdp, s, space.state(sit, p)) == plan.phases[p].best);
            CHECK(s.values[static_cast<Eigen::Index>(space.state(sit, p))] ==
                  doctest::Approx(plan.phases[p].value));
        }
    }
}

TEST_CASE("dynamics: the best first action depends on what it does to the context") {
    // kitchen pays a little now but makes the room loud; comedy is only liked in quiet:
    //   quiet --kitchen(+0.2)--> loud --comedy(-1) / drama(+0.1)      Q = 0.2 + 0.95 * 0.1
    //   quiet --lounge (+0)  --> quiet --comedy(+1)                   Q = 0   + 0.95 * 1
    const Domain domain =
        read_domain("profile { age: child | adult }\nfeedback { yes = +1 }\nactivity a {\n"
                    "  context { noise: quiet | loud }\n  phase room: kitchen | lounge\n  phase "
                    "film: comedy | drama\n"
                    "  after kitchen: noise = loud\n}\n");
    const Schema schema(domain, 0);
    const RuleBase rules =
        read_rules("rules for a\nreward kitchen => +0.2\nreward comedy when noise = quiet => +1\n"
                   "reward comedy when noise = loud => -1\nreward drama => +0.1\n",
                   domain);
    const StateSpace space(schema);
    const auto compiled = compile_rewards(space, rules, Combine::most_specific);
    const Situation quiet_child{0, 0};
    const std::uint64_t start = space.state(space.index(quiet_child), 0);
    const Dynamics dynamics(schema, rules);
    const Mdp moving = build_phase_mdp(space, compiled, &dynamics);
    const Solution with = solve(moving, {});
    CHECK(best_actions(moving, with, start) == std::vector<std::size_t>{1}); // lounge
    CHECK(with.values[static_cast<Eigen::Index>(start)] == doctest::Approx(0.95));
    // Acting on the current context alone (no dynamics), the kitchen looks better.
    const Mdp fixed = build_phase_mdp(space, compiled);
    CHECK(best_actions(fixed, solve(fixed, {}), start) == std::vector<std::size_t>{0});
    // The per-situation planner agrees, and its likeliest path stays quiet.
    const auto plan = plan_situation(schema, rules, quiet_child, Combine::most_specific, 0.95);
    CHECK(plan.phases[0].best == std::vector<std::size_t>{1});
    CHECK(plan.phases[0].value == doctest::Approx(0.95));
    CHECK(plan.phases[1].situation == quiet_child);
    REQUIRE(plan.phases[0].effects[0][1] != nullptr); // kitchen changes the noise
    CHECK(plan.phases[0].effects[0][1]->outcomes.front().first == 1);
}

TEST_CASE("dynamics: stochastic outcomes, and a rule file's statement over the domain's") {
    const Domain domain =
        read_domain("feedback { yes = +1 }\nactivity a {\n  context { noise: quiet | loud }\n  "
                    "phase room: kitchen | lounge\n"
                    "  phase film: comedy\n  after kitchen: noise = loud 0.25 | quiet 0.75\n}\n");
    const Schema schema(domain, 0);
    const RuleBase rules =
        read_rules("rules for a\nreward comedy when noise = quiet => +1\n", domain);
    const Dynamics dynamics(schema, rules);
    const auto next = dynamics.next(Situation{0}, 0);
    REQUIRE(next.size() == 2);
    CHECK(next[0].second + next[1].second == doctest::Approx(1));
    const StateSpace space(schema);
    const Mdp m =
        build_phase_mdp(space, compile_rewards(space, rules, Combine::most_specific), &dynamics);
    const Solution s = solve(m, {});
    // Q(kitchen) = 0.95 * 0.75, Q(lounge) = 0.95: the sure quiet wins.
    CHECK(s.values[0] == doctest::Approx(0.95));
    CHECK(s.q[m.first_choice[0]] == doctest::Approx(0.95 * 0.75));
    // A rule file saying the kitchen is quiet overrides the domain's declaration.
    const RuleBase calmer = read_rules("rules for a\nreward comedy when noise = quiet => +1\n"
                                       "after kitchen: noise = quiet\n",
                                       domain);
    const Dynamics overridden(schema, calmer);
    CHECK(overridden.next(Situation{0}, 0).size() == 1);
}

TEST_CASE("MdpBuilder: successors in any order, a successor named twice summed, as Eigen would") {
    std::mt19937_64 rng(5);
    constexpr std::uint64_t states = 50;
    MdpBuilder b(states, 3);
    std::vector<Eigen::Triplet<double, std::int64_t>> triplets;
    std::int64_t row = 0;
    for (std::uint64_t s = 0; s < states; s += 1 + rng() % 3) // some states without a choice
        for (std::size_t a = 0; a < 1 + rng() % 3; ++a, ++row) {
            std::vector<std::pair<std::uint64_t, double>> next;
            for (int k = 0; k < 4; ++k) // out of order, with repeats
                next.emplace_back(rng() % 6, 0.25);
            for (const auto& [n, p] : next)
                triplets.emplace_back(row, static_cast<std::int64_t>(n), p);
            b.add_choice(s, a, 0, next);
        }
    const Mdp m = b.build();
    Transitions expected(row, static_cast<std::int64_t>(states));
    expected.setFromTriplets(triplets.begin(), triplets.end());
    REQUIRE(m.transitions.rows() == expected.rows());
    CHECK(m.transitions.isCompressed());
    CHECK(m.transitions.nonZeros() == expected.nonZeros());
    CHECK((Eigen::MatrixXd(m.transitions) - Eigen::MatrixXd(expected)).cwiseAbs().maxCoeff() == 0);
    for (std::int64_t c = 0; c < m.choices(); ++c) { // each row's columns increasing, once each
        std::int64_t before = -1;
        for (Transitions::InnerIterator it(m.transitions, c); it; ++it) {
            CHECK(it.col() > before);
            before = it.col();
        }
    }
}

TEST_CASE("MdpBuilder refuses a choice the solvers cannot read, and adds nothing of it") {
    const auto nan = std::numeric_limits<double>::quiet_NaN();
    const auto inf = std::numeric_limits<double>::infinity();
    struct Case {
        std::size_t action;
        double reward;
        std::vector<std::pair<std::uint64_t, double>> successors;
        const char* says;
    };
    const std::vector<Case> cases = {
        {2, 0, {{1, 1}}, "state 1, action 2: no such action (the MDP has 2)"},
        {0, nan, {{1, 1}}, "state 1, action 0: the reward is not a finite number"},
        {0, -inf, {{1, 1}}, "the reward is not a finite number"},
        {1, 0, {{0, 0.5}, {3, 0.5}}, "state 1, action 1: successor 3 is past the last state, 2"},
        {1, 0, {{2, 1.5}, {0, -0.5}}, "the probability of successor 0 is not a finite number"},
        {1, 0, {{2, nan}}, "the probability of successor 2 is not a finite number at least 0"},
        {1, 0, {{2, inf}}, "the probability of successor 2 is not a finite number at least 0"},
    };
    // Each refused choice comes between the same valid ones: the MDP is the one without it.
    const auto build = [](const Case* refused) {
        MdpBuilder b(3, 2);
        b.add_choice(0, 0, 1, {{1, 1}});
        if (refused) {
            try {
                b.add_choice(1, refused->action, refused->reward, refused->successors);
                FAIL("accepted");
            } catch (const std::invalid_argument& e) {
                CHECK(std::string(e.what()).find(refused->says) != std::string::npos);
                CHECK(std::string(e.what()).rfind("MdpBuilder: state 1, action ", 0) == 0);
            }
        }
        b.add_choice(1, 1, 2, {{2, 1}});
        b.add_choice(2, 0, 0, {{0, 1}});
        return b.build();
    };
    const Mdp expected = build(nullptr);
    for (const Case& c : cases) {
        CAPTURE(c.says);
        const Mdp m = build(&c);
        CHECK(m.first_choice == expected.first_choice);
        CHECK(m.choice_action == expected.choice_action);
        CHECK(m.choice_reward == expected.choice_reward);
        CHECK((Eigen::MatrixXd(m.transitions) - Eigen::MatrixXd(expected.transitions))
                  .cwiseAbs()
                  .maxCoeff() == 0);
    }
    {
        MdpBuilder b(3, 1);
        b.add_choice(0, 0, 1, {{1, 1}});
        const double huge = std::numeric_limits<double>::max();
        CHECK_THROWS_WITH_AS(b.add_choice(1, 0, 1, {{2, huge}, {2, huge}}),
                             "MdpBuilder: state 1, action 0: the probabilities of successor 2, "
                             "named more than once, sum past a finite number",
                             std::invalid_argument);
        CHECK_THROWS_WITH_AS(b.by_phase(2), "MdpBuilder: by_phase() once, before the first choice",
                             std::logic_error);
        const Mdp m = b.build();
        CHECK(m.choices() == 1);
        CHECK(m.transitions.nonZeros() == 1);
        CHECK(m.first_choice == std::vector<std::int64_t>{0, 1, 1, 1});
        MdpBuilder twice(3, 1);
        twice.by_phase(3);
        CHECK_THROWS_AS(twice.by_phase(2), std::logic_error);
    }
    // What is accepted: a successor named twice, rows that leak or sum past 1, reward 0.
    MdpBuilder b(2, 1);
    CHECK_NOTHROW(b.add_choice(0, 0, 0, {{1, 0.25}, {1, 0.25}}));
    CHECK_NOTHROW(b.add_choice(1, 0, 0, {{0, 0.75}, {1, 0.5}}));
}

TEST_CASE("the solvers refuse options and orders they cannot keep their promises with") {
    std::mt19937_64 rng(7);
    const Mdp m = random_mdp(20, 3, 2, rng);
    const auto nan = std::numeric_limits<double>::quiet_NaN();
    const auto inf = std::numeric_limits<double>::infinity();
    const auto refused = [&](SolverOptions o, const char* says) {
        CAPTURE(says);
        Solution s;
        for (int k = 0; k < 3; ++k) {
            try {
                if (k == 0) solve(m, o, s);
                if (k == 1) value_iteration(m, o, s);
                if (k == 2) policy_iteration(m, o, s);
                FAIL("accepted");
            } catch (const std::invalid_argument& e) {
                CHECK(std::string(e.what()) == says);
            }
        }
    };
    SolverOptions o;
    o.discount = nan;
    refused(o, "solver: the discount is not a finite number");
    o.discount = -inf;
    refused(o, "solver: the discount is not a finite number");
    o.discount = 0.9;
    o.tolerance = nan;
    refused(o, "solver: the tolerance is not a number at least 0");
    o.tolerance = -1e-9;
    refused(o, "solver: the tolerance is not a number at least 0");
    o.tolerance = 0; // allowed: the solve may run its max_iterations
    o.max_iterations = 3;
    CHECK_NOTHROW(solve(m, o));

    const Mdp chain = [] {
        MdpBuilder b(3, 1);
        b.add_choice(0, 0, 1, {{1, 1}});
        b.add_choice(1, 0, 1, {{2, 1}});
        return b.build();
    }();
    CHECK(solve_backward(chain, {0, 1, 2}, 0.5).values[0] == doctest::Approx(1.5));
    CHECK_THROWS_WITH_AS(solve_backward(chain, {0, 1}, 0.5),
                         "solve_backward: an order of 2 states for an MDP of 3",
                         std::invalid_argument);
    CHECK_THROWS_WITH_AS(solve_backward(chain, {0, 1, 3}, 0.5),
                         "solve_backward: state 3 of the order is past the last state",
                         std::invalid_argument);
    CHECK_THROWS_WITH_AS(solve_backward(chain, {1, 1, 2}, 0.5),
                         "solve_backward: state 1 is twice in the order", std::invalid_argument);
    CHECK_THROWS_WITH_AS(solve_backward(chain, {0, 1, 2}, nan),
                         "solver: the discount is not a finite number", std::invalid_argument);
}

TEST_CASE("a cyclic solve whose values pass the largest double does not say it converged") {
    // A row of mass 2 (the library takes rows of any mass) doubles V each sweep: no bound, and
    // once V is infinite every change is inf - inf.
    MdpBuilder b(2, 1);
    b.add_choice(0, 0, 1, {{0, 2.0}});
    b.add_choice(1, 0, -1, {{1, 1.0}});
    const Mdp m = b.build();
    SolverOptions o;
    for (const bool pi : {false, true}) {
        CAPTURE(pi);
        const Solution s = pi ? policy_iteration(m, o) : value_iteration(m, o);
        CHECK_FALSE(s.converged);
        CHECK(s.residual == std::numeric_limits<double>::infinity());
        CHECK(s.sweeps < 5000); // stopped at the overflow, not after max_iterations
        CHECK(std::isinf(s.values[0]));
    }
    CHECK_FALSE(solve(m, o).converged);
    // A discount of 2 on a loop of mass 1 does the same.
    MdpBuilder loop(1, 1);
    loop.add_choice(0, 0, 1, {{0, 1.0}});
    o.discount = 2;
    CHECK_FALSE(solve(loop.build(), o).converged);
}

TEST_CASE("choice_value and best_actions refuse a choice, a state or a Solution not of the MDP") {
    std::mt19937_64 rng(3);
    const Mdp m = random_mdp(10, 2, 2, rng), other = random_mdp(12, 2, 2, rng);
    SolverOptions o;
    o.keep_q = false;
    const Solution s = solve(m, o);
    CHECK(best_actions(m, s, 9).size() >= 1);
    CHECK_NOTHROW(choice_value(m, s, m.choices() - 1));
    CHECK_THROWS_WITH_AS(choice_value(m, s, m.choices()), "choice 20 of an MDP of 20 choices",
                         std::out_of_range);
    CHECK_THROWS_AS(choice_value(m, s, -1), std::out_of_range);
    CHECK_THROWS_WITH_AS(best_actions(m, s, 10), "state 10 of an MDP of 10 states",
                         std::out_of_range);
    CHECK_THROWS_WITH_AS(best_actions(other, s, 0),
                         "a Solution of 10 states for an MDP of 12: not a solution of this MDP",
                         std::invalid_argument);
    CHECK_THROWS_AS(best_actions(m, Solution{}, 0), std::invalid_argument);
    CHECK_THROWS_AS(choice_value(other, s, 0), std::invalid_argument);
}

TEST_CASE("rewards and plans refuse rules of another activity and situations not of the schema") {
    const Domain two =
        read_domain("profile { age: child | adult }\nfeedback { yes = +1 }\n"
                    "activity a {\n phase p: go\n}\n"
                    "activity b {\n context { noise: low | high }\n phase q: s0 | s1 | s2\n"
                    " phase r: s3 | s4 | s5 | s6\n}\n");
    const Schema a(two, 0), b(two, 1);
    const RuleBase for_b = read_rules("rules for b\nreward s6 => +1\n", two);
    const std::string other = "rules for activity 1 where the schema is of activity 'a' (0)";
    CHECK_THROWS_WITH_AS(compile_rewards(StateSpace(a), for_b, Combine::most_specific),
                         other.c_str(), std::invalid_argument);
    CHECK_THROWS_WITH_AS(Dynamics(a, for_b), other.c_str(), std::invalid_argument);
    CHECK_THROWS_WITH_AS(plan_phase(a, for_b, {1}, 0, Combine::most_specific, 0.95), other.c_str(),
                         std::invalid_argument);
    CHECK(plan_phase(b, for_b, {1, 0}, 1, Combine::most_specific, 0.95).best ==
          std::vector<std::size_t>{6});
    CHECK_THROWS_WITH_AS(plan_phase(b, for_b, {1, 0}, 2, Combine::most_specific, 0.95),
                         "phase 2 of activity 'b', which has 2", std::invalid_argument);
    CHECK_THROWS_WITH_AS(plan_situation(b, for_b, {1}, Combine::most_specific, 0.95),
                         "a situation of 1 values for a schema of 2 attributes",
                         std::invalid_argument);
    CHECK_THROWS_WITH_AS(plan_situation(b, for_b, {1, 2}, Combine::most_specific, 0.95),
                         "value 2 of attribute 'noise', which has 2", std::invalid_argument);
}

TEST_CASE("the planner refuses dynamics that spread past its limit, before making a plan") {
    // Five attributes of 64 values, each spread over all of them after `go` (2^30 situations
    // a step, from a domain of some 7 KB), or only the first (64: planned).
    const auto domain_of = [](int spread) {
        std::string values, outcomes;
        for (int v = 0; v < 64; ++v) {
            values += (v ? " | v" : "v") + std::to_string(v);
            outcomes += (v ? " | v" : "v") + std::to_string(v) + " 0.015625";
        }
        std::string text = "profile { age: child | adult }\nfeedback { yes = +1 }\nactivity a {\n"
                           " context {\n";
        for (int c = 0; c < 5; ++c)
            text += "  c" + std::to_string(c) + ": " + values + "\n";
        text += " }\n phase p0: go\n phase p1: stop\n after go: ";
        for (int c = 0; c < spread; ++c)
            text += (c ? ", c" : "c") + std::to_string(c) + " = " + outcomes;
        return read_domain(text + "\n}\n");
    };
    const RuleBase rules = read_rules("rules for a\nreward stop => +1\n", domain_of(1));
    const Situation s(6, 0);
    const Domain narrow = domain_of(1);
    const Schema fine(narrow, 0);
    CHECK(plan_situation(fine, rules, s, Combine::most_specific, 0.95).phases[0].value ==
          doctest::Approx(0.95));
    const Domain wide = domain_of(5);
    const Schema spread(wide, 0);
    CHECK_THROWS_WITH_AS(plan_situation(spread, rules, s, Combine::most_specific, 0.95),
                         "planner: the dynamics after action 'go' can lead to 1073741824 "
                         "situations; the limit is 1048576",
                         std::invalid_argument);
}

TEST_CASE("dynamics: successors() counts what next() makes, max_successors() bounds it") {
    const Domain domain =
        read_domain("profile { age: young | old }\nfeedback { yes = +1 }\nactivity a {\n"
                    "  context { noise: quiet | loud | noisy\n light: dim | bright }\n"
                    "  phase room: kitchen | lounge\n  phase film: comedy\n"
                    "  after kitchen: noise = loud 0.25 | quiet 0.5 | noisy 0.25, light = dim 0.5 "
                    "| bright 0.5\n"
                    "  after kitchen when age = old: noise = quiet\n"
                    "  after lounge: light = bright 1 | dim 0\n}\n");
    const Schema schema(domain, 0);
    const RuleBase rules = read_rules("rules for a\n", domain);
    const Dynamics dynamics(schema, rules);
    const StateSpace space(schema);
    for (std::uint64_t i = 0; i < space.situations(); ++i)
        for (std::size_t a = 0; a < 3; ++a) {
            const Situation s = space.situation(i);
            CHECK(dynamics.successors(s, a) == dynamics.next(s, a).size());
            CHECK(dynamics.successors(s, a) <= dynamics.max_successors(a));
        }
    CHECK(dynamics.max_successors(0) == 6);
    CHECK(dynamics.max_successors(1) == 1); // dim has no chance
    CHECK(dynamics.max_successors(2) == 1);
}

TEST_CASE("the order the builder records solves as the checked path does, bit for bit") {
    // Random acyclic MDPs laid out by phase (state = situation * phases + phase, the last state
    // final), some leading only upwards, others also to lower indices of a later phase; each is
    // solved in the order its builder recorded, and again with the order forgotten, so that
    // solve() finds one itself (leads_upwards, or topological_order).
    std::mt19937_64 rng(29);
    std::uniform_real_distribution<double> reward(-1, 1);
    int upwards = 0, by_phase = 0;
    for (int round = 0; round < 200; ++round) {
        const std::uint64_t phases = 1 + rng() % 5, situations = 1 + rng() % 30;
        const std::uint64_t states = situations * phases + 1, final = states - 1;
        const bool only_upwards = rng() % 3 == 0;
        MdpBuilder b(states, 4);
        b.by_phase(phases);
        for (std::uint64_t st = 0; st < final; ++st) {
            const std::uint64_t phase = st % phases;
            for (std::size_t a = 0; a < 4; ++a) {
                if (rng() % 4 == 0) continue; // some states have no choice: V = 0
                std::vector<std::pair<std::uint64_t, double>> next;
                const std::size_t successors = 1 + rng() % 3;
                for (std::size_t k = 0; k < successors; ++k) {
                    const std::uint64_t later = phase + 1 + rng() % (phases - phase);
                    std::uint64_t to =
                        later == phases ? final : (rng() % situations) * phases + later;
                    if (only_upwards && to <= st) to = final;
                    next.emplace_back(to, 1.0 / static_cast<double>(successors));
                }
                b.add_choice(st, a, reward(rng), next);
            }
        }
        const Mdp fast = b.build();
        REQUIRE(fast.order != StateOrder::unknown);
        (fast.order == StateOrder::upwards ? upwards : by_phase)++;
        Mdp checked = fast;
        checked.order = StateOrder::unknown;
        SolverOptions o;
        o.discount = 0.9;
        const Solution want = solve(checked, o);
        const Solution got = solve(fast, o);
        CHECK(got.sweeps == 1);
        CHECK(got.values == want.values);
        CHECK(got.policy == want.policy);
        CHECK(got.q == want.q);
        // Without Q kept, the Q computed on demand has the same bits, and so have the ties.
        o.keep_q = false;
        Solution lean;
        solve(fast, o, lean);
        CHECK(lean.q.size() == 0);
        CHECK(lean.values == want.values);
        CHECK(lean.policy == want.policy);
        for (std::int64_t c = 0; c < fast.choices(); ++c)
            CHECK(choice_value(fast, lean, c) == want.q[c]);
        for (std::uint64_t st = 0; st < states; ++st)
            CHECK(best_actions(fast, lean, st) == best_actions(checked, want, st));
    }
    CHECK(upwards > 20); // both orders were met
    CHECK(by_phase > 20);
}

TEST_CASE("the builder records an order only where every transition keeps it") {
    auto built = [](std::uint64_t states, std::uint64_t phases,
                    const std::vector<std::pair<std::uint64_t, std::uint64_t>>& moves) {
        MdpBuilder b(states, 1);
        if (phases > 0) b.by_phase(phases);
        for (const auto& [from, to] : moves)
            b.add_choice(from, 0, 1, {{to, 1.0}});
        return b.build().order;
    };
    // 2 situations x 2 phases + final (4): states 0, 2 in phase 0; 1, 3 in phase 1.
    CHECK(built(5, 0, {{0, 1}, {1, 4}}) == StateOrder::upwards);
    CHECK(built(5, 2, {{0, 1}, {1, 4}}) == StateOrder::upwards); // upwards wins: better locality
    CHECK(built(5, 2, {{1, 4}, {2, 1}, {3, 4}}) == StateOrder::by_phase);
    CHECK(built(5, 0, {{1, 4}, {2, 1}}) == StateOrder::unknown); // no layout declared
    CHECK(built(5, 2, {{0, 1}, {2, 0}}) == StateOrder::unknown); // within a phase
    CHECK(built(5, 2, {{3, 2}}) == StateOrder::unknown);         // to an earlier phase
    CHECK(built(5, 2, {{2, 1}, {4, 0}}) == StateOrder::unknown); // from the final state
    CHECK(built(3, 0, {{0, 1}, {1, 0}}) == StateOrder::unknown); // a cycle
}

// The learners of paper §VI on hand-made sequences (expected rule files written out), on the
// example world, and incremental runs against rebuilds.
#include "grammar/printer.hpp"
#include "grammar/reader.hpp"
#include "learn/baselines.hpp"
#include "learn/robust.hpp"
#include "rules/learn_dynamics.hpp"
#include "tests/support/read_models.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <fstream>
#include <random>
#include <sstream>

using namespace rapport;
using namespace rapport::learn;

namespace {

using testing::read_domain;
using testing::read_rules;

// A feedback reward written as "action a=v b=w ... => value".
FeedbackReward fr(const Schema& schema, const std::string& action, std::vector<std::string> values,
                  double value) {
    FeedbackReward r;
    r.activity = schema.activity_index();
    r.action = *schema.activity().action_index(action);
    for (std::size_t i = 0; i < schema.size(); ++i)
        r.situation.push_back(
            static_cast<std::uint8_t>(*schema.attribute(i).value_index(values.at(i))));
    r.value = value;
    r.feedback = value >= 0 ? 0 : 1;
    return r;
}

std::string learned(Algorithm algorithm, const Domain& domain,
                    const std::vector<FeedbackReward>& frs,
                    std::vector<Contradiction>* found = nullptr) {
    const Schema schema(domain, 0);
    auto learner = make_learner(algorithm, schema, RuleBase{});
    for (const auto& f : frs)
        learner->consume(f);
    if (found) *found = learner->take_contradictions();
    return grammar::print_rules(learner->rule_base(), domain);
}

const char* const shapes = R"(
profile { pentagon: yes | no  colour: red | blue  star: yes | no }
feedback { good = +1  bad = -1 }
activity show { phase pick: draw }
)";

} // namespace

TEST_CASE("direct: new situations, averaging, contradictions") {
    const Domain domain = read_domain(shapes);
    const Schema schema(domain, 0);
    std::vector<Contradiction> found;
    const std::string out = learned(Algorithm::direct, domain,
                                    {fr(schema, "draw", {"yes", "red", "yes"}, +1),
                                     fr(schema, "draw", {"yes", "red", "yes"}, +0.5),
                                     fr(schema, "draw", {"no", "red", "yes"}, -1),
                                     fr(schema, "draw", {"yes", "red", "yes"}, -1)},
                                    &found);
    // The second feedback averages into the first (+1, +0.5 -> +0.75); the last contradicts it.
    CHECK(out == "rules for show\n\n"
                 "reward draw when pentagon = yes and colour = red and star = yes => +0.75\n"
                 "reward draw when pentagon = no and colour = red and star = yes => -1\n");
    REQUIRE(found.size() == 1);
    CHECK(found[0].rule_value == 0.75);
    CHECK(found[0].feedback.value == -1);
}

TEST_CASE("direct: a hand-generalised rule is matched as a whole") {
    const Domain domain = read_domain(shapes);
    const Schema schema(domain, 0);
    const RuleBase initial = read_rules("rules for show reward draw when star = yes => +1", domain);
    auto learner = make_learner(Algorithm::direct, schema, initial);
    learner->consume(fr(schema, "draw", {"no", "blue", "yes"}, +1));
    learner->consume(fr(schema, "draw", {"no", "blue", "no"}, -1));
    learner->consume(fr(schema, "draw", {"yes", "red", "yes"}, -1));
    CHECK(grammar::print_rules(learner->rule_base(), domain) ==
          "rules for show\n\n"
          "reward draw when star = yes => +1\n"
          "reward draw when pentagon = no and colour = blue and star = no => -1\n");
    CHECK(learner->take_contradictions().size() == 1);
}

TEST_CASE("generalised: the paper's Fig. 3, a contradiction reveals a second important attribute") {
    const Domain domain = read_domain(shapes);
    const Schema schema(domain, 0);
    std::vector<FeedbackReward> frs = {fr(schema, "draw", {"yes", "red", "yes"}, +1)};
    // After the first feedback reward: one reward, generalised to * everywhere.
    CHECK(learned(Algorithm::generalised, domain, frs) == "rules for show\n\nreward draw => +1\n");
    // A pentagon-less drawing is disliked: the pentagon is what differs.
    frs.push_back(fr(schema, "draw", {"no", "red", "yes"}, -1));
    CHECK(learned(Algorithm::generalised, domain, frs) ==
          "rules for show\n\nimportant draw: pentagon\n\n"
          "reward draw when pentagon = yes => +1\nreward draw when pentagon = no => -1\n");
    // A pentagon without a star, another colour, is disliked: the related backup (the liked
    // pentagon with a star) differs from it in colour and star. Either alone explains it; the
    // colour would leave a mixed cell behind (red pentagons liked and disliked), so: the star.
    frs.push_back(fr(schema, "draw", {"yes", "red", "no"}, -1));
    frs.push_back(fr(schema, "draw", {"yes", "blue", "no"}, -1));
    CHECK(learned(Algorithm::generalised, domain, frs) ==
          "rules for show\n\nimportant draw: pentagon, star\n\n"
          "reward draw when pentagon = yes and star = yes => +1\n"
          "reward draw when pentagon = yes and star = no => -1\n"
          "reward draw when pentagon = no and star = yes => -1\n");
}

TEST_CASE("generalised: a falsely marked attribute is unmarked") {
    const Domain domain = read_domain(shapes);
    const Schema schema(domain, 0);
    std::vector<FeedbackReward> frs = {fr(schema, "draw", {"yes", "red", "yes"}, +1),
                                       fr(schema, "draw", {"no", "red", "yes"}, -1),
                                       // colour and star both tell these apart; colour comes first
                                       fr(schema, "draw", {"yes", "blue", "no"}, -1)};
    CHECK(learned(Algorithm::generalised, domain, frs) ==
          "rules for show\n\nimportant draw: pentagon, colour\n\n"
          "reward draw when pentagon = yes and colour = red => +1\n"
          "reward draw when pentagon = yes and colour = blue => -1\n"
          "reward draw when pentagon = no and colour = red => -1\n");
    // A blue pentagon with a star is liked: the star is marked; then the two liked pentagons
    // with a star, one red and one blue, show the colour does not matter.
    frs.push_back(fr(schema, "draw", {"yes", "blue", "yes"}, +1));
    CHECK(learned(Algorithm::generalised, domain, frs) ==
          "rules for show\n\nimportant draw: pentagon, star\n\n"
          "reward draw when pentagon = yes and star = yes => +1\n"
          "reward draw when pentagon = yes and star = no => -1\n"
          "reward draw when pentagon = no and star = yes => -1\n");
}

TEST_CASE("generalised: the same situation answered both ways goes to EC") {
    const Domain domain = read_domain(shapes);
    const Schema schema(domain, 0);
    std::vector<Contradiction> found;
    const std::string out = learned(Algorithm::generalised, domain,
                                    {fr(schema, "draw", {"yes", "red", "yes"}, +1),
                                     fr(schema, "draw", {"yes", "red", "yes"}, -1)},
                                    &found);
    CHECK(out == "rules for show\n\nreward draw => +1\n");
    REQUIRE(found.size() == 1);
    CHECK(found[0].rule == Condition::any(schema));
}

namespace {

struct ExampleWorld {
    Domain domain;
    RuleBase users;
    explicit ExampleWorld() {
        auto slurp = [](const char* name) {
            std::ifstream in(std::string(RAPPORT_SOURCE_DIR) + "/examples/video_projection/" +
                             name);
            std::stringstream s;
            s << in.rdbuf();
            return s.str();
        };
        domain = read_domain(slurp("video.domain"));
        users = read_rules(slurp("users.rules"), domain);
    }
    bool liked(std::size_t action, const Situation& s) const {
        for (const auto& st : users.statements)
            if (st.kind == StatementKind::like && st.action == action && st.condition.matches(s))
                return true;
        return false;
    }
    std::vector<FeedbackReward> random_feedback(std::size_t n, std::uint64_t seed) const {
        const Schema schema(domain, 0);
        std::mt19937_64 rng(seed);
        std::vector<FeedbackReward> out;
        for (std::size_t k = 0; k < n; ++k) {
            FeedbackReward r;
            r.activity = 0;
            for (std::size_t i = 0; i < schema.size(); ++i)
                r.situation.push_back(static_cast<std::uint8_t>(rng() % schema.cardinality(i)));
            r.action = rng() % schema.activity().actions.size();
            r.value = liked(r.action, r.situation) ? 1 : -1;
            r.feedback = r.value > 0 ? 0 : 1;
            r.trace = "t" + std::to_string(k);
            out.push_back(r);
        }
        return out;
    }
};

// The most specific matching reward's value, as the compiler decides it; 0 when none matches.
double decided(const RuleBase& rules, std::size_t action, const Situation& s) {
    const Statement* best = nullptr;
    for (const auto& st : rules.statements)
        if (st.kind == StatementKind::reward && st.action == action && st.condition.matches(s) &&
            (!best || st.condition.coverage() < best->condition.coverage()))
            best = &st;
    return best ? best->value : 0;
}

} // namespace

TEST_CASE("generalised on the example world finds exactly the true important attributes") {
    const ExampleWorld world;
    const Schema schema(world.domain, 0);
    const RuleBase truth = true_important_attributes(world.users, schema);
    for (const std::uint64_t seed : {1, 2, 3}) {
        auto learner = make_learner(Algorithm::generalised, schema, RuleBase{});
        const auto frs = world.random_feedback(4000, seed);
        for (const auto& f : frs)
            learner->consume(f);
        const RuleBase learned = learner->rule_base();
        std::vector<Statement> important;
        for (const auto& s : learned.statements)
            if (s.kind == StatementKind::important) important.push_back(s);
        // Actions never liked (propose_show, propose_historic) and always liked
        // (start_projecting) have no important attribute; all others exactly the true ones.
        std::vector<Statement> expected;
        for (const auto& s : truth.statements) {
            const std::string& name = schema.activity().actions[s.action].name;
            if (name != "start_projecting") expected.push_back(s);
        }
        INFO("seed ", seed, "\n", grammar::print_rules(learned, world.domain));
        CHECK(important == expected);
        for (const auto& f : frs)
            CHECK((decided(learned, f.action, f.situation) >= 0) == (f.value >= 0));
        // And every situation, seen or not, is predicted.
        std::size_t wrong = 0;
        for (int k = 0; k < 2000; ++k) {
            const auto probe = world.random_feedback(1, 1000 + seed * 10000 + k)[0];
            wrong += (decided(learned, probe.action, probe.situation) > 0) !=
                     world.liked(probe.action, probe.situation);
        }
        CHECK(wrong == 0);
    }
}

TEST_CASE("incremental learning equals a rebuild, for every learner") {
    const ExampleWorld world;
    const Schema schema(world.domain, 0);
    const auto frs = world.random_feedback(3000, 9);
    for (const Method method :
         {Method::direct, Method::generalised, Method::oracle, Method::robust}) {
        const bool oracle = method == Method::oracle;
        const RuleBase start = oracle ? true_important_attributes(world.users, schema) : RuleBase{};
        auto make = [&](const RuleBase& from) {
            return oracle ? make_oracle(schema, from)
                          : make_learner(*algorithm_of(method), schema, from);
        };
        auto whole = make(start);
        for (const auto& f : frs)
            whole->consume(f);
        const std::string rebuilt = grammar::print_rules(whole->rule_base(), world.domain);
        // Three sittings, each starting from the rule file the previous one wrote.
        std::string file = grammar::print_rules(start, world.domain);
        std::size_t done = 0;
        for (const std::size_t until : {std::size_t{700}, std::size_t{1900}, frs.size()}) {
            const RuleBase read = read_rules(file, world.domain);
            auto part = make(read);
            for (std::size_t i = 0; i < done; ++i)
                part->restore(frs[i]);
            for (std::size_t i = done; i < until; ++i)
                part->consume(frs[i]);
            file = grammar::print_rules(part->rule_base(), world.domain);
            done = until;
        }
        INFO(method_name(method));
        CHECK(file == rebuilt);
        // A learned file is in canonical form: formatting leaves it unchanged.
        CHECK(grammar::print_rules(read_rules(file, world.domain), world.domain) == file);
    }
}

TEST_CASE("the oracle learns one reward per combination of the true important attributes") {
    const ExampleWorld world;
    const Schema schema(world.domain, 0);
    const RuleBase truth = true_important_attributes(world.users, schema);
    const std::string written = grammar::print_rules(truth, world.domain);
    CHECK(written.find("important move_living_room: age, daytime\n") != std::string::npos);
    CHECK(written.find("important set_volume_low: noise\n") != std::string::npos);
    CHECK(written.find("start_projecting") == std::string::npos);
    auto oracle = make_oracle(schema, truth);
    for (const auto& f : world.random_feedback(3000, 4))
        oracle->consume(f);
    std::size_t rewards_of_volume_low = 0;
    for (const auto& s : oracle->rule_base().statements)
        rewards_of_volume_low += s.kind == StatementKind::reward &&
                                 schema.activity().actions[s.action].name == "set_volume_low";
    CHECK(rewards_of_volume_low == 3); // one per noise level
}

TEST_CASE("experts' verdicts: keep-feedback drops the rule, split divides it") {
    const Domain domain = read_domain(shapes);
    const Schema schema(domain, 0);
    const std::size_t pentagon = 0;
    {
        auto direct = make_learner(Algorithm::direct, schema, RuleBase{});
        direct->consume(fr(schema, "draw", {"yes", "red", "yes"}, +1));
        const Verdict keep_feedback{Verdict::Kind::keep_feedback, 0};
        direct->consume(fr(schema, "draw", {"yes", "red", "yes"}, -1), &keep_feedback);
        CHECK(grammar::print_rules(direct->rule_base(), domain) ==
              "rules for show\n\nreward draw when pentagon = yes and colour = red and star = yes "
              "=> -1\n");
        CHECK(direct->take_contradictions().empty());
    }
    {
        const RuleBase initial =
            read_rules("rules for show reward draw when star = yes => +1", domain);
        auto direct = make_learner(Algorithm::direct, schema, initial);
        const Verdict split{Verdict::Kind::split, pentagon};
        direct->consume(fr(schema, "draw", {"no", "blue", "yes"}, -1), &split);
        CHECK(grammar::print_rules(direct->rule_base(), domain) ==
              "rules for show\n\n"
              "reward draw when pentagon = yes and star = yes => +1\n"
              "reward draw when pentagon = no and colour = blue and star = yes => -1\n");
    }
    {
        auto generalised = make_learner(Algorithm::generalised, schema, RuleBase{});
        generalised->consume(fr(schema, "draw", {"yes", "red", "yes"}, +1));
        const Verdict split{Verdict::Kind::split, pentagon};
        generalised->consume(fr(schema, "draw", {"no", "red", "yes"}, -1), &split);
        CHECK(grammar::print_rules(generalised->rule_base(), domain) ==
              "rules for show\n\nimportant draw: pentagon\n\n"
              "reward draw when pentagon = yes => +1\nreward draw when pentagon = no => -1\n");
        // The same situation answered both ways: keep-feedback sets the old answer aside; then
        // every answer left is a no, and the pentagon no longer matters.
        const Verdict keep_feedback{Verdict::Kind::keep_feedback, 0};
        generalised->consume(fr(schema, "draw", {"yes", "red", "yes"}, -1), &keep_feedback);
        CHECK(generalised->take_contradictions().empty());
        CHECK(grammar::print_rules(generalised->rule_base(), domain) ==
              "rules for show\n\nreward draw => -1\n");
    }
}

TEST_CASE("robust: exactly the true important attributes from noise-free feedback") {
    const ExampleWorld world;
    const Schema schema(world.domain, 0);
    const RuleBase truth = true_important_attributes(world.users, schema);
    for (const std::uint64_t seed : {5, 6}) {
        auto learner = make_learner(Algorithm::robust, schema, RuleBase{});
        for (const auto& f : world.random_feedback(4000, seed))
            learner->consume(f);
        std::vector<Statement> important;
        const RuleBase learned = learner->rule_base();
        for (const auto& s : learned.statements)
            if (s.kind == StatementKind::important) important.push_back(s);
        INFO(grammar::print_rules(learned, world.domain));
        CHECK(important == truth.statements);
        std::size_t wrong = 0;
        for (const auto& probe : world.random_feedback(2000, 77 + seed))
            wrong += (decided(learned, probe.action, probe.situation) > 0) !=
                     world.liked(probe.action, probe.situation);
        CHECK(wrong == 0);
    }
}

TEST_CASE("robust: a single wrong answer never changes what a hundred consistent ones support") {
    const Domain domain = read_domain(shapes);
    const Schema schema(domain, 0);
    auto learner = make_learner(Algorithm::robust, schema, RuleBase{});
    // Liked exactly with a pentagon, fifty times each way, over every colour and star.
    const char* pentagon[] = {"yes", "no"};
    const char* colour[] = {"red", "blue"};
    const char* star[] = {"yes", "no"};
    for (int k = 0; k < 100; ++k)
        learner->consume(fr(schema, "draw",
                            {pentagon[k % 2], colour[(k / 2) % 2], star[(k / 4) % 2]},
                            k % 2 == 0 ? +1 : -1));
    CHECK(grammar::print_rules(learner->rule_base(), domain) ==
          "rules for show\n\nimportant draw: pentagon\n\n"
          "reward draw when pentagon = yes => +0.998\nreward draw when pentagon = no => -0.998\n");
    learner->consume(fr(schema, "draw", {"yes", "red", "yes"}, -1)); // the wrong answer
    const RuleBase after = learner->rule_base();
    REQUIRE(after.statements.size() == 3);
    CHECK(after.statements[0].kind == StatementKind::important);
    CHECK(after.statements[0].attributes ==
          std::vector<std::size_t>{0});     // still the pentagon alone
    CHECK(after.statements[1].value > 0.9); // still liked with one
    CHECK(after.statements[2].value < -0.9);
}

TEST_CASE("robust: an unseen combination is expected as often liked as the seen ones were") {
    const Domain domain = read_domain(R"(
profile { size: s | m | l | xl  colour: red | blue }
feedback { good = +1  bad = -1 }
activity show { phase pick: draw | paint }
)");
    const Schema schema(domain, 0);
    auto learner = make_learner(Algorithm::robust, schema, RuleBase{});
    // draw is liked in sizes s, m and l, paint only in s; nobody has answered for xl.
    const char* sizes[] = {"s", "m", "l"};
    const char* colours[] = {"red", "blue"};
    for (int k = 0; k < 60; ++k) {
        const std::string size = sizes[k % 3], colour = colours[(k / 3) % 2];
        learner->consume(fr(schema, "draw", {size, colour}, +1));
        learner->consume(fr(schema, "paint", {size, colour}, size == "s" ? +1 : -1));
    }
    const RuleBase learned = learner->rule_base();
    INFO(grammar::print_rules(learned, domain));
    const auto draw = *schema.activity().action_index("draw");
    const auto paint = *schema.activity().action_index("paint");
    const Situation xl = {3, 0};
    const double draw_xl = decided(learned, draw, xl), paint_xl = decided(learned, paint, xl);
    CHECK(draw_xl > 0);  // liked in 3 of 3 sizes seen
    CHECK(paint_xl < 0); // in 1 of 3
    // Below what the evidence supports, either way.
    CHECK(draw_xl < decided(learned, draw, Situation{0, 0}));
    CHECK(paint_xl > decided(learned, paint, Situation{1, 0}));
    // Once every combination is seen, no rule for the unseen is left.
    for (const char* colour : colours) {
        learner->consume(fr(schema, "draw", {"xl", colour}, +1));
        learner->consume(fr(schema, "paint", {"xl", colour}, -1));
    }
    for (const auto& s : learner->rule_base().statements)
        CHECK(s.condition != Condition::any(schema));
}

TEST_CASE("robust: a phase's answers tell whether a new combination's liked action was liked "
          "before") {
    const Domain domain = read_domain(R"(
profile { cell: c0 | c1 | c2 | c3 | c4 | c5 | c6 | c7  colour: red | blue }
feedback { good = +1  bad = -1 }
activity show { phase pick: draw | paint | sing | dance }
)");
    const Schema schema(domain, 0);
    const auto draw = *schema.activity().action_index("draw");
    const auto paint = *schema.activity().action_index("paint");
    const auto sing = *schema.activity().action_index("sing");
    const auto dance = *schema.activity().action_index("dance");
    const Situation unseen = {7, 0};
    {
        // draw liked in four combinations, nothing else asked: a new combination's liked action
        // is likelier draw than any never tried, which fall below an even chance.
        auto learner = make_learner(Algorithm::robust, schema, RuleBase{});
        for (const char* cell : {"c0", "c1", "c2", "c3"})
            learner->consume(fr(schema, "draw", {cell, "red"}, +1));
        const RuleBase learned = learner->rule_base();
        INFO(grammar::print_rules(learned, domain));
        for (const auto other : {paint, sing, dance}) {
            CHECK(decided(learned, other, unseen) < 0);
            CHECK(decided(learned, other, unseen) < decided(learned, draw, unseen));
        }
    }
    {
        // Each combination answered had another liked action: the answers say a new one's is
        // likely one never liked yet, so dance, never asked, comes first there, ahead of sing,
        // liked in the one combination it was asked in.
        auto learner = make_learner(Algorithm::robust, schema, RuleBase{});
        learner->consume(fr(schema, "draw", {"c0", "red"}, +1));
        learner->consume(fr(schema, "paint", {"c0", "red"}, -1));
        learner->consume(fr(schema, "draw", {"c1", "red"}, -1));
        learner->consume(fr(schema, "paint", {"c1", "red"}, +1));
        learner->consume(fr(schema, "draw", {"c2", "red"}, -1));
        learner->consume(fr(schema, "paint", {"c2", "red"}, -1));
        learner->consume(fr(schema, "sing", {"c2", "red"}, +1));
        const RuleBase learned = learner->rule_base();
        INFO(grammar::print_rules(learned, domain));
        for (const auto other : {draw, paint, sing})
            CHECK(decided(learned, dance, unseen) > decided(learned, other, unseen));
        CHECK(decided(learned, dance, unseen) > 0);
    }
}

TEST_CASE("robust: a yes tells about the phase's other actions where the answers show one liked "
          "action per situation") {
    const Domain domain = read_domain(R"(
profile { cell: c0 | c1 | c2 | c3 | c4 | c5 | c6  colour: red | blue }
feedback { good = +1  bad = -1 }
activity show { phase pick: draw | paint | sing }
)");
    const Schema schema(domain, 0);
    const auto draw = *schema.activity().action_index("draw");
    const auto paint = *schema.activity().action_index("paint");
    const char* const actions[] = {"draw", "paint", "sing"};
    // In c0 to c5 one action is tried, disliked, and the next liked; in c6 sing is liked and
    // nothing else was asked.
    auto answers = [&](bool two_liked) {
        std::vector<FeedbackReward> out;
        for (int c = 0; c < 6; ++c) {
            const std::string cell = "c" + std::to_string(c);
            const std::string tried = actions[c % 3], liked = actions[(c + 1) % 3];
            for (const char* colour : {"red", "blue"}) {
                out.push_back(fr(schema, tried, {cell, colour}, two_liked ? +1 : -1));
                out.push_back(fr(schema, liked, {cell, colour}, +1));
            }
        }
        out.push_back(fr(schema, "sing", {"c6", "red"}, +1));
        return out;
    };
    const Situation c6 = {6, 0};
    auto learned = [&](bool two_liked) {
        auto learner = make_learner(Algorithm::robust, schema, RuleBase{});
        for (const auto& f : answers(two_liked))
            learner->consume(f);
        return learner->rule_base();
    };
    {
        // Where another action was liked, the one tried first never was: sing's yes in c6 is
        // close to a no for draw and paint there, which nobody asked in c6.
        const RuleBase rules = learned(false);
        INFO(grammar::print_rules(rules, domain));
        for (const auto other : {draw, paint})
            CHECK(decided(rules, other, c6) < -0.8);
    }
    {
        // The same, but each situation liked both actions asked: a yes infers nothing about the
        // others, which stay liked everywhere, as all their answers say.
        const RuleBase rules = learned(true);
        INFO(grammar::print_rules(rules, domain));
        for (const auto other : {draw, paint})
            CHECK(decided(rules, other, c6) > 0.9);
    }
    {
        // The inference does not depend on the order of the answers.
        auto backwards = answers(false);
        std::reverse(backwards.begin(), backwards.end());
        auto learner = make_learner(Algorithm::robust, schema, RuleBase{});
        for (const auto& f : backwards)
            learner->consume(f);
        CHECK(grammar::print_rules(learner->rule_base(), domain) ==
              grammar::print_rules(learned(false), domain));
    }
}

TEST_CASE("robust: where the evidence is divided between sets, their average decides") {
    const Domain domain = read_domain(R"(
profile { a: a0 | a1  b: b0 | b1  c: c0 | c1  d: d0 | d1 }
feedback { good = +1  bad = -1 }
activity show { phase pick: draw }
)");
    const Schema schema(domain, 0);
    auto learner = make_learner(Algorithm::robust, schema, RuleBase{});
    // Liked where a = a0 and b = b0, disliked where a = a1 and b = b1: a alone or b alone
    // explains it equally well, and nobody has answered where they disagree.
    learner->consume(fr(schema, "draw", {"a0", "b0", "c0", "d0"}, +1));
    learner->consume(fr(schema, "draw", {"a0", "b0", "c1", "d1"}, +1));
    learner->consume(fr(schema, "draw", {"a1", "b1", "c0", "d1"}, -1));
    learner->consume(fr(schema, "draw", {"a1", "b1", "c1", "d0"}, -1));
    const RuleBase learned = learner->rule_base();
    INFO(grammar::print_rules(learned, domain));
    REQUIRE(learned.statements[0].kind == StatementKind::important);
    CHECK(learned.statements[0].attributes == std::vector<std::size_t>{0}); // a, the first
    CHECK(decided(learned, 0, {0, 0, 1, 0}) > 0.5);                         // both sets say yes
    CHECK(decided(learned, 0, {1, 1, 0, 0}) < -0.5);                        // both say no
    // Where a and b disagree, the heaviest set alone would stake all on a.
    for (const Situation& split : {Situation{0, 1, 0, 0}, Situation{1, 0, 1, 1}}) {
        CHECK(decided(learned, 0, split) > -0.5);
        CHECK(decided(learned, 0, split) < 0.5);
    }
    // Once the answers tell a from b, one reward per value of a is left.
    for (int k = 0; k < 8; ++k) {
        learner->consume(fr(schema, "draw", {"a0", "b1", k % 2 ? "c0" : "c1", "d0"}, +1));
        learner->consume(fr(schema, "draw", {"a1", "b0", "c1", k % 2 ? "d1" : "d0"}, -1));
    }
    CHECK(grammar::print_rules(learner->rule_base(), domain) ==
          "rules for show\n\nimportant draw: a\n\n"
          "reward draw when a = a0 => +0.9901\nreward draw when a = a1 => -0.9901\n");
}

TEST_CASE("learned dynamics: counts after accepted actions, a minimum count and a prior") {
    const Domain domain =
        read_domain("feedback { yes = +1 no = -1 }\nactivity a {\n"
                    "  context { noise: quiet | loud }\n  phase room: kitchen | lounge\n}\n");
    const Schema schema(domain, 0);
    DynamicsCounts counts(schema);
    auto trace = [&](const char* action, const char* answer, const char* after) {
        Trace t;
        t.id = "t";
        t.user = "u";
        t.activity = "a";
        Obsel env{ObselKind::env, "", "", "", "", {{"noise", "quiet"}}, {}, {}};
        Obsel robot{ObselKind::robot, "", "", action, "", {}, {}, {}};
        Obsel user{ObselKind::user, "", "", "", answer, {}, {}, {}};
        t.obsels = {env, robot, user};
        if (after) t.obsels.push_back({ObselKind::env, "", "", "", "", {{"noise", after}}, {}, {}});
        return t;
    };
    for (int k = 0; k < 7; ++k)
        counts.add(trace("kitchen", "yes", "loud"));
    counts.add(trace("kitchen", "yes", nullptr)); // stayed quiet once
    counts.add(trace("kitchen", "no", "loud"));   // refused: not carried out, not counted
    for (int k = 0; k < 3; ++k)
        counts.add(trace("lounge", "yes", "loud")); // too few to say
    const RuleBase learned = counts.statements({});
    // 7 loud and 1 quiet of 8, with a pseudo-count of 1 each: 8/10 and 2/10.
    CHECK(grammar::print_rules(learned, domain) ==
          "rules for a\n\nafter kitchen when noise = quiet: noise = quiet 0.2 | loud 0.8\n");
    DynamicsOptions strict;
    strict.min_count = 20;
    CHECK(counts.statements(strict).statements.empty());
}

TEST_CASE("learned dynamics: rounding never leaves a negative probability for the last value") {
    const Domain domain =
        read_domain("feedback { yes = +1 no = -1 }\nactivity a {\n"
                    "  context { noise: a | b | c | d }\n  phase room: kitchen | lounge\n}\n");
    const Schema schema(domain, 0);
    DynamicsCounts counts(schema);
    auto trace = [&](const char* after) {
        Trace t;
        t.id = "t";
        t.user = "u";
        t.activity = "a";
        t.obsels = {{ObselKind::env, "", "", "", "", {{"noise", "a"}}, {}, {}},
                    {ObselKind::robot, "", "", "kitchen", "", {}, {}, {}},
                    {ObselKind::user, "", "", "", "yes", {}, {}, {}}};
        if (after) t.obsels.push_back({ObselKind::env, "", "", "", "", {{"noise", after}}, {}, {}});
        return t;
    };
    counts.add(trace(nullptr)); // stayed a
    counts.add(trace("b"));
    for (int k = 0; k < 240; ++k)
        counts.add(trace("c"));
    // With a prior of 0.1, a b and c round up to 0.005, 0.005 and 0.991: 1.001 already, which
    // left -0.001 for d. Now c takes only what is left and d gets 0.
    DynamicsOptions small_prior;
    small_prior.prior = 0.1;
    const std::string printed = grammar::print_rules(counts.statements(small_prior), domain);
    CHECK(printed == "rules for a\n\nafter kitchen when noise = a: noise = a 0.005 | b 0.005 | c "
                     "0.99 | d 0\n");
    read_rules(printed, domain); // what check does: it must read back
}

TEST_CASE("robust: a domain or feedback past the memory bound is refused, not swallowed") {
    // 300 attributes: 4,500,251 candidate sets; their tables alone pass 1 GiB for 3 actions,
    // refused before one is made.
    std::string wide = "profile {\n";
    for (int i = 0; i < 300; ++i)
        wide += "  a" + std::to_string(i) + ": x | y\n";
    wide += "}\nfeedback { yes = +1 no = -1 }\nactivity chat { phase p: wave | nod | smile }\n";
    const Domain domain = read_domain(wide);
    const Schema schema(domain, 0);
    CHECK(robust_candidate_sets(300) == 4'500'251);
    CHECK(robust_candidate_sets(5) == 26); // 1 + 5 + 10 + 10
    CHECK(robust_table_bytes(300, 3) > robust_memory_limit);
    CHECK_THROWS_WITH_AS(make_learner(Algorithm::robust, schema, RuleBase{}),
                         "the robust learner would need 1.41 GiB for activity 'chat': 4,500,251 "
                         "candidate sets of at most three of its 300 attributes, for each of its 3 "
                         "actions; the limit is 1 GiB (use another algorithm, or fewer attributes)",
                         LearnerLimitError);
    CHECK_NOTHROW(make_learner(Algorithm::generalised, schema, RuleBase{}));

    // The counts: under a bound of 512 KiB, the example world's tables fit, and feedback is
    // learned from until the next answer could pass the bound.
    const ExampleWorld world;
    const Schema example(world.domain, 0);
    const std::size_t limit = std::size_t{512} << 10;
    auto learner = make_robust_learner(example, RuleBase{}, limit);
    std::size_t fed = 0;
    bool refused = false;
    for (const auto& f : world.random_feedback(100000, 3)) {
        try {
            learner->consume(f);
            ++fed;
        } catch (const LearnerLimitError& e) {
            refused = true;
            CHECK(std::string(e.what()).starts_with(
                "the robust learner's counts for activity 'video_projection' would pass the "
                "limit of 0.5 MiB after " +
                std::to_string(fed) + " feedback rewards ("));
            break;
        }
    }
    CHECK(refused);
    CHECK(fed > 100);
    // Below the bound, nothing changes: the same answers without a bound learn the same.
    auto unbounded = make_learner(Algorithm::robust, example, RuleBase{});
    const auto answers = world.random_feedback(100000, 3);
    for (std::size_t i = 0; i < fed; ++i)
        unbounded->consume(answers[i]);
    CHECK(grammar::print_rules(learner->rule_base(), world.domain) ==
          grammar::print_rules(unbounded->rule_base(), world.domain));
}

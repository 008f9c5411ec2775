// The public robot API (robot/include/rapport/robot.hpp): loading, interactions, storing,
// learning; every failure as a diagnostic, never an exception.
#include "rapport/robot.hpp"

#include "engine/planner.hpp"
#include "grammar/reader.hpp"
#include "kb/knowledge_base.hpp"

#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <unistd.h>

using namespace rapport::robot;
namespace fs = std::filesystem;

namespace {

// A scratch folder removed at the end of the test.
struct Scratch {
    fs::path dir = fs::temp_directory_path() / ("rapport-robot-" + std::to_string(::getpid()) +
                                                "-" + std::to_string(counter++));
    Scratch() { fs::create_directories(dir); }
    ~Scratch() { fs::remove_all(dir); }
    std::string file(const std::string& name) const { return (dir / name).string(); }
    std::string write(const std::string& name, const std::string& text) const {
        std::ofstream(file(name)) << text;
        return file(name);
    }
    static inline int counter = 0;
};

// kitchen pays a little now but makes the room loud; comedy is liked in quiet, drama in loud.
// Planned from phase 0 in quiet, the robot goes to the kitchen and expects drama next.
const char* const domain_text = R"(profile { age: child | adult }
feedback { yes = +1  no = -1 }
activity watch {
    context { noise: quiet | loud }
    phase room: kitchen | lounge
    phase film: comedy | drama | news
    after kitchen: noise = loud
}
)";
const char* const rules_text = R"(rules for watch
reward kitchen => +0.5
reward comedy when noise = quiet => +1
reward drama when noise = loud => +1
)";

// Some error says `text` (in its file name or its message).
bool mentions(const Diagnostics& diagnostics, const std::string& text) {
    for (const auto& d : diagnostics)
        if (d.severity == Severity::error && d.rendered.find(text) != std::string::npos)
            return true;
    return false;
}

struct World {
    Scratch scratch;
    std::string domain = scratch.write("watch.domain", domain_text);
    std::string rules = scratch.write("house.rules", rules_text);
    Setup setup(Learning learning = Learning::after_each_interaction) const {
        Setup s;
        s.domain = domain;
        s.rules = {rules};
        s.knowledge_base = scratch.file("robot.db");
        s.learned_rules = scratch.file("learned.rules");
        s.algorithm = "direct";
        s.learning = learning;
        return s;
    }
};

// A start with the fields these tests give (Start has more, left empty).
Start start_of(const std::string& user, Values profile, Values context) {
    Start start;
    start.user = user;
    start.profile = std::move(profile);
    start.context = std::move(context);
    return start;
}

const Start ann = start_of("ann", {{"age", "adult"}}, {{"noise", "quiet"}});

} // namespace

TEST_CASE("a missing or wrong file is a diagnostic, not an exception") {
    World w;
    Diagnostics d;
    Setup setup = w.setup();
    setup.rules.push_back(w.scratch.file("missing.rules"));
    CHECK_FALSE(Robot::load(setup, d));
    REQUIRE(d.size() == 1);
    CHECK(d[0].file == w.scratch.file("missing.rules"));
    CHECK(d[0].rendered ==
          w.scratch.file("missing.rules") + ": error: cannot open: No such file or directory\n");

    d.clear();
    setup = w.setup();
    setup.domain = w.scratch.file("missing.domain");
    CHECK_FALSE(Robot::load(setup, d));
    CHECK(mentions(d, "missing.domain"));

    // A rule file with an error: file, line and column, and the GNU text.
    d.clear();
    setup = w.setup();
    setup.rules = {
        w.scratch.write("bad.rules", "rules for watch\nreward comedy when age = old => +1\n")};
    CHECK_FALSE(Robot::load(setup, d));
    REQUIRE(d.size() >= 1);
    CHECK(d[0].line == 2);
    CHECK(d[0].column > 0);
    CHECK(d[0].rendered.rfind(d[0].file + ":2:", 0) == 0);

    // A knowledge base in a missing folder: the database's failure, as a diagnostic.
    d.clear();
    setup = w.setup();
    setup.knowledge_base = w.scratch.file("no/such/folder/robot.db");
    CHECK_FALSE(Robot::load(setup, d));
    CHECK(has_errors(d));

    d.clear();
    setup = w.setup();
    setup.algorithm = "oracle";
    CHECK_FALSE(Robot::load(setup, d));
    CHECK(mentions(d, "unknown learning algorithm 'oracle'"));

    d.clear();
    setup = w.setup();
    setup.knowledge_base.clear();
    CHECK_FALSE(Robot::load(setup, d));
    CHECK(mentions(d, "needs a knowledge base"));

    d.clear();
    setup = w.setup();
    setup.rules = {w.rules, w.rules};
    setup.learned_rules = w.rules;
    CHECK_FALSE(Robot::load(setup, d));
    CHECK(mentions(d, "as the learned one"));

    // A learned file of another learner than Setup::algorithm: refused at load, since every
    // learn would refuse it; without Setup::algorithm the file's learner goes on.
    d.clear();
    setup = w.setup();
    w.scratch.write("learned.rules", "rules for watch\nlearned by robust\n");
    CHECK_FALSE(Robot::load(setup, d));
    CHECK(mentions(d, "was learned by robust, not direct"));
    d.clear();
    setup.algorithm.clear();
    CHECK(Robot::load(setup, d));
    CHECK_FALSE(has_errors(d));
}

TEST_CASE("wrong names are errors returned, with what was meant") {
    World w;
    Diagnostics d;
    auto robot = Robot::load(w.setup(), d);
    REQUIRE(robot);
    CHECK(d.empty());
    CHECK(robot->activity() == "watch");
    CHECK(robot->phases() == std::vector<std::string>{"room", "film"});

    CHECK_FALSE(robot->start(start_of("ann", {{"age", "adult"}}, {{"nois", "quiet"}}), d));
    CHECK(
        mentions(d, "unknown context attribute 'nois' of activity 'watch'; did you mean 'noise'?"));
    d.clear();
    CHECK_FALSE(robot->start(start_of("ann", {{"age", "adlt"}}, {{"noise", "quiet"}}), d));
    CHECK(mentions(d, "unknown value 'adlt' for attribute 'age'; did you mean 'adult'?"));
    d.clear();
    CHECK_FALSE(robot->start(start_of("ann", {{"age", "adult"}}, {}), d));
    CHECK(mentions(d, "no value for noise"));
    d.clear();
    CHECK_FALSE(robot->start(start_of("ann", {{"noise", "quiet"}}, {{"noise", "quiet"}}), d));
    CHECK(mentions(d, "'noise' is a context attribute"));
    d.clear();
    auto talk = robot->start(ann, d);
    REQUIRE(talk);
    CHECK_FALSE(talk->decide("films", d));
    CHECK(mentions(d, "unknown phase 'films' of activity 'watch'; did you mean 'film'?"));
    d.clear();
    CHECK_FALSE(talk->answer("yes", d));
    CHECK(mentions(d, "feedback with no robot action before it"));
    d.clear();
    CHECK_FALSE(talk->act("comdy", d));
    CHECK(mentions(d, "did you mean 'comedy'?"));
    d.clear();
    REQUIRE(talk->act("comedy", d));
    CHECK_FALSE(talk->answer("maybe", d));
    CHECK(mentions(d, "unknown feedback 'maybe'"));
    d.clear();
    CHECK_FALSE(talk->observe({{"noise", "deafening"}}, d));
    CHECK(mentions(d, "unknown value 'deafening' for attribute 'noise'"));
    d.clear();
    CHECK_FALSE(talk->observe({{"age", "child"}}, d));
    CHECK(mentions(d, "'age' is a profile attribute"));
    CHECK(talk->context() == Values{{"noise", "quiet"}});
}

TEST_CASE("decide plans the given phase in the current context") {
    World w;
    Diagnostics d;
    auto robot = Robot::load(w.setup(), d);
    REQUIRE(robot);
    auto talk = robot->start(ann, d);
    REQUIRE(talk);

    // What planning from phase 0 predicts: the kitchen, then a loud room, so drama.
    rapport::Diagnostics rd;
    const auto domain = rapport::grammar::read_domain({"watch.domain", domain_text}, rd);
    const auto rules = rapport::grammar::read_rules({"house.rules", rules_text}, *domain, rd);
    REQUIRE(rules);
    const rapport::Schema schema(*domain, 0);
    const auto plan = rapport::engine::plan_situation(
        schema, *rules, {1, 0}, rapport::engine::Combine::most_specific, 0.95);
    REQUIRE(plan.phases[1].best == std::vector<std::size_t>{3}); // drama

    // Asked for the film in the quiet room it is in: comedy.
    const auto film = talk->decide("film", d);
    REQUIRE(film);
    CHECK(film->phase == "film");
    CHECK(film->action == "comedy");
    CHECK(film->ties == std::vector<std::string>{"comedy"});
    CHECK(film->reward == 1);
    CHECK(film->value == 1);
    CHECK(film->rule == "reward comedy when noise = quiet => +1");
    REQUIRE(film->alternatives.size() == 2);
    CHECK(film->alternatives[0].action == "drama");
    CHECK(film->alternatives[0].reward == 0);
    CHECK(film->alternatives[0].rule == "no rule matched: the default reward 0");
    CHECK(film->alternatives[1].action == "news");

    // Phase 0: the kitchen, valued with the loud room it leads to.
    const auto room = talk->decide("room", d);
    REQUIRE(room);
    CHECK(room->action == "kitchen");
    CHECK(room->value == doctest::Approx(0.5 + 0.95 * 1));
    CHECK(room->alternatives[0].value == doctest::Approx(0.95));

    // The room got loud: now drama.
    REQUIRE(talk->observe({{"noise", "loud"}}, d));
    CHECK(talk->decide("film", d)->action == "drama");
    CHECK(d.empty());
}

TEST_CASE("a user's own rules decide for that user; every other user gets the group's") {
    World w;
    w.scratch.write("bob.rules", "rules for watch\n"
                                 "reward news for user bob when noise = quiet => +1\n"
                                 "forbid comedy for user bob\n");
    Setup setup = w.setup();
    setup.rules.push_back(w.scratch.file("bob.rules"));
    Diagnostics d;
    auto robot = Robot::load(setup, d);
    REQUIRE(robot);
    const Values quiet{{"noise", "quiet"}};
    // Decided twice each, so that a plan kept for one user is never served to the other.
    for (int round = 0; round < 2; ++round) {
        auto bob = robot->start(start_of("bob", {{"age", "adult"}}, quiet), d);
        REQUIRE(bob);
        const auto bobs = bob->decide("film", d);
        REQUIRE(bobs);
        CHECK(bobs->action == "news");
        CHECK(bobs->rule == "reward news for user bob when noise = quiet => +1");
        for (const auto& o : bobs->alternatives)
            CHECK(o.action != "comedy"); // forbidden for bob
        auto carol = robot->start(start_of("carol", {{"age", "adult"}}, quiet), d);
        REQUIRE(carol);
        const auto carols = carol->decide("film", d);
        REQUIRE(carols);
        CHECK(carols->action == "comedy");
        CHECK(carols->rule == "reward comedy when noise = quiet => +1");
    }
    CHECK(d.empty());
}

TEST_CASE("actions refused in this interaction are left out") {
    World w;
    Diagnostics d;
    auto robot = Robot::load(w.setup(Learning::on_demand), d);
    REQUIRE(robot);
    auto talk = robot->start(ann, d);
    REQUIRE(talk);
    const auto first = talk->decide("film", d);
    REQUIRE(talk->accept(*first, d));
    REQUIRE(talk->answer("no", d));
    const auto second = talk->decide("film", d);
    REQUIRE(second);
    CHECK(second->action == "drama");
    CHECK(second->ties == std::vector<std::string>{"drama", "news"});
    REQUIRE(second->alternatives.size() == 1);
    CHECK(second->alternatives[0].action == "news");
    // A yes refuses nothing.
    REQUIRE(talk->accept(*second, d));
    REQUIRE(talk->answer("yes", d));
    CHECK(talk->decide("film", d)->action == "drama");
    // Everything refused: no action, and nothing to accept.
    REQUIRE(talk->act("drama", d));
    REQUIRE(talk->answer("no", d));
    REQUIRE(talk->act("news", d));
    REQUIRE(talk->answer("no", d));
    const auto none = talk->decide("film", d);
    REQUIRE(none);
    CHECK(none->action.empty());
    CHECK(none->ties.empty());
    CHECK(none->alternatives.empty());
    CHECK(d.empty());
    CHECK_FALSE(talk->accept(*none, d));
    CHECK(mentions(d, "no action to accept"));
    // Another interaction starts afresh; other phases were never concerned.
    d.clear();
    CHECK(talk->decide("room", d)->action == "kitchen");
    auto again = robot->start(ann, d);
    CHECK(again->decide("film", d)->action == "comedy");
}

TEST_CASE("end stores the interaction as one trace") {
    World w;
    Diagnostics d;
    auto robot = Robot::load(w.setup(Learning::on_demand), d);
    REQUIRE(robot);
    auto talk = robot->start(ann, d);
    REQUIRE(talk);
    REQUIRE(talk->accept(*talk->decide("room", d), d));
    REQUIRE(talk->answer("yes", d));
    REQUIRE(talk->observe({{"noise", "loud"}}, d));
    REQUIRE(talk->act("comedy", d));
    REQUIRE(talk->answer("no", d));
    const auto ended = talk->end(d);
    REQUIRE(ended);
    CHECK(d.empty());
    CHECK(ended->feedback_rewards == 2);
    CHECK_FALSE(ended->learned); // on demand
    CHECK(ended->trace.rfind("ann@", 0) == 0);
    // The interaction is over.
    CHECK_FALSE(talk->decide("film", d));
    CHECK(mentions(d, "has ended"));
    CHECK_FALSE(talk->end(d));

    rapport::kb::KnowledgeBase kb(w.scratch.file("robot.db"), rapport::kb::OpenMode::read_only);
    std::vector<rapport::Trace> traces;
    kb.for_each_trace([&](const rapport::Trace& t) { traces.push_back(t); });
    REQUIRE(traces.size() == 1);
    const rapport::Trace& t = traces[0];
    CHECK(t.id == ended->trace);
    CHECK(t.user == "ann");
    CHECK(t.activity == "watch");
    CHECK(t.profile == std::vector<std::pair<std::string, std::string>>{{"age", "adult"}});
    REQUIRE(t.obsels.size() == 6);
    using rapport::ObselKind;
    CHECK(t.obsels[0].kind == ObselKind::env);
    CHECK(t.obsels[0].attrs ==
          std::vector<std::pair<std::string, std::string>>{{"noise", "quiet"}});
    CHECK(t.obsels[1].action == "kitchen");
    CHECK(t.obsels[2].feedback == "yes");
    CHECK(t.obsels[3].attrs == std::vector<std::pair<std::string, std::string>>{{"noise", "loud"}});
    CHECK(t.obsels[4].action == "comedy");
    CHECK(t.obsels[5].feedback == "no");
    for (const auto& o : t.obsels)
        CHECK(!o.at.empty());
    CHECK(kb.last_feedback_reward_id() == 2);
    // The learned rule file is the learner's: not there until it learns.
    CHECK_FALSE(fs::exists(w.scratch.file("learned.rules")));
}

TEST_CASE("learning after each interaction, or on demand") {
    World w;
    auto refuse_comedy = [](Robot& robot, Diagnostics& d) {
        auto talk = robot.start(ann, d);
        REQUIRE(talk);
        REQUIRE(talk->act("comedy", d));
        REQUIRE(talk->answer("no", d));
        return talk->end(d);
    };
    const std::string learned_comedy = "reward comedy when age = adult and noise = quiet => -1";

    SUBCASE("after each interaction") {
        Diagnostics d;
        auto robot = Robot::load(w.setup(), d);
        REQUIRE(robot);
        const auto ended = refuse_comedy(*robot, d);
        REQUIRE(ended);
        CHECK(d.empty());
        REQUIRE(ended->learned);
        CHECK(ended->learned->algorithm == "direct");
        CHECK(ended->learned->consumed == 1);
        CHECK(ended->learned->written);
        CHECK(ended->learned->changes == std::vector<std::string>{"added: " + learned_comedy});
        // Replanned: the learned rule, more specific than the hand-written one, decides.
        auto next = robot->start(ann, d);
        const auto film = next->decide("film", d);
        CHECK(film->action == "drama");
        bool shown = false;
        for (const auto& o : film->alternatives)
            if (o.action == "comedy") shown = o.reward == -1 && o.rule == learned_comedy;
        CHECK(shown);
        // Nothing new to learn.
        const auto again = robot->learn(d);
        REQUIRE(again);
        CHECK(again->consumed == 0);
        CHECK_FALSE(again->written);
    }
    SUBCASE("on demand") {
        Diagnostics d;
        auto robot = Robot::load(w.setup(Learning::on_demand), d);
        REQUIRE(robot);
        const auto ended = refuse_comedy(*robot, d);
        REQUIRE(ended);
        CHECK_FALSE(ended->learned);
        CHECK_FALSE(fs::exists(w.scratch.file("learned.rules")));
        CHECK(robot->start(ann, d)->decide("film", d)->action == "comedy");
        const auto learned = robot->learn(d);
        REQUIRE(learned);
        CHECK(learned->consumed == 1);
        CHECK(fs::exists(w.scratch.file("learned.rules")));
        CHECK(robot->start(ann, d)->decide("film", d)->action == "drama");
        CHECK(d.empty());
        // A robot loaded afresh reads what was learned.
        auto reloaded = Robot::load(w.setup(Learning::on_demand), d);
        REQUIRE(reloaded);
        CHECK(reloaded->start(ann, d)->decide("film", d)->action == "drama");
    }
    SUBCASE("without a learned rule file the robot only stores") {
        Diagnostics d;
        Setup setup = w.setup();
        setup.learned_rules.clear();
        auto robot = Robot::load(setup, d);
        REQUIRE(robot);
        const auto ended = refuse_comedy(*robot, d);
        REQUIRE(ended);
        CHECK_FALSE(ended->learned);
        CHECK_FALSE(robot->learn(d));
        CHECK(mentions(d, "no learned rule file"));
    }
    SUBCASE("a learned rule file broken by hand: the learn fails, the trace is kept") {
        Diagnostics d;
        auto robot = Robot::load(w.setup(), d);
        REQUIRE(robot);
        w.scratch.write("learned.rules", "rules for watch\nreward comdy => -1\n");
        const auto ended = refuse_comedy(*robot, d);
        REQUIRE(ended);
        CHECK_FALSE(ended->learned);
        CHECK(has_errors(d));
        CHECK(d[0].file.find("learned.rules") != std::string::npos);
        CHECK(d[0].line == 2);
    }
}

TEST_CASE("a profile value left out is unknown: decide weighs its values by what the knowledge "
          "base inferred, uniformly when nothing was") {
    World w;
    // comedy suits children only; news is a little better for adults.
    const std::string by_age = w.scratch.write("age.rules", R"(rules for watch
reward comedy when age = child => +1
reward comedy when age = adult => -1
reward news when age = adult => +0.5
reward news when age = child => -0.2
)");
    Setup setup = w.setup(Learning::on_demand);
    setup.rules = {by_age};
    Diagnostics d;
    auto robot = Robot::load(setup, d);
    REQUIRE(robot);
    auto decide_for = [&](const Values& profile) {
        auto talk = robot->start(start_of("cat", profile, {{"noise", "quiet"}}), d);
        REQUIRE(talk);
        const auto decision = talk->decide("film", d);
        REQUIRE(decision);
        REQUIRE(talk->end(d));
        return *decision;
    };
    // Known: as before.
    CHECK(decide_for({{"age", "child"}}).action == "comedy");
    CHECK(decide_for({{"age", "adult"}}).action == "news");
    // Unknown, nothing inferred: each age one half. comedy's expectation is 0, news' 0.15.
    const Decision uniform = decide_for({});
    CHECK(d.empty());
    CHECK(uniform.action == "news");
    CHECK(uniform.reward == doctest::Approx(0.5 * 0.5 + 0.5 * -0.2));
    REQUIRE(!uniform.alternatives.empty());
    CHECK(uniform.alternatives.front().action == "comedy");
    CHECK(uniform.alternatives.front().reward == doctest::Approx(0));
    // The trace keeps the profile as given: age unknown.
    {
        rapport::kb::KnowledgeBase kb(setup.knowledge_base, rapport::kb::OpenMode::read_write);
        const auto users = kb.users();
        REQUIRE(users.size() == 1);
        CHECK(users[0].profile.empty()); // its latest trace left the age out
        // What profile completion would store: a child, almost surely.
        rapport::kb::Transaction tx(kb.database());
        kb.set_inferred("cat", {{"age", "child", 0.96}, {"age", "adult", 0.04}});
        tx.commit();
    }
    const Decision inferred = decide_for({});
    CHECK(inferred.action == "comedy");
    CHECK(inferred.reward == doctest::Approx(0.96 * 1 + 0.04 * -1));
    // Inferred under a domain that had a value this one lacks: the rest renormalised, and with
    // nothing left, uniform (a decision is never of probability 0 everywhere).
    auto infer = [&](const std::vector<rapport::kb::InferredValue>& values) {
        rapport::kb::KnowledgeBase kb(setup.knowledge_base, rapport::kb::OpenMode::read_write);
        rapport::kb::Transaction tx(kb.database());
        kb.set_inferred("cat", values);
        tx.commit();
    };
    infer({{"age", "teen", 0.5}, {"age", "child", 0.4}, {"age", "adult", 0.1}});
    const Decision renormalised = decide_for({});
    CHECK(renormalised.action == "comedy");
    CHECK(renormalised.reward == doctest::Approx(0.8 * 1 + 0.2 * -1));
    infer({{"age", "teen", 1.0}});
    const Decision nothing_left = decide_for({});
    CHECK(d.empty());
    CHECK(nothing_left.action == "news");
    CHECK(nothing_left.reward == doctest::Approx(0.5 * 0.5 + 0.5 * -0.2));
}

TEST_CASE("with an unknown profile value, each answer of the interaction updates the belief the "
          "next decision weighs, over the user's earlier answers too") {
    World w;
    const std::string by_age = w.scratch.write("age.rules", R"(rules for watch
reward comedy when age = child => +1
reward comedy when age = adult => -1
reward news when age = adult => +0.5
reward news when age = child => -0.2
)");
    Setup setup = w.setup(Learning::on_demand); // nothing inferred in the knowledge base
    setup.rules = {by_age};
    Diagnostics d;
    auto robot = Robot::load(setup, d);
    REQUIRE(robot);
    const Start cat = start_of("cat", {}, {{"noise", "quiet"}});
    {
        auto talk = robot->start(cat, d);
        REQUIRE(talk);
        // Uniform: news expects 0.15, comedy 0.
        const auto first = talk->decide("film", d);
        REQUIRE(first);
        CHECK(first->action == "news");
        REQUIRE(talk->act("news", d));
        REQUIRE(talk->answer("no", d));
        // An adult would have said yes (flip 0.1), a child no (0.9): a child with 0.9.
        const auto second = talk->decide("film", d);
        REQUIRE(second);
        CHECK(second->action == "comedy");
        CHECK(second->reward == doctest::Approx(0.9 * 1 + 0.1 * -1));
        REQUIRE(talk->end(d));
    }
    // The next interaction starts from the knowledge base's inference (none here: uniform), and
    // its first answer is weighed with the one before: child 0.9 * 0.9 against adult 0.1 * 0.1.
    auto talk = robot->start(cat, d);
    REQUIRE(talk);
    const auto first = talk->decide("film", d);
    REQUIRE(first);
    CHECK(first->action == "news");
    REQUIRE(talk->act("comedy", d));
    REQUIRE(talk->answer("yes", d));
    const auto again = talk->decide("film", d);
    REQUIRE(again);
    CHECK(again->action == "comedy");
    const double child = 0.81 / 0.82;
    CHECK(again->reward == doctest::Approx(child * 1 + (1 - child) * -1));
    REQUIRE(talk->end(d));
    CHECK(d.empty());
}

TEST_CASE("with an unknown profile value, of proposals as good as each other the robot makes the "
          "one whose answer tells the value") {
    World w;
    // Under an even belief comedy (no rule: its answer tells nothing) and drama (+1 for a child,
    // -1 for an adult) both expect 0; comedy comes first, so that the order alone would pick it.
    const std::string by_age = w.scratch.write("age.rules", R"(rules for watch
reward drama when age = child => +1
reward drama when age = adult => -1
reward news => -1
)");
    Setup setup = w.setup(Learning::on_demand);
    setup.rules = {by_age};
    Diagnostics d;
    auto robot = Robot::load(setup, d);
    REQUIRE(robot);
    auto talk = robot->start(start_of("cat", {}, {{"noise", "quiet"}}), d);
    REQUIRE(talk);
    const auto first = talk->decide("film", d);
    REQUIRE(first);
    CHECK(first->action == "drama");
    CHECK(first->ties == std::vector<std::string>{"drama"});
    CHECK(first->reward == doctest::Approx(0));
    REQUIRE(!first->alternatives.empty());
    CHECK(first->alternatives.front().action == "comedy");
    CHECK(first->alternatives.front().value == doctest::Approx(first->value));
    REQUIRE(talk->end(d));
    // A known adult: comedy (0) before drama and news (-1), by value alone.
    auto known = robot->start(start_of("dog", {{"age", "adult"}}, {{"noise", "quiet"}}), d);
    REQUIRE(known);
    const auto adult = known->decide("film", d);
    REQUIRE(adult);
    CHECK(adult->action == "comedy");
    REQUIRE(known->end(d));
    CHECK(d.empty());
}

TEST_CASE("a learning step infers the unknown profile values of the users it learned from") {
    World w;
    Diagnostics d;
    auto robot = Robot::load(w.setup(), d);
    REQUIRE(robot);
    auto refuse_comedy = [&](const Start& start) {
        auto talk = robot->start(start, d);
        REQUIRE(talk);
        REQUIRE(talk->act("comedy", d));
        REQUIRE(talk->answer("no", d));
        REQUIRE(talk->end(d));
    };
    refuse_comedy(ann); // learned: reward comedy when age = adult and noise = quiet => -1
    const Start cat = start_of("cat", {}, {{"noise", "quiet"}});
    refuse_comedy(cat);
    CHECK(d.empty());
    // Under the learned rule an adult says no (weight 1 - flip), a child's answer is not
    // predicted (1/2): adult 0.9 / (0.9 + 0.5).
    rapport::kb::KnowledgeBase kb(w.setup().knowledge_base, rapport::kb::OpenMode::read_write);
    const auto inferred = kb.inferred("cat");
    REQUIRE(inferred.size() == 2);
    CHECK(inferred[0].attribute == "age");
    CHECK(inferred[0].value == "adult");
    CHECK(inferred[0].probability == doctest::Approx(0.9 / 1.4));
    CHECK(kb.inferred("ann").empty()); // a whole profile has nothing to infer
    // The next interaction decides by it: comedy expects 0.643 * -1 in quiet, drama 0.
    auto next = robot->start(cat, d);
    REQUIRE(next);
    const auto film = next->decide("film", d);
    REQUIRE(film);
    bool weighed = false;
    for (const auto& o : film->alternatives)
        if (o.action == "comedy") weighed = o.reward == doctest::Approx(-0.9 / 1.4 + 0.5 / 1.4);
    CHECK(weighed);
}

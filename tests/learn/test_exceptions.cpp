// The exception layer (learn/exceptions.hpp) on the example world with a population: one user
// who hates what the group of his profile likes gets a rule of his own, the group's rules stay
// as they are without him, the rule goes when his answers come back in line, an expert's
// exception verdict holds his answers back, and learning in sittings equals one run.
#include "grammar/printer.hpp"
#include "learn/exceptions.hpp"
#include "tests/support/read_models.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <fstream>
#include <random>
#include <sstream>

using namespace rapport;
using namespace rapport::learn;

namespace {

struct World {
    Domain domain;
    RuleBase users;
    World() {
        std::ifstream in(std::string(RAPPORT_SOURCE_DIR) + "/examples/video_projection/" +
                         "video.domain");
        std::stringstream d;
        d << in.rdbuf();
        domain = testing::read_domain(d.str());
        std::ifstream u(std::string(RAPPORT_SOURCE_DIR) + "/examples/video_projection/" +
                        "users.rules");
        std::stringstream r;
        r << u.rdbuf();
        users = testing::read_rules(r.str(), domain);
    }
    const Schema& schema() const {
        static const Schema s(domain, 0);
        return s;
    }
    std::size_t action(const std::string& name) const {
        return *schema().activity().action_index(name);
    }
    bool liked(std::size_t action, const Situation& s) const {
        for (const auto& st : users.statements)
            if (st.kind == StatementKind::like && st.action == action && st.condition.matches(s))
                return true;
        return false;
    }
};

const World& world() {
    static const World w;
    return w;
}

// A population: 40 users with random profiles, u4 an adult man; answers from the example
// world's likes, but u4 (when `exceptional`) says no to propose_sports. The first `warm_up`
// answers come from the others, then everyone's mixed, uniformly.
struct Population {
    std::vector<Situation> profiles;
    Population() {
        std::mt19937_64 rng(5);
        const Schema& schema = world().schema();
        profiles.resize(40, Situation(schema.size(), 0));
        for (auto& p : profiles)
            for (std::size_t i = 0; i < schema.profile_size(); ++i)
                p[i] = static_cast<std::uint8_t>(rng() % schema.cardinality(i));
        profiles[3][*schema.find("age")] = 2;    // adult
        profiles[3][*schema.find("gender")] = 1; // male
    }
    FeedbackReward answer(std::size_t user, std::size_t action, std::mt19937_64& rng,
                          bool exceptional) const {
        const Schema& schema = world().schema();
        FeedbackReward r;
        r.situation = profiles[user];
        for (std::size_t i = schema.profile_size(); i < schema.size(); ++i)
            r.situation[i] = static_cast<std::uint8_t>(rng() % schema.cardinality(i));
        r.action = action;
        r.user = "u" + std::to_string(user + 1);
        bool yes = world().liked(action, r.situation);
        if (exceptional && user == 3 && action == world().action("propose_sports")) yes = false;
        r.value = yes ? 1 : -1;
        r.feedback = yes ? 0 : 1;
        return r;
    }
    // After the warm-up, one answer in 20 is his to sports (he comes often, and is proposed
    // what his group likes).
    std::vector<FeedbackReward> feedback(std::size_t n, std::size_t warm_up, std::uint64_t seed,
                                         bool exceptional) const {
        std::mt19937_64 rng(seed);
        const std::size_t actions = world().schema().activity().actions.size();
        std::vector<FeedbackReward> out;
        for (std::size_t k = 0; k < n; ++k) {
            std::size_t user = rng() % profiles.size();
            std::size_t action = rng() % actions;
            if (k < warm_up) {
                while (user == 3)
                    user = rng() % profiles.size();
            } else if (rng() % 20 == 0) {
                user = 3;
                action = world().action("propose_sports");
            }
            out.push_back(answer(user, action, rng, exceptional));
            out.back().trace = "t" + std::to_string(k);
            out.back().id = static_cast<std::int64_t>(k + 1);
        }
        return out;
    }
};

std::unique_ptr<Learner> layered(Algorithm algorithm) {
    return with_exceptions(world().schema(), make_learner(algorithm, world().schema(), {}));
}

RuleBase group_part(RuleBase base) {
    std::erase_if(base.statements, [](const Statement& s) { return !s.user.empty(); });
    return base;
}

std::vector<Statement> user_part(const RuleBase& base) {
    std::vector<Statement> out;
    for (const auto& s : base.statements)
        if (!s.user.empty()) out.push_back(s);
    return out;
}

std::string print(const RuleBase& base) {
    return grammar::print_rules(base, world().domain);
}

} // namespace

TEST_CASE("the prior's weight: how many opposite answers make an exception") {
    // Against a group rule of value +1 (a chance of 0.95 kept), a user's first answers are not
    // yet enough; the number grows as the group is surer, and is the same on both sides.
    const std::size_t sure = answers_to_exception(1);
    CHECK(sure >= 3);
    CHECK(sure <= 6);
    CHECK(answers_to_exception(-1) == sure);
    CHECK(answers_to_exception(0.2) < sure);
}

TEST_CASE("an exceptional user among many gets a rule of his own; the group's stay as without "
          "him") {
    const Population population;
    const std::size_t sports = world().action("propose_sports");
    for (const Algorithm algorithm : {Algorithm::generalised, Algorithm::robust}) {
        INFO(std::string(algorithm_name(algorithm)));
        const auto frs = population.feedback(6000, 1500, 11, true);
        auto with_him = layered(algorithm);
        auto without_him = layered(algorithm);
        std::size_t his = 0;
        for (const auto& f : frs) {
            with_him->consume(f);
            if (f.user == "u4" && f.action == sports)
                ++his;
            else
                without_him->consume(f);
        }
        REQUIRE(his >= 10);
        const RuleBase learned = with_him->rule_base();
        INFO(print(learned));
        // His rules, and no one else's (every other answer agrees with the group): sports
        // in his cell, below every other genre, which are his own to find out.
        const auto own = user_part(learned);
        REQUIRE(!own.empty());
        const Phase& genre = world().schema().activity().phases[2];
        const Statement* his_sports = nullptr;
        for (const auto& s : own) {
            CHECK(s.user == "u4");
            CHECK(std::find(genre.actions.begin(), genre.actions.end(), s.action) !=
                  genre.actions.end());
            if (s.action == sports) his_sports = &s;
        }
        REQUIRE(his_sports);
        CHECK(his_sports->condition.matches(population.profiles[3]));
        CHECK(his_sports->value < -0.5);
        for (const auto& s : own)
            if (s.action != sports) CHECK(s.value > his_sports->value);
        // The group's rules are those learned without his sports answers at all.
        CHECK(print(group_part(learned)) == print(group_part(without_him->rule_base())));
        // And their important attributes the true ones for sports: age and gender, where the
        // group learner alone, fed his answers, has to explain him otherwise.
        std::vector<std::size_t> important;
        for (const auto& s : learned.statements)
            if (s.kind == StatementKind::important && s.action == sports) important = s.attributes;
        CHECK(important == std::vector<std::size_t>{*world().schema().find("age"),
                                                    *world().schema().find("gender")});
    }
}

TEST_CASE("the user's rule goes when his answers come back in line") {
    const Population population;
    const std::size_t sports = world().action("propose_sports");
    for (const Algorithm algorithm : {Algorithm::generalised, Algorithm::robust}) {
        INFO(std::string(algorithm_name(algorithm)));
        auto learner = layered(algorithm);
        for (const auto& f : population.feedback(4000, 1500, 12, true))
            learner->consume(f);
        REQUIRE(!user_part(learner->rule_base()).empty());
        // He likes sports after all: his yes answers agree with the group and are learned.
        std::size_t no = 0;
        for (const auto& f : population.feedback(4000, 1500, 12, true))
            no += f.user == "u4" && f.action == sports;
        std::mt19937_64 rng(3);
        std::size_t yes = 0;
        while (!user_part(learner->rule_base()).empty()) {
            REQUIRE(yes < 10 * no);
            learner->consume(population.answer(3, sports, rng, false));
            ++yes;
        }
        // Not at once: his past answers still count. A yes tells 'likes sports' from 'hates
        // it' as much as a no does, so it takes about as many (his other genre answers, which
        // the group's rules and his own taste give alike, may tip it a little either way).
        CHECK(2 * yes >= no);
        const RuleBase after = learner->rule_base();
        INFO(print(after));
        CHECK(user_part(after).empty());
    }
}

TEST_CASE("answers against the group rule from several users are the group's to learn") {
    // When half the adult men hate sports, the rule is what is wrong for adult men: no user
    // rule is kept for each of them forever, their answers reach the group learner.
    Population population;
    const Schema& schema = world().schema();
    const std::size_t sports = world().action("propose_sports");
    std::mt19937_64 rng(8);
    auto learner = layered(Algorithm::robust);
    std::vector<std::size_t> men;
    for (std::size_t u = 0; u < population.profiles.size(); ++u)
        if (population.profiles[u][*schema.find("age")] == 2 &&
            population.profiles[u][*schema.find("gender")] == 1)
            men.push_back(u);
    REQUIRE(men.size() >= 6);
    auto plain = make_learner(Algorithm::robust, schema, {});
    for (std::size_t k = 0; k < 600; ++k) {
        const std::size_t j = k % men.size();
        auto f = population.answer(men[j], sports, rng, false);
        if (j % 2 == 1) { // half of them hate it
            f.value = -1;
            f.feedback = 1;
        }
        learner->consume(f);
        plain->consume(f);
    }
    const RuleBase learned = learner->rule_base();
    INFO(print(learned));
    // The group learner saw every answer: the layer's group rules are the plain learner's.
    CHECK(print(group_part(learned)) == print(plain->rule_base()));
}

TEST_CASE("an expert's exception verdict: the user's rule is written, the group does not learn "
          "from his answers") {
    const Population population;
    const std::size_t sports = world().action("propose_sports");
    for (const Algorithm algorithm : {Algorithm::direct, Algorithm::generalised}) {
        INFO(std::string(algorithm_name(algorithm)));
        // From the start, before the others have said enough for the layer to hold him back:
        // his first answer to sports is one the expert keeps as his.
        auto frs = population.feedback(4000, 0, 13, true);
        auto first = std::find_if(frs.begin(), frs.end(), [&](const FeedbackReward& f) {
            return f.user == "u4" && f.action == sports;
        });
        REQUIRE(first != frs.end());
        auto learner = layered(algorithm);
        auto without_him = layered(algorithm);
        const Verdict verdict{Verdict::Kind::exception, 0};
        for (auto it = frs.begin(); it != frs.end(); ++it) {
            learner->consume(*it, it == first ? &verdict : nullptr);
            if (!(it->user == "u4" && it->action == sports)) without_him->consume(*it);
        }
        const RuleBase learned = learner->rule_base();
        INFO(print(learned));
        const auto own = user_part(learned);
        REQUIRE(own.size() >= 1);
        for (const auto& s : own) {
            CHECK(s.user == "u4");
            if (s.action == sports) CHECK(s.value < 0);
        }
        CHECK(print(group_part(learned)) == print(group_part(without_him->rule_base())));
    }
}

TEST_CASE("with exceptions, learning in sittings equals one run, for every learner") {
    const Population population;
    // Some noisy answers, so that users disagree with the group here and there; u4 comes after
    // the group is learned, so that his answers are held back (and robust, too, writes his
    // rules: with a short warm-up his no's are the group's, and then agree with it).
    auto frs = population.feedback(6000, 1500, 14, true);
    std::mt19937_64 rng(2);
    for (auto& f : frs)
        if (rng() % 50 == 0) {
            f.value = -f.value;
            f.feedback = 1 - f.feedback;
        }
    for (const Algorithm algorithm :
         {Algorithm::direct, Algorithm::generalised, Algorithm::robust}) {
        INFO(std::string(algorithm_name(algorithm)));
        auto whole = layered(algorithm);
        for (const auto& f : frs)
            whole->consume(f);
        const std::string rebuilt = print(whole->rule_base());
        CHECK(rebuilt.find(" for user ") != std::string::npos);
        std::string file;
        std::size_t done = 0;
        for (const std::size_t until : {std::size_t{700}, std::size_t{3900}, frs.size()}) {
            auto part = layered(algorithm);
            for (std::size_t i = 0; i < done; ++i)
                part->restore(frs[i]);
            CHECK(part->take_contradictions().empty());
            for (std::size_t i = done; i < until; ++i)
                part->consume(frs[i]);
            file = print(part->rule_base());
            done = until;
        }
        CHECK(file == rebuilt);
        CHECK(print(testing::read_rules(file, world().domain)) == file);
    }
}

namespace {

// What a user's rules give an action in a situation: their own most specific rule, else the
// group's (a user's rule is more specific than any group rule, as the compiler has it).
double value_for(const RuleBase& base, const std::string& user, std::size_t action,
                 const Situation& s) {
    const Statement* best = nullptr;
    for (const auto& st : base.statements)
        if (st.kind == StatementKind::reward && st.action == action && st.user == user &&
            st.condition.matches(s) &&
            (!best || st.condition.coverage() < best->condition.coverage()))
            best = &st;
    if (best) return best->value;
    const auto group = most_specific(base, action, s);
    return group ? group->value : 0;
}

// The genre the user's rules rank first in a situation.
std::size_t first_genre(const RuleBase& base, const std::string& user, const Situation& s) {
    const Phase& genre = world().schema().activity().phases[2];
    std::size_t best = genre.actions.front();
    for (const std::size_t a : genre.actions)
        if (value_for(base, user, a, s) > value_for(base, user, best, s)) best = a;
    return best;
}

// The others' answers, u4's left out: `n` of them, on random actions but `skip`; `liked`
// overrides the world's likes.
template <typename Liked>
void feed_others(Learner& learner, const Population& population, std::size_t n, std::size_t skip,
                 std::mt19937_64& rng, Liked liked) {
    const std::size_t actions = world().schema().activity().actions.size();
    for (std::size_t k = 0; k < n;) {
        const std::size_t user = rng() % population.profiles.size();
        const std::size_t action = rng() % actions;
        if (user == 3 || action == skip) continue;
        auto f = population.answer(user, action, rng, false);
        const bool yes = liked(f, f.value > 0);
        f.value = yes ? 1 : -1;
        f.feedback = yes ? 0 : 1;
        learner.consume(f);
        ++k;
    }
}

FeedbackReward his(const Population& population, std::size_t action, bool yes,
                   std::mt19937_64& rng) {
    auto f = population.answer(3, action, rng, false);
    f.value = yes ? 1 : -1;
    f.feedback = yes ? 0 : 1;
    return f;
}

} // namespace

TEST_CASE("in a phase of his own, what he likes comes first also where he never answered it") {
    // The group likes propose_show in the evening only (daytime is important for it); u4 likes
    // it always and hates sports, and has answered show only in the morning. His show cell
    // there is an exception; at noon, where he never answered it, his own answers to show
    // still decide, not the group's no.
    const Population population;
    const Schema& schema = world().schema();
    const std::size_t show = world().action("propose_show");
    const std::size_t sports = world().action("propose_sports");
    const std::size_t daytime = *schema.find("daytime");
    const auto evening =
        static_cast<std::uint8_t>(*schema.attribute(daytime).value_index("evening"));
    const auto morning =
        static_cast<std::uint8_t>(*schema.attribute(daytime).value_index("morning"));
    const auto noon = static_cast<std::uint8_t>(*schema.attribute(daytime).value_index("noon"));
    for (const Algorithm algorithm : {Algorithm::generalised, Algorithm::robust}) {
        INFO(std::string(algorithm_name(algorithm)));
        auto learner = layered(algorithm);
        std::mt19937_64 rng(21);
        const auto liked = [&](const FeedbackReward& f, bool yes) {
            return f.action == show ? f.situation[daytime] == evening : yes;
        };
        feed_others(*learner, population, 3000, schema.activity().actions.size(), rng, liked);
        for (int k = 0; k < 6; ++k) {
            learner->consume(his(population, sports, false, rng));
            auto f = his(population, show, true, rng);
            f.situation[daytime] = morning;
            learner->consume(f);
            feed_others(*learner, population, 50, schema.activity().actions.size(), rng, liked);
        }
        const RuleBase learned = learner->rule_base();
        INFO(print(learned));
        REQUIRE(!user_part(learned).empty());
        Situation at_noon = population.profiles[3];
        at_noon[daytime] = noon;
        for (const std::uint8_t when : {morning, noon}) {
            Situation s = population.profiles[3];
            s[daytime] = when;
            CHECK(first_genre(learned, "u4", s) == show);
        }
        // The group's rule at noon still says no to show.
        const auto group = most_specific(learned, show, at_noon);
        REQUIRE(group);
        CHECK(group->value < 0);
    }
}

TEST_CASE("a group rule only his own answers made does not count as the group's taste") {
    // Nobody else answers propose_historic: his yes answers to it are learned by the group
    // (no rule is well supported), and then agree with the rule they made. Weighed as the
    // group's taste, they would outweigh his four no's to sports, which the others' yes
    // answers support; they are his taste, and the genre phase is his own.
    const Population population;
    const std::size_t historic = world().action("propose_historic");
    const std::size_t sports = world().action("propose_sports");
    for (const Algorithm algorithm : {Algorithm::generalised, Algorithm::robust}) {
        INFO(std::string(algorithm_name(algorithm)));
        auto learner = layered(algorithm);
        std::mt19937_64 rng(22);
        const auto same = [](const FeedbackReward&, bool yes) { return yes; };
        feed_others(*learner, population, 3000, historic, rng, same);
        for (int k = 0; k < 8; ++k)
            learner->consume(his(population, historic, true, rng));
        // The genre phase is not his yet: a rule of his own can only be historic's, where the
        // robust learner's rule is the no it infers from the others' yes to other genres.
        for (const auto& s : user_part(learner->rule_base()))
            REQUIRE(s.action == historic);
        for (int k = 0; k < 4; ++k) {
            learner->consume(his(population, sports, false, rng));
            feed_others(*learner, population, 20, historic, rng, same);
        }
        const RuleBase learned = learner->rule_base();
        INFO(print(learned));
        REQUIRE(!user_part(learned).empty());
        CHECK(first_genre(learned, "u4", population.profiles[3]) == historic);
        CHECK(value_for(learned, "u4", sports, population.profiles[3]) < 0);
    }
}

TEST_CASE("where the group rule is one other user's, his answers against it decide for him") {
    // Nobody but u4 and u41, of one profile, answers the genre phase, in one situation: u41's
    // yes answers to propose_historic make the group rule (well supported by nobody), and u4
    // says no to it. His no's cannot be weighed against a group's taste, but they say his own:
    // he gets a rule of his own there (no more than that cell: the genre phase is not made
    // his), and u41, whose answers made the rule, gets none.
    const Population population;
    const std::size_t historic = world().action("propose_historic");
    for (const Algorithm algorithm : {Algorithm::generalised, Algorithm::robust}) {
        INFO(std::string(algorithm_name(algorithm)));
        auto learner = layered(algorithm);
        std::mt19937_64 rng(23);
        const Phase& genre = world().schema().activity().phases[2];
        const auto others = [&](std::size_t n) {
            for (std::size_t k = 0; k < n;) {
                const std::size_t user = rng() % population.profiles.size();
                const std::size_t action = rng() % world().schema().activity().actions.size();
                if (user == 3 || std::count(genre.actions.begin(), genre.actions.end(), action))
                    continue;
                learner->consume(population.answer(user, action, rng, false));
                ++k;
            }
        };
        others(3000);
        const Situation at = his(population, historic, true, rng).situation;
        const auto answer = [&](const std::string& user, bool yes) {
            auto f = his(population, historic, yes, rng);
            f.user = user;
            f.situation = at;
            learner->consume(f);
        };
        for (int k = 0; k < 6; ++k)
            answer("u41", true);
        for (int k = 0; k < 4; ++k) {
            answer("u4", false);
            answer("u41", true);
            others(20);
        }
        const RuleBase learned = learner->rule_base();
        INFO(print(learned));
        const auto group = most_specific(learned, historic, at);
        REQUIRE(group);
        REQUIRE(group->value > 0);
        CHECK(value_for(learned, "u4", historic, at) < 0);
        CHECK(value_for(learned, "u41", historic, at) > 0);
        for (const auto& s : user_part(learned)) {
            CHECK(s.user == "u4");
            CHECK(s.action == historic);
        }
    }
}

TEST_CASE("where his own like is also the group's, his yes answers there do not hide a phase of "
          "his own") {
    // The group likes propose_show in the evening and propose_sports at every other time; u4
    // likes show always. In the evening he agrees with the group, twenty times; on three
    // mornings he says no to sports and yes to show. His own taste (show, whatever the time)
    // predicts every one of his answers; the group's predicts the evening ones only. Weighed
    // as answers at random, his twenty agreeing yes answers would outweigh the six against it
    // (and no cell has five of those): the phase stays the group's, and every morning and
    // noon he is proposed sports first.
    const Population population;
    const Schema& schema = world().schema();
    const std::size_t show = world().action("propose_show");
    const std::size_t sports = world().action("propose_sports");
    const std::size_t daytime = *schema.find("daytime");
    const auto at = [&](const std::string& when) {
        return static_cast<std::uint8_t>(*schema.attribute(daytime).value_index(when));
    };
    const Phase& genre = schema.activity().phases[2];
    const auto liked = [&](const FeedbackReward& f, bool yes) {
        if (f.action == show) return f.situation[daytime] == at("evening");
        if (f.action == sports) return f.situation[daytime] != at("evening");
        if (std::count(genre.actions.begin(), genre.actions.end(), f.action)) return false;
        return yes;
    };
    for (const Algorithm algorithm : {Algorithm::generalised, Algorithm::robust}) {
        INFO(std::string(algorithm_name(algorithm)));
        auto learner = layered(algorithm);
        std::mt19937_64 rng(24);
        const std::size_t none = schema.activity().actions.size();
        feed_others(*learner, population, 3000, none, rng, liked);
        const auto answer = [&](std::size_t action, bool yes, const std::string& when) {
            auto f = his(population, action, yes, rng);
            f.situation[daytime] = at(when);
            learner->consume(f);
        };
        for (int k = 0; k < 20; ++k) {
            answer(show, true, "evening");
            feed_others(*learner, population, 20, none, rng, liked);
        }
        REQUIRE(user_part(learner->rule_base()).empty()); // nothing against the group yet
        for (int k = 0; k < 3; ++k) {
            answer(sports, false, "morning");
            answer(show, true, "morning");
            feed_others(*learner, population, 20, none, rng, liked);
        }
        const RuleBase learned = learner->rule_base();
        INFO(print(learned));
        for (const std::string when : {"morning", "noon", "evening"}) {
            INFO(when);
            Situation s = population.profiles[3];
            s[daytime] = at(when);
            CHECK(first_genre(learned, "u4", s) == show);
        }
        // The group's rule in the morning still says sports.
        Situation morning = population.profiles[3];
        morning[daytime] = at("morning");
        const auto group = most_specific(learned, sports, morning);
        REQUIRE(group);
        CHECK(group->value > 0);
    }
}

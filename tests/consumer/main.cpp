// A robot's own program, built against an installed Rapport (README, "As a library"): it
// decides, hears "no", learns, and decides again in the same situation.
#include <rapport/robot.hpp>

#include <cstdio>
#include <string>

namespace rr = rapport::robot;

// Prints every diagnostic as the `rapport` command would; true when none is an error.
static bool report(const rr::Diagnostics& diagnostics) {
    for (const auto& d : diagnostics)
        std::fputs(d.rendered.c_str(), stderr);
    return !rr::has_errors(diagnostics);
}

static void show(const rr::Decision& d) {
    std::printf("decide %s: %s (reward %g, value %g) because: %s\n", d.phase.c_str(),
                d.action.c_str(), d.reward, d.value, d.rule.c_str());
    for (const auto& o : d.alternatives)
        if (o.reward != 0) // the others are at the default reward 0
            std::printf("  instead of %s (reward %g): %s\n", o.action.c_str(), o.reward,
                        o.rule.c_str());
}

int main(int argc, char** argv) {
    if (argc != 5) {
        std::fprintf(stderr, "usage: robot_app DOMAIN HAND.rules KB.db LEARNED.rules\n");
        return 2;
    }
    rr::Diagnostics problems;
    rr::Setup setup;
    setup.domain = argv[1];
    setup.rules = {argv[2]};        // hand-written: only read
    setup.knowledge_base = argv[3]; // created if missing
    setup.learned_rules = argv[4];  // the learner's own file, created if missing
    setup.algorithm = "direct";     // learns a reward for each situation answered
    setup.learning = rr::Learning::on_demand;
    auto robot = rr::Robot::load(setup, problems);
    if (!report(problems)) return 1;
    const rr::Start ann{
        .user = "ann",
        .profile = {{"age", "adult"}, {"gender", "male"}},
        .context = {{"noise", "high"}, {"daytime", "evening"}, {"brightness", "low"}}};

    // 1. The hand-written rule says adult men like sports; ann says no.
    auto first = robot->start(ann, problems);
    const auto before = first ? first->decide("genre", problems) : std::nullopt;
    if (!report(problems) || !before) return 1;
    show(*before);
    first->accept(*before, problems);
    first->answer("no", problems);
    std::printf("ann answers: no\n");
    const auto ended = first->end(problems);
    if (!report(problems) || !ended) return 1;
    std::printf("stored the interaction: %zu feedback reward\n", ended->feedback_rewards);

    // 2. Learning turns that answer into a reward for this very situation.
    const auto learned = robot->learn(problems);
    if (!report(problems) || !learned) return 1;
    std::printf("learn (%s): %zu feedback reward consumed\n", learned->algorithm.c_str(),
                learned->consumed);
    for (const auto& change : learned->changes)
        std::printf("  %s\n", change.c_str());

    // 3. The same situation again: another choice, and the refused action says why.
    auto second = robot->start(ann, problems);
    const auto after = second ? second->decide("genre", problems) : std::nullopt;
    if (!report(problems) || !after) return 1;
    show(*after);
    for (const auto& o : after->alternatives)
        if (o.action == before->action && o.reward < 0 && o.rule != before->rule &&
            after->action != before->action) {
            std::printf("ok: %s is no longer chosen: the learned rule gives it %g\n",
                        o.action.c_str(), o.reward);
            return 0;
        }
    std::printf("FAILED: the answer changed nothing\n");
    return 1;
}

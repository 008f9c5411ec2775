// Which action now, and why: the README's library example.
#include <engine/robot.hpp>

#include <cstdio>

int main(int argc, char** argv) {
    if (argc < 3) {
        std::fprintf(stderr, "usage: robot_app DOMAIN RULES...\n");
        return 2;
    }
    rapport::Diagnostics diagnostics;
    const auto robot = rapport::Robot::load(argv[1], {argv + 2, argv + argc}, diagnostics);
    if (!robot) {
        for (const auto& d : diagnostics.items())
            std::fputs(rapport::render(d).c_str(), stderr);
        return 1;
    }
    const auto decision = robot->decide({{"age", "adult"},
                                         {"gender", "male"},
                                         {"noise", "high"},
                                         {"daytime", "evening"},
                                         {"brightness", "low"}},
                                        "genre");
    std::printf("%s (reward %+g) because: %s\n", decision.action.c_str(), decision.reward,
                decision.why.c_str());
    return 0;
}

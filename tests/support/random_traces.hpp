// Seeded random valid traces over a domain, for round-trip and crash tests.
#pragma once

#include "rules/trace.hpp"

#include <random>
#include <string>

namespace rapport::testing {

inline Trace random_trace(const Domain& domain, std::mt19937_64& rng, const std::string& id) {
    auto pick = [&](std::size_t n) {
        return std::uniform_int_distribution<std::size_t>(0, n - 1)(rng);
    };
    Trace t;
    t.id = id;
    t.user = "u" + std::to_string(pick(50));
    const Activity& activity = domain.activities[pick(domain.activities.size())];
    t.activity = activity.name;
    for (const auto& a : domain.profile)
        t.profile.emplace_back(a.name, a.values[pick(a.values.size())]);
    Obsel env;
    env.kind = ObselKind::env;
    env.at = "2026-12-13T10:00:00Z";
    for (const auto& a : activity.context)
        env.attrs.emplace_back(a.name, a.values[pick(a.values.size())]);
    t.obsels.push_back(env);
    for (const auto& phase : activity.phases) {
        const std::size_t tries = 1 + pick(3);
        for (std::size_t k = 0; k < tries; ++k) {
            Obsel robot;
            robot.kind = ObselKind::robot;
            robot.action = activity.actions[phase.actions[pick(phase.actions.size())]].name;
            t.obsels.push_back(robot);
            if (pick(10) == 0) continue; // no answer
            Obsel user;
            user.kind = ObselKind::user;
            user.subject = t.user;
            user.feedback = domain.feedback[pick(domain.feedback.size())].name;
            t.obsels.push_back(user);
            if (pick(8) == 0 && !activity.context.empty()) {
                Obsel change;
                change.kind = ObselKind::env;
                const auto& a = activity.context[pick(activity.context.size())];
                change.attrs.emplace_back(a.name, a.values[pick(a.values.size())]);
                t.obsels.push_back(change);
            }
        }
    }
    return t;
}

} // namespace rapport::testing

#include "rules/generate.hpp"

#include <algorithm>
#include <random>
#include <stdexcept>

namespace rapport {

World generate_world(const WorldOptions& o) {
    if (o.attributes == 0 || o.phases == 0 || o.max_values < 2 || o.max_actions < 2 ||
        o.max_values > max_values_per_attribute)
        throw std::invalid_argument(
            "a world needs at least 1 attribute, 1 phase, 2 values and 2 actions");
    std::mt19937_64 rng(o.seed);
    auto uniform = [&](std::size_t lo, std::size_t hi) {
        return std::uniform_int_distribution<std::size_t>(lo, hi)(rng);
    };
    World w;
    Domain& d = w.domain;
    const std::size_t profile = (o.attributes + 1) / 2;
    Activity activity;
    activity.name = "task";
    activity.has_context_block = o.attributes > profile;
    for (std::size_t i = 0; i < o.attributes; ++i) {
        Attribute a;
        a.name = (i < profile ? "p" : "c") + std::to_string(i < profile ? i : i - profile);
        for (std::size_t v = uniform(2, o.max_values), k = 0; k < v; ++k)
            a.values.push_back(a.name + "_" + std::to_string(k));
        (i < profile ? d.profile : activity.context).push_back(std::move(a));
    }
    d.has_profile_block = true;
    d.feedback = {{"yes", 1.0, {}}, {"no", -1.0, {}}};
    for (std::size_t p = 0; p < o.phases; ++p) {
        Phase phase;
        phase.name = "phase" + std::to_string(p);
        for (std::size_t n = uniform(2, o.max_actions), k = 0; k < n; ++k) {
            phase.actions.push_back(activity.actions.size());
            activity.actions.push_back({"act" + std::to_string(p) + "_" + std::to_string(k), p});
        }
        activity.phases.push_back(std::move(phase));
    }
    d.activities.push_back(std::move(activity));
    const Schema schema(d, 0);
    w.users.activity = 0;
    for (std::size_t p = 0; p < o.phases; ++p) {
        // The attributes that decide this phase, and a liked action per combination of theirs.
        std::vector<std::size_t> deciders(schema.size());
        for (std::size_t i = 0; i < schema.size(); ++i)
            deciders[i] = i;
        std::shuffle(deciders.begin(), deciders.end(), rng);
        deciders.resize(uniform(1, std::min<std::size_t>(3, schema.size())));
        std::sort(deciders.begin(), deciders.end());
        std::vector<std::size_t> value(deciders.size(), 0);
        const auto& actions = schema.activity().phases[p].actions;
        while (true) {
            Statement like;
            like.kind = StatementKind::like;
            like.action = actions[uniform(0, actions.size() - 1)];
            like.condition = Condition::any(schema);
            for (std::size_t k = 0; k < deciders.size(); ++k)
                like.condition.set_mask(deciders[k], ValueMask{1} << value[k]);
            w.users.statements.push_back(std::move(like));
            std::size_t k = deciders.size();
            while (k-- > 0) {
                if (++value[k] < schema.cardinality(deciders[k])) break;
                value[k] = 0;
            }
            if (k == static_cast<std::size_t>(-1)) break;
        }
    }
    w.users.normalize(schema);
    return w;
}

} // namespace rapport

#include "rules/generate.hpp"

#include "rules/limits.hpp"

#include <algorithm>
#include <bit>
#include <random>
#include <stdexcept>

namespace rapport {

namespace {

std::string num(std::size_t n) {
    return std::to_string(n);
}

std::size_t profile_of(const WorldOptions& o) {
    return o.profile.value_or((o.attributes + 1) / 2);
}

// WorldOptions::exceptions: per phase, the actions the group likes in the fewest situations
// (a like's share of the situations is the product of its masks' shares: gen's likes of one
// action never overlap), unless those are liked everywhere.
void add_exceptions(const WorldOptions& o, const Schema& schema, RuleBase& users) {
    const Activity& activity = schema.activity();
    std::vector<double> share(activity.actions.size(), 0.0);
    for (const auto& s : users.statements) {
        double p = 1;
        for (std::size_t i = 0; i < schema.size(); ++i)
            p *= static_cast<double>(
                     std::popcount(static_cast<std::uint64_t>(s.condition.mask(i)))) /
                 static_cast<double>(schema.cardinality(i));
        share[s.action] += p;
    }
    std::vector<std::vector<std::size_t>> rare(activity.phases.size());
    std::vector<std::size_t> phases; // those with an exception to give
    for (std::size_t p = 0; p < activity.phases.size(); ++p) {
        const auto& actions = activity.phases[p].actions;
        double least = 1;
        for (const std::size_t a : actions)
            least = std::min(least, share[a]);
        if (least > 1 - 1e-9) continue;
        for (const std::size_t a : actions)
            if (share[a] < least + 1e-9) rare[p].push_back(a);
        phases.push_back(p);
    }
    if (phases.empty())
        throw std::invalid_argument("--exceptions: every action of every phase is liked in every "
                                    "situation, so no user's taste can differ from the group's");
    std::mt19937_64 rng(o.seed ^ 0x94D049BB133111EBULL);
    auto uniform = [&](std::size_t lo, std::size_t hi) {
        return std::uniform_int_distribution<std::size_t>(lo, hi)(rng);
    };
    std::vector<std::size_t> chosen(o.population);
    for (std::size_t k = 0; k < chosen.size(); ++k)
        chosen[k] = k + 1;
    std::shuffle(chosen.begin(), chosen.end(), rng);
    chosen.resize(o.exceptions);
    std::sort(chosen.begin(), chosen.end());
    for (const std::size_t user : chosen) {
        std::vector<std::size_t> own = phases;
        std::shuffle(own.begin(), own.end(), rng);
        own.resize(uniform(1, std::min<std::size_t>(2, own.size())));
        for (const std::size_t p : own) {
            Statement like;
            like.kind = StatementKind::like;
            like.action = rare[p][uniform(0, rare[p].size() - 1)];
            like.condition = Condition::any(schema);
            like.user = "u" + std::to_string(user);
            users.statements.push_back(std::move(like));
        }
    }
}

} // namespace

std::string world_options_error(const WorldOptions& o) {
    if (o.attributes == 0) return "a world needs at least one attribute";
    if (o.phases == 0) return "a world needs at least one phase";
    if (o.min_values < 2 || o.max_values > max_values_per_attribute)
        return "an attribute has 2 to " + num(max_values_per_attribute) + " values";
    if (o.min_actions < 2) return "a phase has at least 2 actions";
    if (o.min_values > o.max_values)
        return "--min-values " + num(o.min_values) + " is more than --values " + num(o.max_values);
    if (o.min_actions > o.max_actions)
        return "--min-actions " + num(o.min_actions) + " is more than --actions " +
               num(o.max_actions);
    if (o.min_deciders < 1 || o.max_deciders > 3) return "a phase is decided by 1 to 3 attributes";
    if (o.min_deciders > o.max_deciders)
        return "--min-deciders " + num(o.min_deciders) + " is more than --max-deciders " +
               num(o.max_deciders);
    const std::size_t profile = profile_of(o), context = o.attributes - profile;
    if (profile > o.attributes)
        return "--profile " + num(profile) + " is more than the " + num(o.attributes) +
               " attributes";
    std::size_t pool = o.attributes;
    if (o.decide_from == DecideFrom::profile) {
        if (profile == 0)
            return "--decide-from profile needs a profile attribute, and the world has none";
        pool = profile;
    } else if (o.decide_from == DecideFrom::context) {
        if (context == 0)
            return "--decide-from context needs a context attribute, and the world has none";
        pool = context;
    } else if (o.decide_from == DecideFrom::both) {
        if (profile == 0 || context == 0)
            return "--decide-from both needs a profile and a context attribute (" + num(profile) +
                   " profile, " + num(context) + " context)";
        if (o.max_deciders < 2)
            return "--decide-from both needs --max-deciders of at least 2 (one profile and one "
                   "context attribute)";
    }
    if (o.min_deciders > pool)
        return "--min-deciders " + num(o.min_deciders) + ": only " + num(pool) +
               " attributes to draw from" +
               (o.decide_from == DecideFrom::profile   ? " (--decide-from profile)"
                : o.decide_from == DecideFrom::context ? " (--decide-from context)"
                                                       : "");
    if (o.unliked >= o.min_actions)
        return "--unliked " + num(o.unliked) + " leaves a phase of " + num(o.min_actions) +
               " actions (--min-actions) no action to like";
    if (o.favourite > 100) return "--favourite is a percentage, 0 to 100";
    if (o.multi_liked > o.phases)
        return "--multi-liked " + num(o.multi_liked) + " is more than the " + num(o.phases) +
               " phases";
    if (o.max_liked < 2) return "--max-liked is at least 2";
    if (o.exceptions > 0 && o.population == 0)
        return "--exceptions needs --population N: the users u1..uN the exceptions are drawn "
               "from (those of rapport simulate --population N)";
    if (o.exceptions > o.population)
        return "--exceptions " + num(o.exceptions) + " is more than the " + num(o.population) +
               " users of --population";
    if (o.multi_liked > 0 && o.max_liked > o.max_actions - o.unliked)
        return "--max-liked " + num(o.max_liked) + ": no phase has more than " +
               num(o.max_actions - o.unliked) + " actions that may be liked (--actions " +
               num(o.max_actions) + ", --unliked " + num(o.unliked) + ")";
    return {};
}

World generate_world(const WorldOptions& o) {
    if (const std::string why = world_options_error(o); !why.empty())
        throw std::invalid_argument(why);
    std::mt19937_64 rng(o.seed);
    auto uniform = [&](std::size_t lo, std::size_t hi) {
        return std::uniform_int_distribution<std::size_t>(lo, hi)(rng);
    };
    World w;
    Domain& d = w.domain;
    const std::size_t profile = profile_of(o);
    Activity activity;
    activity.name = "task";
    activity.has_context_block = o.attributes > profile;
    for (std::size_t i = 0; i < o.attributes; ++i) {
        Attribute a;
        a.name = (i < profile ? "p" : "c") + std::to_string(i < profile ? i : i - profile);
        for (std::size_t v = uniform(o.min_values, o.max_values), k = 0; k < v; ++k)
            a.values.push_back(a.name + "_" + std::to_string(k));
        (i < profile ? d.profile : activity.context).push_back(std::move(a));
    }
    d.has_profile_block = true;
    d.feedback = {{"yes", 1.0, {}}, {"no", -1.0, {}}};
    for (std::size_t p = 0; p < o.phases; ++p) {
        Phase phase;
        phase.name = "phase" + std::to_string(p);
        for (std::size_t n = uniform(o.min_actions, o.max_actions), k = 0; k < n; ++k) {
            phase.actions.push_back(activity.actions.size());
            activity.actions.push_back({"act" + std::to_string(p) + "_" + std::to_string(k), p});
        }
        activity.phases.push_back(std::move(phase));
    }
    d.activities.push_back(std::move(activity));
    const Schema schema(d, 0);
    w.users.activity = 0;
    // Every draw below a knob's default is skipped, so the defaults draw what they always drew.
    std::vector<bool> multi(o.phases, false);
    if (o.multi_liked > 0) {
        std::vector<std::size_t> order(o.phases);
        for (std::size_t p = 0; p < o.phases; ++p)
            order[p] = p;
        std::shuffle(order.begin(), order.end(), rng);
        for (std::size_t k = 0; k < o.multi_liked; ++k)
            multi[order[k]] = true;
    }
    const std::size_t first = o.decide_from == DecideFrom::context ? profile : 0;
    const std::size_t last = o.decide_from == DecideFrom::profile ? profile : schema.size();
    for (std::size_t p = 0; p < o.phases; ++p) {
        // The attributes that decide this phase, and the liked actions per combination of theirs.
        std::vector<std::size_t> deciders;
        for (std::size_t i = first; i < last; ++i)
            deciders.push_back(i);
        std::shuffle(deciders.begin(), deciders.end(), rng);
        const std::size_t most = std::min(o.max_deciders, deciders.size());
        if (o.decide_from == DecideFrom::both) {
            // The first profile and the first context attribute of the shuffle, then the rest
            // in the shuffle's order.
            const auto is_profile = [&](std::size_t x) { return schema.is_profile(x); };
            const auto p0 = std::find_if(deciders.begin(), deciders.end(), is_profile);
            std::rotate(deciders.begin(), p0, p0 + 1);
            const auto c0 = std::find_if_not(deciders.begin(), deciders.end(), is_profile);
            std::rotate(deciders.begin() + 1, c0, c0 + 1);
            deciders.resize(uniform(std::max<std::size_t>(2, o.min_deciders), most));
        } else {
            deciders.resize(uniform(o.min_deciders, most));
        }
        std::sort(deciders.begin(), deciders.end());
        std::vector<std::size_t> likable = schema.activity().phases[p].actions;
        if (o.unliked > 0) {
            std::shuffle(likable.begin(), likable.end(), rng);
            likable.erase(likable.begin(), likable.begin() + static_cast<long>(o.unliked));
        }
        // The favourite's place in `likable`; likable.size() when there is none.
        const std::size_t favourite =
            o.favourite > 0 ? uniform(0, likable.size() - 1) : likable.size();
        std::vector<std::size_t> value(deciders.size(), 0);
        while (true) {
            std::size_t pick = 0;
            if (favourite == likable.size() || likable.size() == 1)
                pick = uniform(0, likable.size() - 1);
            else if (uniform(1, 100) <= o.favourite)
                pick = favourite;
            else // another action than the favourite
                pick = (favourite + uniform(1, likable.size() - 1)) % likable.size();
            std::vector<std::size_t> liked{likable[pick]};
            if (multi[p]) {
                std::vector<std::size_t> rest = likable;
                rest.erase(rest.begin() + static_cast<long>(pick));
                std::shuffle(rest.begin(), rest.end(), rng);
                rest.resize(uniform(1, std::min(o.max_liked, likable.size())) - 1);
                liked.insert(liked.end(), rest.begin(), rest.end());
            }
            for (const std::size_t action : liked) {
                Statement like;
                like.kind = StatementKind::like;
                like.action = action;
                like.condition = Condition::any(schema);
                for (std::size_t k = 0; k < deciders.size(); ++k)
                    like.condition.set_mask(deciders[k], ValueMask{1} << value[k]);
                w.users.statements.push_back(std::move(like));
            }
            std::size_t k = deciders.size();
            while (k-- > 0) {
                if (++value[k] < schema.cardinality(deciders[k])) break;
                value[k] = 0;
            }
            if (k == static_cast<std::size_t>(-1)) break;
        }
    }
    if (o.exceptions > 0) add_exceptions(o, schema, w.users);
    w.users.normalize(schema);
    return w;
}

} // namespace rapport

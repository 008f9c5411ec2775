// Seeded random domains and rule bases for property tests.
#pragma once

#include "rules/domain.hpp"
#include "rules/rule_base.hpp"

#include <algorithm>
#include <random>
#include <set>
#include <string>
#include <tuple>

namespace rapport::testing {

class RandomModels {
public:
    explicit RandomModels(std::uint64_t seed)
        : rng_(seed) {}

    std::size_t uniform(std::size_t lo, std::size_t hi) {
        return std::uniform_int_distribution<std::size_t>(lo, hi)(rng_);
    }
    bool chance(double p) { return std::bernoulli_distribution(p)(rng_); }
    std::mt19937_64& rng() { return rng_; }

    Comments comments() {
        Comments c;
        if (chance(0.2))
            c.before.push_back("# note " + std::to_string(uniform(0, 999)) + " caf\xC3\xA9");
        if (chance(0.15)) c.after = "# after " + std::to_string(uniform(0, 99));
        return c;
    }

    BlockComments block_comments() {
        BlockComments b;
        b.head = comments();
        if (chance(0.1)) b.tail.push_back("# tail");
        if (chance(0.1)) b.close.after = "# closed";
        return b;
    }

    Attribute attribute(const std::string& name) {
        Attribute a;
        a.name = name;
        const std::size_t n = uniform(1, 5);
        for (std::size_t v = 0; v < n; ++v)
            a.values.push_back(name + "_v" + std::to_string(v));
        a.comments = comments();
        return a;
    }

    Domain domain() {
        Domain d;
        d.has_profile_block = chance(0.9);
        const std::size_t profile = d.has_profile_block ? uniform(0, 3) : 0;
        for (std::size_t i = 0; i < profile; ++i)
            d.profile.push_back(attribute("p" + std::to_string(i)));
        if (d.has_profile_block) d.profile_comments = block_comments();
        const std::size_t feedback = uniform(1, 3);
        for (std::size_t i = 0; i < feedback; ++i)
            d.feedback.push_back({"f" + std::to_string(i), unit_value(), comments()});
        d.feedback_comments = block_comments();
        const std::size_t activities = uniform(1, 2);
        for (std::size_t a = 0; a < activities; ++a) {
            Activity act;
            act.name = "act" + std::to_string(a);
            act.has_context_block = chance(0.8);
            const std::size_t context = act.has_context_block ? uniform(0, 3) : 0;
            for (std::size_t i = 0; i < context; ++i)
                act.context.push_back(attribute("c" + std::to_string(a) + "_" + std::to_string(i)));
            const std::size_t phases = uniform(1, 4);
            for (std::size_t p = 0; p < phases; ++p) {
                Phase phase;
                phase.name = "ph" + std::to_string(p);
                const std::size_t actions = uniform(1, 4);
                for (std::size_t k = 0; k < actions; ++k) {
                    phase.actions.push_back(act.actions.size());
                    act.actions.push_back({"do_" + std::to_string(p) + "_" + std::to_string(k), p});
                }
                phase.comments = comments();
                act.phases.push_back(std::move(phase));
            }
            act.comments = block_comments();
            if (act.has_context_block) act.context_comments = block_comments();
            d.activities.push_back(std::move(act));
        }
        if (chance(0.2)) d.end_comments.push_back("# the end");
        // Dynamics, once every activity is in place (their conditions are over its schema).
        for (std::size_t a = 0; a < d.activities.size(); ++a) {
            const Schema schema(d, a);
            std::set<std::pair<std::size_t, std::vector<ValueMask>>> seen;
            for (std::size_t k = uniform(0, 3); k > 0 && !d.activities[a].context.empty(); --k) {
                Statement after = dynamic(schema);
                std::vector<ValueMask> key;
                for (std::size_t i = 0; i < schema.size(); ++i)
                    key.push_back(after.condition.mask(i));
                if (!seen.insert({after.action, key}).second) continue;
                d.activities[a].dynamics.push_back(std::move(after));
            }
            std::stable_sort(d.activities[a].dynamics.begin(), d.activities[a].dynamics.end(),
                             [&](const Statement& x, const Statement& y) {
                                 return canonical_less(schema, x, y);
                             });
        }
        return d;
    }

    // Either a short decimal or an arbitrary double, so that shortest round-trip printing is
    // exercised on hard values too.
    double unit_value() {
        if (chance(0.5)) return static_cast<double>(static_cast<int>(uniform(0, 16)) - 8) / 8.0;
        const double v = std::uniform_real_distribution<double>(-1.0, 1.0)(rng_);
        return v == 0.0 ? 0.0 : v;
    }

    // An `after` statement changing one or two context attributes.
    Statement dynamic(const Schema& schema) {
        Statement s;
        s.kind = StatementKind::after;
        s.action = uniform(0, schema.activity().actions.size() - 1);
        s.condition = condition(schema);
        s.comments = comments();
        const std::size_t first = schema.profile_size();
        std::set<std::size_t> attributes;
        for (std::size_t k = uniform(1, 2); k > 0; --k)
            attributes.insert(uniform(first, schema.size() - 1));
        for (const std::size_t x : attributes) {
            Effect e{x, {}};
            const std::size_t n = uniform(1, schema.cardinality(x));
            std::vector<std::size_t> values(schema.cardinality(x));
            for (std::size_t v = 0; v < values.size(); ++v)
                values[v] = v;
            std::shuffle(values.begin(), values.end(), rng_);
            values.resize(n);
            std::sort(values.begin(), values.end());
            // Probabilities in eighths, so that they sum to 1 exactly.
            std::size_t left = 8;
            for (std::size_t k = 0; k < n; ++k) {
                const std::size_t eighths = k + 1 == n ? left : uniform(1, left - (n - k - 1));
                left -= eighths;
                e.outcomes.emplace_back(values[k], static_cast<double>(eighths) / 8.0);
            }
            s.effects.push_back(std::move(e));
        }
        return s;
    }

    Condition condition(const Schema& schema) {
        Condition c = Condition::any(schema);
        for (std::size_t i = 0; i < schema.size(); ++i) {
            if (!chance(0.5)) continue;
            const ValueMask full = full_mask(schema.cardinality(i));
            ValueMask m = 0;
            while (m == 0)
                m = std::uniform_int_distribution<ValueMask>(0, full)(rng_) & full;
            c.set_mask(i, m);
        }
        return c;
    }

    Situation situation(const Schema& schema) {
        Situation s(schema.size());
        for (std::size_t i = 0; i < schema.size(); ++i)
            s[i] = static_cast<std::uint8_t>(uniform(0, schema.cardinality(i) - 1));
        return s;
    }

    // With `users`, some forbid, reward and like statements are about one user.
    RuleBase rule_base(const Schema& schema, bool users = false) {
        RuleBase base;
        base.activity = schema.activity_index();
        base.header_comments = comments();
        std::set<std::pair<std::size_t, std::size_t>> important_done;
        std::set<std::tuple<int, std::size_t, std::string, std::vector<ValueMask>>> seen;
        const std::size_t n = uniform(0, 25);
        const std::size_t actions = schema.activity().actions.size();
        for (std::size_t k = 0; k < n; ++k) {
            Statement s;
            s.kind = static_cast<StatementKind>(
                uniform(0, schema.size() > schema.profile_size() ? 4 : 3));
            if (s.kind == StatementKind::after) {
                Statement after = dynamic(schema);
                std::vector<ValueMask> key;
                for (std::size_t i = 0; i < schema.size(); ++i)
                    key.push_back(after.condition.mask(i));
                if (!seen.insert(std::make_tuple(static_cast<int>(after.kind), after.action,
                                                 std::string(), key))
                         .second)
                    continue;
                base.statements.push_back(std::move(after));
                continue;
            }
            s.action = uniform(0, actions - 1);
            s.comments = comments();
            if (s.kind == StatementKind::important) {
                if (schema.size() == 0 || !important_done.insert({s.action, 0}).second) continue;
                for (std::size_t i = 0; i < schema.size(); ++i)
                    if (chance(0.5)) s.attributes.push_back(i);
                if (s.attributes.empty()) s.attributes.push_back(uniform(0, schema.size() - 1));
            } else {
                s.condition = condition(schema);
                if (users && chance(0.5)) s.user = chance(0.5) ? "u1" : "ann.b@home-2";
                std::vector<ValueMask> key;
                for (std::size_t i = 0; i < schema.size(); ++i)
                    key.push_back(s.condition.mask(i));
                if (!seen.insert(std::make_tuple(static_cast<int>(s.kind), s.action, s.user, key))
                         .second)
                    continue;
                if (s.kind == StatementKind::reward) s.value = unit_value();
            }
            base.statements.push_back(std::move(s));
        }
        if (chance(0.2)) base.end_comments.push_back("# end of rules");
        base.normalize(schema);
        return base;
    }

private:
    std::mt19937_64 rng_;
};

} // namespace rapport::testing

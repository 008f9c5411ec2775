// Generated workloads for the benchmarks: domains of a chosen size, random rule bases, random
// sparse MDPs. Seeded, so every run measures the same work.
#pragma once

#include "engine/mdp.hpp"
#include "grammar/reader.hpp"
#include "rules/domain.hpp"
#include "rules/rule_base.hpp"

#include <random>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

namespace rapport::bench {

// A domain whose attributes have the given numbers of values (the first `profile` of them in
// the profile), one activity of `phases` phases of `actions_per_phase` actions each.
inline Domain make_domain(const std::vector<std::size_t>& cardinalities, std::size_t profile,
                          std::size_t phases, std::size_t actions_per_phase) {
    auto attribute = [&](std::size_t i) {
        std::string text = "    a" + std::to_string(i) + ":";
        for (std::size_t v = 0; v < cardinalities[i]; ++v)
            text += std::string(v ? " |" : "") + " v" + std::to_string(v);
        return text + "\n";
    };
    std::string text = "profile {\n";
    for (std::size_t i = 0; i < profile; ++i)
        text += attribute(i);
    text += "}\nfeedback {\n    yes = +1\n    no = -1\n}\nactivity task {\n    context {\n";
    for (std::size_t i = profile; i < cardinalities.size(); ++i)
        text += attribute(i);
    text += "    }\n";
    for (std::size_t p = 0; p < phases; ++p) {
        text += "    phase p" + std::to_string(p) + ":";
        for (std::size_t a = 0; a < actions_per_phase; ++a)
            text +=
                std::string(a ? " |" : "") + " act" + std::to_string(p) + "_" + std::to_string(a);
        text += "\n";
    }
    text += "}\n";
    Diagnostics diagnostics;
    auto domain = grammar::read_domain({"<bench>", text}, diagnostics);
    if (!domain) throw std::logic_error("bench domain does not parse");
    return *domain;
}

// `n` reward rules of mixed specificity: each tests 0 to `max_tests` attributes, with one value
// or a set of values, over a random action.
inline RuleBase make_rules(const Schema& schema, std::size_t n, std::size_t max_tests,
                           std::uint64_t seed) {
    std::mt19937_64 rng(seed);
    auto uniform = [&](std::size_t lo, std::size_t hi) {
        return std::uniform_int_distribution<std::size_t>(lo, hi)(rng);
    };
    RuleBase rules;
    rules.activity = schema.activity_index();
    const std::size_t actions = schema.activity().actions.size();
    // A rule file may not repeat a rule (same action and condition), so repeats are drawn again.
    std::set<std::pair<std::size_t, std::vector<ValueMask>>> seen;
    while (rules.statements.size() < n) {
        Statement s;
        s.kind = StatementKind::reward;
        s.action = uniform(0, actions - 1);
        s.condition = Condition::any(schema);
        const std::size_t tests = uniform(0, std::min(max_tests, schema.size()));
        for (std::size_t t = 0; t < tests; ++t) {
            const std::size_t attribute = uniform(0, schema.size() - 1);
            const std::size_t values = schema.cardinality(attribute);
            ValueMask mask = ValueMask{1} << uniform(0, values - 1);
            if (values > 2 && uniform(0, 2) == 0) mask |= ValueMask{1} << uniform(0, values - 1);
            s.condition.set_mask(attribute, mask);
        }
        s.value = static_cast<double>(uniform(0, 200)) / 100.0 - 1.0;
        std::vector<ValueMask> masks(schema.size());
        for (std::size_t i = 0; i < schema.size(); ++i)
            masks[i] = s.condition.mask(i);
        if (!seen.emplace(s.action, std::move(masks)).second) continue;
        rules.statements.push_back(std::move(s));
    }
    return rules;
}

// A random sparse MDP: every state has `actions` choices, each with `successors` distinct
// random successors of random probabilities, and a reward in [-1, 1]. The successors are drawn
// from the first `successor_states` states (all of them if 0).
inline engine::Mdp make_random_mdp(std::uint64_t states, std::size_t actions,
                                   std::size_t successors, std::uint64_t seed,
                                   std::uint64_t successor_states = 0) {
    if (successor_states == 0) successor_states = states;
    if (successor_states > states || successor_states < successors)
        throw std::invalid_argument("make_random_mdp: successor_states out of range");
    std::mt19937_64 rng(seed);
    std::uniform_int_distribution<std::uint64_t> next(0, successor_states - 1);
    std::uniform_real_distribution<double> unit(0, 1);
    engine::MdpBuilder builder(states, actions);
    std::vector<std::pair<std::uint64_t, double>> row(successors);
    for (std::uint64_t s = 0; s < states; ++s)
        for (std::size_t a = 0; a < actions; ++a) {
            double total = 0;
            for (std::size_t k = 0; k < successors; ++k) {
                std::uint64_t j = next(rng);
                for (std::size_t m = 0; m < k; ++m)
                    if (row[m].first == j) {
                        j = next(rng);
                        m = SIZE_MAX; // start the check again with the new draw
                    }
                row[k] = {j, 0.1 + unit(rng)};
                total += row[k].second;
            }
            for (auto& [j, p] : row)
                p /= total;
            builder.add_choice(s, a, 2 * unit(rng) - 1, row);
        }
    return builder.build();
}

} // namespace rapport::bench

#include "engine/profile_completion.hpp"

#include "engine/compiler.hpp"
#include "kb/knowledge_base.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <string>

namespace rapport::engine {

namespace {

// The number of combinations of the attributes' values, refused beyond max_completions.
std::size_t combinations(const Schema& schema, const std::vector<std::size_t>& attributes) {
    std::size_t n = 1;
    for (const std::size_t a : attributes) {
        n *= schema.cardinality(a);
        if (n > max_completions)
            throw CompletionLimitError("the unknown profile values have more than " +
                                       std::to_string(max_completions) +
                                       " combinations; give some of them");
    }
    return n;
}

// Sets the attributes to combination k (mixed radix, the first attribute fastest).
void fill(const Schema& schema, const std::vector<std::size_t>& attributes, std::size_t k,
          Situation& situation) {
    for (const std::size_t a : attributes) {
        situation[a] = static_cast<std::uint8_t>(k % schema.cardinality(a));
        k /= schema.cardinality(a);
    }
}

} // namespace

std::vector<AttributeBelief> complete_profile(const Schema& schema, const RuleBase& rules,
                                              const std::vector<std::size_t>& unknown,
                                              const std::vector<FeedbackReward>& answers,
                                              double flip) {
    if (!(flip > 0 && flip < 0.5))
        throw std::invalid_argument("the flip probability must be in (0, 0.5)");
    const std::size_t n = combinations(schema, unknown);
    const Activity& activity = schema.activity();
    // Log-likelihoods: a product of many answers underflows.
    std::vector<double> log_p(n, 0.0);
    for (const auto& r : answers) {
        const std::size_t phase = activity.actions[r.action].phase;
        const bool yes = r.value >= 0;
        Situation s = r.situation;
        for (std::size_t k = 0; k < n; ++k) {
            fill(schema, unknown, k, s);
            // The values this reward's own trace gave stay.
            for (const std::size_t a : unknown)
                if (r.situation[a] != unknown_value) s[a] = r.situation[a];
            // An attribute unknown here but not in the latest trace: this answer says nothing.
            if (has_unknown(s)) continue;
            double reward = 0;
            for (const auto& e : evaluate_phase(schema, rules, s, phase, Combine::most_specific))
                if (e.action == r.action) reward = e.reward;
            // Predicting nothing is 1/2 (either answer alike), against 1 - flip and flip.
            log_p[k] += std::log(reward == 0 ? 0.5 : (reward > 0) == yes ? 1 - flip : flip);
        }
    }
    const double top = *std::max_element(log_p.begin(), log_p.end());
    std::vector<double> p(n);
    double total = 0;
    for (std::size_t k = 0; k < n; ++k)
        total += p[k] = std::exp(log_p[k] - top);
    std::vector<AttributeBelief> out;
    for (const std::size_t a : unknown)
        out.push_back({a, std::vector<double>(schema.cardinality(a), 0.0)});
    Situation s(schema.size(), 0);
    for (std::size_t k = 0; k < n; ++k) {
        fill(schema, unknown, k, s);
        for (std::size_t i = 0; i < unknown.size(); ++i)
            out[i].probability[s[unknown[i]]] += p[k] / total;
    }
    return out;
}

std::vector<Completion> completions(const Schema& schema, const Situation& situation,
                                    const std::vector<AttributeBelief>& beliefs) {
    std::vector<std::size_t> unknown;
    for (std::size_t a = 0; a < schema.profile_size(); ++a)
        if (situation[a] == unknown_value) unknown.push_back(a);
    const std::size_t n = combinations(schema, unknown);
    std::vector<Completion> out;
    Situation s = situation;
    for (std::size_t k = 0; k < n; ++k) {
        fill(schema, unknown, k, s);
        double p = 1;
        for (const std::size_t a : unknown) {
            const auto it =
                std::find_if(beliefs.begin(), beliefs.end(),
                             [&](const AttributeBelief& b) { return b.attribute == a; });
            p *= it == beliefs.end() || it->probability.size() != schema.cardinality(a)
                     ? 1.0 / static_cast<double>(schema.cardinality(a))
                     : it->probability[s[a]];
        }
        if (p > 0) out.push_back({s, p});
    }
    return out;
}

namespace {
// What profile completion needs of a user: the attributes their latest trace leaves unknown and
// their feedback rewards in the activity.
struct UserAnswers {
    std::vector<std::size_t> unknown;
    std::vector<FeedbackReward> answers;

    void add(const Trace& t, const Schema& schema) {
        unknown.clear();
        for (std::size_t a = 0; a < schema.profile_size(); ++a)
            if (std::none_of(t.profile.begin(), t.profile.end(),
                             [&](const auto& p) { return p.first == schema.attribute(a).name; }))
                unknown.push_back(a);
        if (t.activity != schema.activity().name) return;
        for (auto& r : extract_feedback_rewards(t, schema.domain()))
            answers.push_back(std::move(r));
    }
};

// What is stored of the user: by attribute, the likeliest value first (equal ones in the
// domain's order); nothing when the profile is whole or beyond max_completions.
std::vector<kb::InferredValue> inferred_values(const Schema& schema, const RuleBase& rules,
                                               const UserAnswers& u) {
    std::vector<kb::InferredValue> inferred;
    if (u.unknown.empty()) return inferred;
    try {
        for (const auto& b : complete_profile(schema, rules, u.unknown, u.answers)) {
            const Attribute& attribute = schema.attribute(b.attribute);
            std::vector<std::size_t> order(b.probability.size());
            for (std::size_t v = 0; v < order.size(); ++v)
                order[v] = v;
            std::stable_sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) {
                return b.probability[x] > b.probability[y];
            });
            for (const std::size_t v : order)
                inferred.push_back({attribute.name, attribute.values[v], b.probability[v]});
        }
    } catch (const CompletionLimitError&) {
        inferred.clear();
    }
    return inferred;
}

UserAnswers answers_of(kb::KnowledgeBase& kb, const Schema& schema, const std::string& user) {
    UserAnswers u;
    kb.for_each_trace_of(user, [&](const Trace& t) { u.add(t, schema); });
    return u;
}
} // namespace

std::size_t infer_profiles(kb::KnowledgeBase& kb, const Schema& schema, const RuleBase& rules) {
    std::map<std::string, UserAnswers> users;
    kb.for_each_trace([&](const Trace& t) { users[t.user].add(t, schema); });
    std::size_t count = 0;
    for (const auto& [name, u] : users) {
        if (!u.unknown.empty()) ++count;
        kb.set_inferred(name, inferred_values(schema, rules, u));
    }
    return count;
}

bool infer_profile(kb::KnowledgeBase& kb, const Schema& schema, const RuleBase& rules,
                   const std::string& user) {
    const UserAnswers u = answers_of(kb, schema, user);
    kb.set_inferred(user, inferred_values(schema, rules, u));
    return !u.unknown.empty();
}

std::vector<FeedbackReward> user_answers(kb::KnowledgeBase& kb, const Schema& schema,
                                         const std::string& user) {
    return answers_of(kb, schema, user).answers;
}

} // namespace rapport::engine

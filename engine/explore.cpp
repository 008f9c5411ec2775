#include "engine/explore.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>

namespace rapport::engine {

namespace {

constexpr const char* expected = "expected greedy, epsilon:E (E a number in [0, 1]) or thompson";

// The planner's tie tolerance (engine/planner.hpp, robot/robot.cpp).
bool tied(double q, double best) {
    return q >= best - 1e-9 * (1 + std::abs(best));
}

// One sampled value per open action: a posterior draw of its immediate reward plus the rest of
// its value; the index of the largest (the first on an exact tie).
std::size_t thompson_pick(const std::vector<OpenAction>& open, std::mt19937_64& random) {
    std::size_t best = 0;
    double top = 0;
    for (std::size_t k = 0; k < open.size(); ++k) {
        const double sampled = 2 * sample_chance(open[k].posterior, random) - 1;
        const double value = open[k].q - open[k].reward + sampled;
        if (k == 0 || value > top) {
            best = k;
            top = value;
        }
    }
    return best;
}

} // namespace

Exploration parse_exploration(std::string_view text) {
    const auto found = std::string(expected) + ", found '" + std::string(text) + "'";
    if (text == "greedy") return {};
    if (text == "thompson") return {Exploration::Kind::thompson, 0};
    if (!text.starts_with("epsilon:")) throw std::invalid_argument(found);
    const std::string_view number = text.substr(8);
    double e = 0;
    const auto [end, ec] = std::from_chars(number.data(), number.data() + number.size(), e);
    if (number.empty() || ec != std::errc() || end != number.data() + number.size() ||
        !std::isfinite(e) || e < 0 || e > 1)
        throw std::invalid_argument("expected epsilon:E with E a number in [0, 1] (as "
                                    "epsilon:0.1), found '" +
                                    std::string(text) + "'");
    return {Exploration::Kind::epsilon, e};
}

std::string exploration_name(const Exploration& exploration) {
    switch (exploration.kind) {
    case Exploration::Kind::greedy:
        return "greedy";
    case Exploration::Kind::thompson:
        return "thompson";
    case Exploration::Kind::epsilon:
        break;
    }
    char text[40];
    std::snprintf(text, sizeof text, "epsilon:%g", exploration.epsilon);
    return text;
}

std::vector<OpenAction> open_actions(const PhasePlan& plan, const std::vector<bool>& refused,
                                     const std::vector<learn::ChancePosterior>* posteriors) {
    std::vector<OpenAction> open;
    for (std::size_t k = 0; k < plan.actions.size(); ++k) {
        const auto& a = plan.actions[k];
        if (!a.valid || (a.action < refused.size() && refused[a.action])) continue;
        open.push_back({a.action, plan.q[k], a.reward,
                        posteriors ? (*posteriors)[a.action] : learn::ChancePosterior{}, 0});
    }
    return open;
}

std::vector<OpenAction>
expected_open(const std::vector<Completion>& completions,
              const std::function<std::vector<OpenAction>(const Situation&)>& open_in,
              double flip) {
    // Per action of `open`: the weight of the completions, their chance of a yes, and the
    // entropy of the answer within each, weighed.
    struct Answer {
        double weight = 0, yes = 0, entropy = 0;
    };
    const auto entropy = [](double p) {
        return p <= 0 || p >= 1 ? 0.0 : -p * std::log(p) - (1 - p) * std::log(1 - p);
    };
    std::vector<OpenAction> open;
    std::vector<Answer> answers;
    for (std::size_t c = 0; c < completions.size(); ++c) {
        const double p = completions[c].probability;
        const auto one = open_in(completions[c].situation);
        if (c == 0) {
            open = one;
            for (auto& o : open)
                o.q = o.reward = 0;
            answers.assign(open.size(), {});
        }
        for (std::size_t k = 0; k < open.size();) {
            const auto x = std::find_if(one.begin(), one.end(), [&](const OpenAction& y) {
                return y.action == open[k].action;
            });
            if (x == one.end()) { // closed in this completion
                open.erase(open.begin() + static_cast<std::ptrdiff_t>(k));
                answers.erase(answers.begin() + static_cast<std::ptrdiff_t>(k));
                continue;
            }
            open[k].q += p * x->q;
            open[k].reward += p * x->reward;
            const double yes = x->reward == 0 ? 0.5 : x->reward > 0 ? 1 - flip : flip;
            answers[k].weight += p;
            answers[k].yes += p * yes;
            answers[k].entropy += p * entropy(yes);
            ++k;
        }
    }
    for (std::size_t k = 0; k < open.size(); ++k)
        if (const Answer& a = answers[k]; a.weight > 0)
            open[k].information = std::max(0.0, entropy(a.yes / a.weight) - a.entropy / a.weight);
    return open;
}

std::mt19937_64 decision_stream(std::uint64_t seed) {
    return std::mt19937_64(seed ^ 0x9E3779B97F4A7C15ULL);
}

std::vector<std::size_t> greedy_ties(const std::vector<OpenAction>& open) {
    double best = -INFINITY;
    for (const auto& a : open)
        best = std::max(best, a.q);
    std::vector<std::size_t> ties;
    double most = 0;
    for (std::size_t k = 0; k < open.size(); ++k)
        if (tied(open[k].q, best)) {
            ties.push_back(k);
            most = std::max(most, open[k].information);
        }
    std::erase_if(ties, [&](std::size_t k) { return !tied(open[k].information, most); });
    return ties;
}

double sample_chance(const learn::ChancePosterior& posterior, std::mt19937_64& random) {
    double alpha = 1, beta = 1;
    if (!posterior.empty()) {
        // The component by its weight; the last one takes what rounding leaves.
        const double u = std::uniform_real_distribution<double>(0, 1)(random);
        double cumulative = 0;
        const learn::BetaComponent* pick = &posterior.back();
        for (const auto& c : posterior)
            if ((cumulative += c.weight) > u) {
                pick = &c;
                break;
            }
        alpha = pick->alpha;
        beta = pick->beta;
    }
    // Beta(a, b) as X / (X + Y) of two Gamma draws.
    const double x = std::gamma_distribution<double>(alpha, 1)(random);
    const double y = std::gamma_distribution<double>(beta, 1)(random);
    // Both can underflow to 0 for parameters far below 1: then either end is as likely as its
    // share of the prior.
    if (x + y == 0)
        return std::uniform_real_distribution<double>(0, 1)(random) < alpha / (alpha + beta);
    return x / (x + y);
}

Choice choose(const Exploration& exploration, const std::vector<OpenAction>& open,
              std::mt19937_64& random, Ties ties, std::size_t draws) {
    if (open.empty()) throw std::invalid_argument("no open action to choose from");
    const std::size_t n = open.size();
    Choice choice;
    choice.distribution.assign(n, 0);
    if (exploration.kind == Exploration::Kind::thompson) {
        choice.index = thompson_pick(open, random);
        // The estimate: the decision's own draw and `draws` more from a generator seeded by the
        // caller's, so that the estimate does not depend on the choice made and the caller's
        // stream moves by one number only.
        std::mt19937_64 monte_carlo(random());
        choice.distribution[choice.index] = 1;
        for (std::size_t d = 0; d < draws; ++d)
            ++choice.distribution[thompson_pick(open, monte_carlo)];
        const double total = static_cast<double>(draws + 1);
        for (double& p : choice.distribution)
            p /= total;
        choice.probability = choice.distribution[choice.index];
        choice.estimated = true;
        choice.standard_error = std::sqrt(choice.probability * (1 - choice.probability) / total);
        return choice;
    }
    const auto best = greedy_ties(open);
    const double e = exploration.kind == Exploration::Kind::epsilon ? exploration.epsilon : 0;
    // Greedy's share, over its ties.
    const double per_tie = (1 - e) / (ties == Ties::uniform ? static_cast<double>(best.size()) : 1);
    for (std::size_t k = 0; k < n; ++k)
        choice.distribution[k] = e / static_cast<double>(n);
    if (ties == Ties::uniform)
        for (const std::size_t k : best)
            choice.distribution[k] += per_tie;
    else
        choice.distribution[best.front()] += per_tie;
    // A certain coin is not tossed: epsilon:0 draws as greedy does.
    const bool uniform = e >= 1 || (e > 0 && std::bernoulli_distribution(e)(random));
    if (uniform)
        choice.index = std::uniform_int_distribution<std::size_t>(0, n - 1)(random);
    else if (ties == Ties::uniform)
        choice.index = best[std::uniform_int_distribution<std::size_t>(0, best.size() - 1)(random)];
    else
        choice.index = best.front();
    choice.probability = choice.distribution[choice.index];
    return choice;
}

} // namespace rapport::engine

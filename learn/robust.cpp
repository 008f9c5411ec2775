#include "learn/robust.hpp"
#include "learn/cells.hpp"
#include "learn/learners.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <unordered_map>

namespace rapport::learn {

namespace {

// ---------------------------------------------------------------------------------------
// Rapport's own learner. It keeps evidence, not verdicts: for every action and every candidate
// set of attributes (all sets of at most three), the yes and no counts of each combination of
// their values. Each set is weighed by how well a Beta-Bernoulli model per combination explains
// the counts (the marginal likelihood), times a prior that is uniform over the sizes of sets
// (so that many large sets do not outweigh few small ones) and that leans towards the sets
// explaining the other actions of the same phase, as a phase's actions usually depend on the
// same attributes. The heaviest set is the action's `important` statement, with a reward 2p - 1
// per combination seen, p the posterior chance of a yes. Where the evidence is still divided
// between sets, a combination of all their attributes on which their average chance differs
// from the heaviest set's gets a reward of its own, the average: the robot does not stake a
// situation on one reading of few answers. A combination nobody has answered for is expected
// liked as often as the action's seen ones were, over the phase's guess: how often the phase's
// newly liked combinations went to an action already liked elsewhere (a Chinese restaurant),
// and to which. Everything is a function of the counts,
// which do not depend on the order of the feedback: learning incrementally equals a rebuild, one
// wrong answer weighs as one answer, and the chosen set changes when the evidence does.

class RobustLearner final : public Learner {
public:
    static constexpr std::size_t max_set = 3;
    // Each combination's prior is Beta(w/2, w/2), centred on an even chance with the weight of
    // w answers: weak, so that one answer already tells (as in the paper's learners), yet every
    // further answer counts. An action's own rate of yes would be a poor centre: the robot
    // proposes what it expects to be liked, so the rates it sees are biased towards yes.
    static constexpr double prior_weight = 0.1;
    // The share of a set's prior that follows the posterior of the phase's other actions.
    static constexpr double phase_share = 0.9;
    // Sets under this posterior weight are left out of the average chance of a yes.
    static constexpr double plausible_weight = 0.01;
    // A combination gets a reward of its own where the average differs from the heaviest set's
    // reward by more than this (on the scale of rewards, -1 to +1).
    static constexpr double divided_margin = 0.2;
    // The average is taken over the combinations of the plausible sets' attributes together;
    // a set that would take their number past this bound is left out.
    static constexpr std::size_t max_averaged_combinations = 1024;
    // An unseen combination's chance of a yes: the action's seen combinations, over a prior
    // centred on the phase's guess for the action (phase_guesses) with the weight of this many
    // combinations. Chosen on the families default, context-only, many-values, skewed and
    // large-7 of scripts/random-worlds (against 8 and 10^6, the guess alone); without a guess
    // (centred on 1/2) it is the rule before the guesses.
    static constexpr double phase_guess_weight = 2;

    RobustLearner(const Schema& schema, const RuleBase&, std::size_t memory_limit)
        : schema_(schema)
        , memory_limit_(static_cast<double>(memory_limit)) {
        const std::size_t actions = schema.activity().actions.size();
        table_bytes_ = robust_table_bytes(schema.size(), actions);
        if (table_bytes_ > memory_limit_)
            throw LearnerLimitError(
                "the robust learner would need " + gib(table_bytes_) + " for activity '" +
                schema.activity().name + "': " + count(robust_candidate_sets(schema.size())) +
                " candidate sets of at most three of its " + std::to_string(schema.size()) +
                " attributes, for each of its " + std::to_string(actions) +
                " actions; the limit is " + gib(memory_limit_) +
                " (use another algorithm, or fewer attributes)");
        // Candidate sets by size, then in declaration order: ties go to the smaller, earlier set.
        std::vector<std::vector<std::size_t>>& sets = sets_;
        sets.push_back({});
        for (std::size_t size = 1; size <= std::min(max_set, schema.size()); ++size) {
            std::vector<std::size_t> pick(size);
            std::function<void(std::size_t, std::size_t)> choose = [&](std::size_t from,
                                                                       std::size_t k) {
                if (k == size) {
                    sets.push_back(pick);
                    return;
                }
                for (std::size_t x = from; x < schema.size(); ++x) {
                    pick[k] = x;
                    choose(x + 1, k + 1);
                }
            };
            choose(0, 0);
        }
        std::vector<double> of_size(max_set + 1, 0);
        for (const auto& set : sets)
            ++of_size[set.size()];
        for (const auto& set : sets)
            log_prior_.push_back(-std::log(of_size[set.size()]));
        normalise_log(log_prior_);
        models_.resize(schema.activity().actions.size());
        for (auto& m : models_) {
            m.log_evidence.assign(sets.size(), 0);
            m.candidates.reserve(sets.size());
            for (const auto& set : sets)
                m.candidates.push_back({set, {}});
        }
    }

    void restore(const FeedbackReward& fr, const Verdict*) override { add(fr); }
    void consume(const FeedbackReward& fr, const Verdict*) override { add(fr); }

    RuleBase rule_base(Order order) const override {
        RuleBase base;
        base.activity = schema_.activity_index();
        const auto weights = set_weights();
        const auto guesses = phase_guesses();
        for (std::size_t a = 0; a < models_.size(); ++a) {
            const Model& m = models_[a];
            if (m.answers == 0) {
                // Never answered, yet the phase has liked combinations: its guess.
                if (guesses[a])
                    base.statements.push_back(
                        reward(a, Condition::any(schema_), rounded(2 * *guesses[a] - 1)));
                continue;
            }
            const Candidate& best = heaviest(a, weights[a]);
            if (!best.attributes.empty()) base.statements.push_back(important(a, best.attributes));
            // Where each cell's rule is, in case a divided combination is that very cell.
            std::unordered_map<std::uint32_t, std::size_t> cell_rule;
            for (const auto& [key, n] : best.cells) {
                cell_rule.emplace(key, base.statements.size());
                base.statements.push_back(
                    reward(a, cell_condition(best.attributes, key), rounded(2 * chance(n) - 1)));
            }
            const double unseen = unseen_chance(best, guesses[a].value_or(0.5));
            if (best.cells.size() < combinations(best.attributes))
                base.statements.push_back(
                    reward(a, Condition::any(schema_), rounded(2 * unseen - 1)));
            add_divided(base, a, best, unseen, guesses[a].value_or(0.5), weights[a], cell_rule);
        }
        if (order == Order::canonical) base.normalize(schema_);
        return base;
    }

    std::vector<Evidence> evidence() const override {
        std::vector<Evidence> out;
        const auto weights = set_weights();
        for (std::size_t a = 0; a < models_.size(); ++a) {
            if (models_[a].answers == 0) continue;
            const Candidate& best = heaviest(a, weights[a]);
            for (const auto& [key, n] : best.cells)
                out.push_back({a, cell_condition(best.attributes, key), n.yes, n.no});
        }
        return out;
    }

    // learn::robust_posteriors: per action, the mixture over the candidate sets.
    std::vector<ChancePosterior> posteriors(const Situation& situation) const {
        const auto weights = set_weights();
        const auto guesses = phase_guesses();
        std::vector<ChancePosterior> out(models_.size());
        for (std::size_t a = 0; a < models_.size(); ++a) {
            const Model& m = models_[a];
            if (m.answers == 0) {
                out[a].push_back({1, 1, 1});
                continue;
            }
            std::vector<double> w = weights[a];
            normalise_log(w);
            double kept = 0;
            for (std::size_t i = 0; i < m.candidates.size(); ++i) {
                const double weight = std::exp(w[i]);
                if (weight < 1e-9) continue;
                const Candidate& c = m.candidates[i];
                const auto it = c.cells.find(key_of(c.attributes, situation));
                if (it != c.cells.end()) {
                    out[a].push_back({weight, prior_weight / 2 + it->second.yes,
                                      prior_weight / 2 + it->second.no});
                } else {
                    double liked = 0;
                    for (const auto& [key, n] : c.cells)
                        liked += chance(n);
                    const auto seen = static_cast<double>(c.cells.size());
                    const double g = guesses[a].value_or(0.5);
                    out[a].push_back({weight, phase_guess_weight * g + liked,
                                      phase_guess_weight * (1 - g) + seen - liked});
                }
                kept += weight;
            }
            for (auto& component : out[a])
                component.weight /= kept;
        }
        return out;
    }

private:
    struct Counts {
        std::uint32_t yes = 0, no = 0;
    };
    struct Candidate {
        const std::vector<std::size_t>& attributes; // one of sets_, shared by every action
        std::unordered_map<std::uint32_t, Counts> cells;
    };
    struct Model {
        std::vector<Candidate> candidates;
        std::vector<double> log_evidence; // the log marginal likelihood of each one's counts
        std::uint64_t answers = 0;
    };

    std::size_t combinations(const std::vector<std::size_t>& attributes) const {
        std::size_t n = 1;
        for (std::size_t x : attributes)
            n *= schema_.cardinality(x);
        return n;
    }

    // The posterior chance of a yes in a combination seen with these counts.
    static double chance(Counts n) {
        return (prior_weight / 2 + n.yes) / (prior_weight + n.yes + n.no);
    }

    // A combination not yet seen is liked as often as the seen ones were, counted per
    // combination, not per answer, as the robot repeats what is liked; over a prior centred on
    // the phase's guess.
    double unseen_chance(const Candidate& c, double guess) const {
        double liked = 0;
        for (const auto& [key, n] : c.cells)
            liked += chance(n);
        return (liked + phase_guess_weight * guess) /
               (static_cast<double>(c.cells.size()) + phase_guess_weight);
    }

    // Per action, the phase's guess of its chance of a yes in a combination nobody has answered
    // for, as a Chinese restaurant: under the set that best explains the whole phase, each
    // combination in which an action was liked is a table of that action; a newly liked
    // combination goes to an action already liked elsewhere at the rate the phase's answers
    // show (each liked combination after the first, counted against whether its action had
    // been liked before), shared by how often each was liked, else to an action never liked yet.
    // A phase without a liked combination yet has no guess (nullopt): an even chance.
    std::vector<std::optional<double>> phase_guesses() const {
        std::vector<std::optional<double>> guess(models_.size());
        for (const Phase& phase : schema_.activity().phases) {
            std::vector<double> joint(log_prior_);
            for (std::size_t a : phase.actions)
                for (std::size_t i = 0; i < joint.size(); ++i)
                    joint[i] += models_[a].log_evidence[i];
            const auto set = static_cast<std::size_t>(std::max_element(joint.begin(), joint.end()) -
                                                      joint.begin());
            std::vector<double> liked(phase.actions.size(), 0);
            double tables = 0, kinds = 0;
            for (std::size_t k = 0; k < phase.actions.size(); ++k) {
                for (const auto& [key, n] : models_[phase.actions[k]].candidates[set].cells)
                    if (n.yes > n.no) ++liked[k];
                tables += liked[k];
                kinds += liked[k] > 0;
            }
            const auto actions = static_cast<double>(phase.actions.size());
            if (tables == 0) continue;
            const double again = (tables - kinds + 1) / (tables + 1);
            for (std::size_t k = 0; k < phase.actions.size(); ++k) {
                auto& g = guess[phase.actions[k]];
                if (kinds == actions)
                    g = liked[k] / tables;
                else
                    g = liked[k] > 0 ? again * liked[k] / tables : (1 - again) / (actions - kinds);
            }
        }
        return guess;
    }

    double chance_in(const Candidate& c, double unseen, const Situation& s) const {
        const auto it = c.cells.find(key_of(c.attributes, s));
        return it == c.cells.end() ? unseen : chance(it->second);
    }

    // The rewards of the combinations on which the plausible sets, averaged by weight, expect a
    // yes more or less often than the heaviest set does: each over all their attributes, so
    // that the most specific rule (the compiler's) lets it decide there.
    void add_divided(RuleBase& base, std::size_t action, const Candidate& best, double best_unseen,
                     double guess, std::vector<double> log_weights,
                     const std::unordered_map<std::uint32_t, std::size_t>& cell_rule) const {
        const Model& m = models_[action];
        normalise_log(log_weights);
        std::vector<std::size_t> order(m.candidates.size());
        for (std::size_t i = 0; i < order.size(); ++i)
            order[i] = i;
        std::stable_sort(order.begin(), order.end(), [&](std::size_t i, std::size_t j) {
            return log_weights[i] > log_weights[j];
        });
        struct Plausible {
            const Candidate* set;
            double weight, unseen;
        };
        std::vector<Plausible> plausible;
        std::vector<bool> used(schema_.size(), false);
        std::size_t together = 1; // the combinations of the used attributes
        double total = 0;
        for (const std::size_t i : order) {
            const double w = std::exp(log_weights[i]);
            if (w < plausible_weight && !plausible.empty()) break;
            const Candidate& c = m.candidates[i];
            std::size_t more = together;
            for (const std::size_t x : c.attributes)
                if (!used[x]) more *= schema_.cardinality(x);
            if (more > max_averaged_combinations) {
                if (plausible.empty()) return; // the heaviest set alone is past the bound
                continue;
            }
            together = more;
            for (const std::size_t x : c.attributes)
                used[x] = true;
            plausible.push_back({&c, w, unseen_chance(c, guess)});
            total += w;
        }
        if (plausible.size() < 2) return;
        std::vector<std::size_t> attributes;
        for (std::size_t x = 0; x < used.size(); ++x)
            if (used[x]) attributes.push_back(x);
        const bool same_cells = attributes == best.attributes;
        Situation s(schema_.size(), 0);
        for (std::size_t k = 0; k < attributes.size();) {
            double average = 0;
            for (const auto& p : plausible)
                average += p.weight / total * chance_in(*p.set, p.unseen, s);
            if (std::abs(2 * (average - chance_in(best, best_unseen, s))) > divided_margin) {
                const double value = rounded(2 * average - 1);
                const auto cell =
                    same_cells ? cell_rule.find(key_of(attributes, s)) : cell_rule.end();
                if (cell != cell_rule.end()) {
                    base.statements[cell->second].value = value;
                } else {
                    Condition c = Condition::any(schema_);
                    for (const std::size_t x : attributes)
                        c.set_mask(x, ValueMask{1} << s[x]);
                    base.statements.push_back(reward(action, std::move(c), value));
                }
            }
            // The next combination, the first attribute the lowest digit.
            for (k = 0; k < attributes.size(); ++k) {
                if (++s[attributes[k]] < schema_.cardinality(attributes[k])) break;
                s[attributes[k]] = 0;
            }
        }
    }

    // Four decimals are all a reader needs; the evidence itself is kept exactly.
    static double rounded(double value) { return std::round(value * 1e4) / 1e4; }

    const Candidate& heaviest(std::size_t action, const std::vector<double>& weights) const {
        return models_[action].candidates[static_cast<std::size_t>(
            std::max_element(weights.begin(), weights.end()) - weights.begin())];
    }

    static void normalise_log(std::vector<double>& v) {
        const double top = *std::max_element(v.begin(), v.end());
        double sum = 0;
        for (double x : v)
            sum += std::exp(x - top);
        const double log_sum = top + std::log(sum);
        for (double& x : v)
            x -= log_sum;
    }

    // The log marginal likelihood of one combination's counts, against none.
    static double log_evidence(Counts n) {
        constexpr double half = prior_weight / 2;
        return std::lgamma(half + n.yes) + std::lgamma(half + n.no) -
               std::lgamma(prior_weight + n.yes + n.no) - 2 * std::lgamma(half) +
               std::lgamma(prior_weight);
    }

    // A combination of values of `attributes`, as a number in mixed radix (the first attribute
    // the lowest digit); below 64^3, as an attribute has at most 64 values.
    std::uint32_t key_of(const std::vector<std::size_t>& attributes, const Situation& s) const {
        std::uint32_t key = 0;
        for (std::size_t k = attributes.size(); k-- > 0;)
            key = key * static_cast<std::uint32_t>(schema_.cardinality(attributes[k])) +
                  s[attributes[k]];
        return key;
    }

    Condition cell_condition(const std::vector<std::size_t>& attributes, std::uint32_t key) const {
        Condition c = Condition::any(schema_);
        for (std::size_t x : attributes) {
            const auto cardinality = static_cast<std::uint32_t>(schema_.cardinality(x));
            c.set_mask(x, ValueMask{1} << (key % cardinality));
            key /= cardinality;
        }
        return c;
    }

    void add(const FeedbackReward& fr) {
        Model& m = models_[fr.action];
        // Each answer adds at most one entry per candidate set, and uses each table: refuse
        // before the entries could pass the bound, not after.
        const double most =
            table_bytes_ +
            static_cast<double>(used_tables_ + (m.answers == 0 ? m.candidates.size() : 0)) *
                robust_bytes_per_used_table +
            static_cast<double>(cells_ + m.candidates.size()) * robust_bytes_per_cell;
        if (most > memory_limit_)
            throw LearnerLimitError(
                "the robust learner's counts for activity '" + schema_.activity().name +
                "' would pass the limit of " + gib(memory_limit_) + " after " +
                count(static_cast<double>(answers_)) + " feedback rewards (" +
                count(static_cast<double>(cells_)) + " combinations counted over " +
                count(static_cast<double>(m.candidates.size())) +
                " candidate sets per action); use another algorithm, or fewer attributes");
        if (m.answers == 0) used_tables_ += m.candidates.size();
        ++m.answers;
        ++answers_;
        const bool yes = positive(fr.value);
        for (std::size_t i = 0; i < m.candidates.size(); ++i) {
            Candidate& c = m.candidates[i];
            const std::size_t before = c.cells.size();
            Counts& n = c.cells[key_of(c.attributes, fr.situation)];
            cells_ += c.cells.size() - before;
            m.log_evidence[i] -= log_evidence(n);
            (yes ? n.yes : n.no)++;
            m.log_evidence[i] += log_evidence(n);
        }
    }

    // 1.5e9 as "1.4 GiB", 5e6 as "4.77 MiB".
    static std::string gib(double bytes) {
        const bool large = bytes >= (1u << 30);
        char out[32];
        std::snprintf(out, sizeof out, "%.3g %s", bytes / (large ? 1u << 30 : 1u << 20),
                      large ? "GiB" : "MiB");
        return out;
    }
    // 4526 as "4,526".
    static std::string count(double n) {
        std::string digits = std::to_string(static_cast<unsigned long long>(n));
        for (std::size_t i = digits.size(); i > 3; i -= 3)
            digits.insert(i - 3, ",");
        return digits;
    }

    // Per action, the log posterior weight of each candidate set, up to a constant: its evidence
    // times a prior mixed from the size prior and the posterior of the phase's other actions.
    std::vector<std::vector<double>> set_weights() const {
        std::vector<std::vector<double>> weights(models_.size());
        for (const Phase& phase : schema_.activity().phases) {
            std::vector<double> joint(log_prior_);
            for (std::size_t a : phase.actions)
                for (std::size_t i = 0; i < joint.size(); ++i)
                    joint[i] += models_[a].log_evidence[i];
            for (std::size_t a : phase.actions) {
                const auto& own = models_[a].log_evidence;
                std::vector<double> others(joint.size());
                for (std::size_t i = 0; i < joint.size(); ++i)
                    others[i] = joint[i] - own[i];
                normalise_log(others);
                std::vector<double> w(joint.size());
                for (std::size_t i = 0; i < w.size(); ++i)
                    w[i] = own[i] + std::log((1 - phase_share) * std::exp(log_prior_[i]) +
                                             phase_share * std::exp(others[i]));
                weights[a] = std::move(w);
            }
        }
        return weights;
    }

    const Schema& schema_;
    double memory_limit_;
    double table_bytes_ = 0;                     // the memory model's fixed part
    std::size_t cells_ = 0;                      // the entries of every count table
    std::size_t used_tables_ = 0;                // the tables of the actions with feedback
    std::size_t answers_ = 0;                    // fed so far
    std::vector<std::vector<std::size_t>> sets_; // the candidate sets, before models_
    std::vector<Model> models_;
    std::vector<double> log_prior_; // per candidate set, normalised
};

} // namespace

double robust_candidate_sets(std::size_t attributes) {
    const auto n = static_cast<double>(attributes);
    return 1 + n + n * (n - 1) / 2 + n * (n - 1) * (n - 2) / 6;
}

double robust_table_bytes(std::size_t attributes, std::size_t actions) {
    // Per set, shared by the actions: its attributes, prior and the weights' scratch space.
    constexpr double per_set = 96;
    return robust_candidate_sets(attributes) *
           (per_set + static_cast<double>(actions) * robust_bytes_per_set);
}

std::optional<std::vector<ChancePosterior>> robust_posteriors(const Learner& learner,
                                                              const Situation& situation) {
    const auto* robust = dynamic_cast<const RobustLearner*>(&learner.group());
    if (!robust) return std::nullopt;
    return robust->posteriors(situation);
}

std::unique_ptr<Learner> make_robust_learner(const Schema& schema, const RuleBase& initial,
                                             std::size_t memory_limit) {
    return std::make_unique<RobustLearner>(schema, initial, memory_limit);
}

} // namespace rapport::learn

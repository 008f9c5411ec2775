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
// and to which. A yes in a situation is also evidence about the phase's actions not answered
// there: a no, weighed by how often, as the phase's answers show, an action answered where
// another was liked was not liked itself (near 1 where each situation likes one action, 0
// where they like several). Everything is a function of the counts,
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
        const auto& phases = schema.activity().phases;
        phases_.resize(phases.size());
        for (std::size_t p = 0; p < phases.size(); ++p)
            for (std::size_t k = 0; k < phases[p].actions.size(); ++k) {
                models_[phases[p].actions[k]].phase = p;
                models_[phases[p].actions[k]].in_phase = k;
            }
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
        const auto inferred_weights = exclusive_weights();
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
            const double inferred = inferred_weights[m.phase];
            if (!best.attributes.empty()) base.statements.push_back(important(a, best.attributes));
            // Where each cell's rule is, in case a divided combination is that very cell.
            std::unordered_map<std::uint32_t, std::size_t> cell_rule;
            const double unseen = unseen_chance(best, guesses[a].value_or(0.5), inferred);
            for (const auto& [key, n] : best.cells) {
                // A combination known only by another action's yes, while the phase's answers
                // infer nothing from one, is as unseen as those without an entry.
                if (n.yes + n.no == 0 && inferred * n.other_yes == 0) continue;
                cell_rule.emplace(key, base.statements.size());
                base.statements.push_back(reward(a, cell_condition(best.attributes, key),
                                                 rounded(2 * chance(n, inferred, unseen) - 1)));
            }
            if (cell_rule.size() < combinations(best.attributes))
                base.statements.push_back(
                    reward(a, Condition::any(schema_), rounded(2 * unseen - 1)));
            add_divided(base, a, best, unseen, guesses[a].value_or(0.5), inferred, weights[a],
                        cell_rule);
        }
        if (order == Order::canonical) base.normalize(schema_);
        return base;
    }

    std::vector<Evidence> evidence() const override {
        std::vector<Evidence> out;
        const auto weights = set_weights();
        const auto inferred_weights = exclusive_weights();
        for (std::size_t a = 0; a < models_.size(); ++a) {
            if (models_[a].answers == 0) continue;
            const Candidate& best = heaviest(a, weights[a]);
            // The rule_base's cell rules: those known only by inferred no's have no answers.
            for (const auto& [key, n] : best.cells)
                if (n.yes + n.no > 0 || inferred_weights[models_[a].phase] * n.other_yes > 0)
                    out.push_back({a, cell_condition(best.attributes, key), n.yes, n.no});
        }
        return out;
    }

    // learn::robust_posteriors: per action, the mixture over the candidate sets.
    std::vector<ChancePosterior> posteriors(const Situation& situation) const {
        const auto weights = set_weights();
        const auto guesses = phase_guesses();
        const auto inferred_weights = exclusive_weights();
        std::vector<ChancePosterior> out(models_.size());
        for (std::size_t a = 0; a < models_.size(); ++a) {
            const Model& m = models_[a];
            if (m.answers == 0) {
                out[a].push_back({1, 1, 1});
                continue;
            }
            std::vector<double> w = weights[a];
            normalise_log(w);
            const double inferred = inferred_weights[m.phase];
            double kept = 0;
            for (std::size_t i = 0; i < m.candidates.size(); ++i) {
                const double weight = std::exp(w[i]);
                if (weight < 1e-9) continue;
                const Candidate& c = m.candidates[i];
                const auto it = c.cells.find(key_of(c.attributes, situation));
                if (it != c.cells.end() && it->second.yes + it->second.no > 0) {
                    const Counts n = it->second;
                    out[a].push_back({weight, prior_weight / 2 + n.yes,
                                      prior_weight / 2 + n.no + inferred * n.other_yes});
                } else {
                    const auto [liked, seen] = rate(c, inferred);
                    const double g = guesses[a].value_or(0.5);
                    double alpha = phase_guess_weight * g + liked,
                           beta = phase_guess_weight * (1 - g) + seen - liked;
                    if (it != c.cells.end() && it->second.other_yes > 0) {
                        // The unseen mean with the weight of a cell's prior, then the
                        // inferred no's: chance's mean.
                        const double scale = prior_weight / (alpha + beta);
                        alpha *= scale;
                        beta = beta * scale + inferred * it->second.other_yes;
                    }
                    out[a].push_back({weight, alpha, beta});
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
        // The yes answers to the phase's other actions in situations of this combination in
        // which this action was not answered: each a no inferred with the phase's weight.
        std::uint32_t other_yes = 0;
    };
    struct Candidate {
        const std::vector<std::size_t>& attributes; // one of sets_, shared by every action
        std::unordered_map<std::uint32_t, Counts> cells;
    };
    struct Model {
        std::vector<Candidate> candidates;
        // The log marginal likelihood of each one's answers (the inferred no's left out: they
        // would outweigh, in a phase of many actions, the answers that tell the sets apart).
        std::vector<double> log_evidence;
        std::uint64_t answers = 0;
        bool used = false;                   // its tables have counts
        std::size_t phase = 0, in_phase = 0; // its phase, and its place among the phase's actions
    };
    // Per situation of a phase, its actions' answers (yes, then no, per action of the phase).
    struct PhaseState {
        std::unordered_map<std::string, std::vector<std::uint32_t>> situations;
    };

    std::size_t combinations(const std::vector<std::size_t>& attributes) const {
        std::size_t n = 1;
        for (std::size_t x : attributes)
            n *= schema_.cardinality(x);
        return n;
    }

    // The posterior chance of a yes in a combination with these counts, each inferred no
    // weighing `inferred`; without answers of its own, the chance of an unseen one over a prior
    // of a combination's weight.
    static double chance(Counts n, double inferred, double unseen) {
        if (n.yes + n.no == 0)
            return unseen * prior_weight / (prior_weight + inferred * n.other_yes);
        return (prior_weight / 2 + n.yes) / (prior_weight + n.yes + n.no + inferred * n.other_yes);
    }

    // The combinations of a candidate set as evidence of the action's rate: each answered one
    // its chance of a yes, each known only by another action's yes a no weighing `inferred`.
    struct Rate {
        double liked = 0, seen = 0;
    };
    static Rate rate(const Candidate& c, double inferred) {
        Rate r;
        for (const auto& [key, n] : c.cells) {
            if (n.yes + n.no == 0) {
                r.seen += inferred;
                continue;
            }
            r.liked += chance(n, inferred, 0);
            r.seen += 1;
        }
        return r;
    }

    // A combination not yet seen is liked as often as the seen ones were, counted per
    // combination, not per answer, as the robot repeats what is liked; over a prior centred on
    // the phase's guess.
    static double unseen_chance(const Candidate& c, double guess, double inferred) {
        const auto [liked, seen] = rate(c, inferred);
        return (liked + phase_guess_weight * guess) / (seen + phase_guess_weight);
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
            const std::size_t set = phase_set(phase);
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

    double chance_in(const Candidate& c, double unseen, double inferred, const Situation& s) const {
        const auto it = c.cells.find(key_of(c.attributes, s));
        return it == c.cells.end() ? unseen : chance(it->second, inferred, unseen);
    }

    // The rewards of the combinations on which the plausible sets, averaged by weight, expect a
    // yes more or less often than the heaviest set does: each over all their attributes, so
    // that the most specific rule (the compiler's) lets it decide there.
    void add_divided(RuleBase& base, std::size_t action, const Candidate& best, double best_unseen,
                     double guess, double inferred, std::vector<double> log_weights,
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
            plausible.push_back({&c, w, unseen_chance(c, guess, inferred)});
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
                average += p.weight / total * chance_in(*p.set, p.unseen, inferred, s);
            if (std::abs(2 * (average - chance_in(best, best_unseen, inferred, s))) >
                divided_margin) {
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

    // The log marginal likelihood of one combination's answers, against none.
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
        const Phase& phase = schema_.activity().phases[m.phase];
        PhaseState& state = phases_[m.phase];
        const bool yes = positive(fr.value);
        const std::string where(fr.situation.begin(), fr.situation.end());
        auto seen = state.situations.find(where);
        // Each answer adds at most one entry per candidate set to its action's tables and, a
        // yes, to those of the phase's other actions, and uses their tables: refuse before the
        // entries could pass the bound, not after.
        std::size_t reached = 0, unused = 0;
        for (const std::size_t b : phase.actions)
            if (b == fr.action || yes) {
                ++reached;
                unused += !models_[b].used;
            }
        const double sets = static_cast<double>(m.candidates.size());
        const double most =
            table_bytes_ +
            (static_cast<double>(used_tables_) + static_cast<double>(unused) * sets) *
                robust_bytes_per_used_table +
            (static_cast<double>(cells_) + static_cast<double>(reached) * sets) *
                robust_bytes_per_cell +
            situation_bytes_ + (seen == state.situations.end() ? situation_bytes(phase) : 0);
        if (most > memory_limit_)
            throw LearnerLimitError(
                "the robust learner's counts for activity '" + schema_.activity().name +
                "' would pass the limit of " + gib(memory_limit_) + " after " +
                count(static_cast<double>(answers_)) + " feedback rewards (" +
                count(static_cast<double>(cells_)) + " combinations counted over " + count(sets) +
                " candidate sets per action); use another algorithm, or fewer " + "attributes");
        ++m.answers;
        ++answers_;
        if (seen == state.situations.end()) {
            seen = state.situations
                       .emplace(where, std::vector<std::uint32_t>(2 * phase.actions.size()))
                       .first;
            situation_bytes_ += situation_bytes(phase);
        }
        std::vector<std::uint32_t>& answered = seen->second; // per action: yes, no
        const auto unanswered = [&](std::size_t k) {
            return answered[2 * k] + answered[2 * k + 1] == 0;
        };
        // The others' yes here were inferred no's of this action until it answered itself.
        std::uint32_t others = 0;
        if (unanswered(m.in_phase))
            for (std::size_t k = 0; k < phase.actions.size(); ++k)
                if (k != m.in_phase) others += answered[2 * k];
        count_in(m, fr.situation, [&](Counts& n) {
            (yes ? n.yes : n.no)++;
            n.other_yes -= others;
        });
        if (yes)
            for (std::size_t k = 0; k < phase.actions.size(); ++k)
                if (k != m.in_phase && unanswered(k))
                    count_in(models_[phase.actions[k]], fr.situation,
                             [](Counts& n) { ++n.other_yes; });
        ++answered[2 * m.in_phase + (yes ? 0 : 1)];
    }

    // Changes the counts of `situation`'s combination in every candidate set of `m`, and their
    // evidence.
    template <class Change>
    void count_in(Model& m, const Situation& situation, Change change) {
        if (!m.used) {
            m.used = true;
            used_tables_ += m.candidates.size();
        }
        for (std::size_t i = 0; i < m.candidates.size(); ++i) {
            Candidate& c = m.candidates[i];
            const std::size_t before = c.cells.size();
            Counts& n = c.cells[key_of(c.attributes, situation)];
            cells_ += c.cells.size() - before;
            m.log_evidence[i] -= log_evidence(n);
            change(n);
            m.log_evidence[i] += log_evidence(n);
        }
    }

    static double situation_bytes(const Phase& phase) {
        return static_cast<double>(robust_bytes_per_situation +
                                   phase.actions.size() * robust_bytes_per_situation_action);
    }

    // The heaviest set of the phase's answers together.
    std::size_t phase_set(const Phase& phase) const {
        std::vector<double> joint(log_prior_);
        for (std::size_t a : phase.actions)
            for (std::size_t i = 0; i < joint.size(); ++i)
                joint[i] += models_[a].log_evidence[i];
        return static_cast<std::size_t>(std::max_element(joint.begin(), joint.end()) -
                                        joint.begin());
    }

    // The weight of the no inferred for an action where another action of its phase was
    // liked: the chance, as the phase's answers show, that such an action is not liked as
    // well. Under the set that best explains the phase's answers, each action answered in a
    // combination where another one was liked (more yes than no) counts, liked or not, over a
    // prior of one such action liked: 0 until the answers show one liked action per
    // combination, then towards 1.
    double exclusive_weight(const Phase& phase) const {
        const std::size_t set = phase_set(phase);
        std::unordered_map<std::uint32_t, std::uint32_t> liked;
        for (const std::size_t a : phase.actions)
            for (const auto& [key, n] : models_[a].candidates[set].cells)
                if (n.yes > n.no) ++liked[key];
        double answered = 0, both = 0;
        for (const std::size_t a : phase.actions)
            for (const auto& [key, n] : models_[a].candidates[set].cells) {
                if (n.yes + n.no == 0) continue;
                const std::uint32_t own = n.yes > n.no;
                const auto it = liked.find(key);
                if (it == liked.end() || it->second <= own) continue;
                ++answered;
                both += own;
            }
        return 1 - (both + 1) / (answered + 1);
    }

    // Per phase, exclusive_weight.
    std::vector<double> exclusive_weights() const {
        std::vector<double> out;
        for (const Phase& phase : schema_.activity().phases)
            out.push_back(exclusive_weight(phase));
        return out;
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
    double situation_bytes_ = 0;                 // the phases' situations, by the memory model
    std::vector<std::vector<std::size_t>> sets_; // the candidate sets, before models_
    std::vector<Model> models_;
    std::vector<double> log_prior_; // per candidate set, normalised
    std::vector<PhaseState> phases_;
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

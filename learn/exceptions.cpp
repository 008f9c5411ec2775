#include "learn/exceptions.hpp"

#include "learn/cells.hpp"

#include <boost/math/special_functions/beta.hpp>

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <set>
#include <tuple>
#include <unordered_map>

namespace rapport::learn {

namespace {

// The group's chance of a yes as a user's prior reads it from a group rule's value.
double group_chance(double value) {
    return std::clamp((1 + value) / 2, exception_clamp, 1 - exception_clamp);
}

// The posterior probability, Beta(a, b), that a user's chance of a yes is below 1/2 when
// `yes_side` (else above it): the other side from a rule's; 0 when it is at most 1/2.
double other_side(bool yes_side, double a, double b) {
    // A Beta's median is below 1/2 exactly when a < b: on the rule's side, the posterior puts
    // at most 1/2 on the other (what most cells say, and the incomplete beta is costly).
    if (yes_side ? a >= b : a <= b) return 0;
    const double below = boost::math::ibeta(a, b, 0.5); // P(chance < 1/2)
    return yes_side ? below : 1 - below;
}

// The same from the group's chance p as the prior, after `yes` and `no` answers of the user's.
double opposite(double p, double yes, double no) {
    return other_side(p >= 0.5, exception_prior_weight * p + yes,
                      exception_prior_weight * (1 - p) + no);
}

// The same from an even chance, Beta(1, 1), against a rule of value `value`.
double opposite_even(double value, double yes, double no) {
    return other_side(positive(value), 1 + yes, 1 + no);
}

// The log chance of `yes` and `no` answers to one action from a user who, equally likely,
// likes it or not, whatever the situation: a yes at the chance a rule of value +1 gives, or
// -1's (kept within the clamp: no taste is certain, an individual's no more than a group's).
double log_liked_or_not(double yes, double no) {
    const double likes = yes * std::log(group_chance(1)) + no * std::log(1 - group_chance(1));
    const double dislikes = yes * std::log(group_chance(-1)) + no * std::log(1 - group_chance(-1));
    const double top = std::max(likes, dislikes);
    return top + std::log(0.5 * std::exp(likes - top) + 0.5 * std::exp(dislikes - top));
}

double rounded(double value) {
    return std::round(value * 1e4) / 1e4;
}

class ExceptionLearner final : public Learner {
public:
    ExceptionLearner(const Schema& schema, std::unique_ptr<Learner> group)
        : schema_(schema)
        , group_(std::move(group))
        , answers_(schema.activity().actions.size()) {}

    // The state is the order of the feedback: restoring replays it as it was first consumed
    // (the group learner's own restore would see its final rules, not the ones each answer
    // was weighed against), and the contradictions it finds again were reported then.
    void restore(const FeedbackReward& fr, const Verdict* verdict) override {
        feed(fr, verdict);
        contradictions_.clear();
    }
    void consume(const FeedbackReward& fr, const Verdict* verdict) override { feed(fr, verdict); }

    RuleBase rule_base(Order order) const override {
        RuleBase base = group_rules();
        struct Counts {
            double yes = 0, no = 0;
        };
        // Per user and action, the cells their answers fall in: the group rules deciding there.
        std::map<std::pair<std::uint32_t, std::size_t>, std::map<const Statement*, Counts>> cells;
        std::map<std::pair<std::uint32_t, std::size_t>, Counts> anywhere;
        for (std::size_t a = 0; a < answers_.size(); ++a) {
            const View& v = view(a);
            for (std::size_t i = 0; i < answers_[a].size(); ++i) {
                const Answer& answer = answers_[a][i];
                Counts& all = anywhere[{answer.user, a}];
                (answer.yes ? all.yes : all.no) += 1;
                if (const Statement* rule = v.decides[i]) {
                    Counts& n = cells[{answer.user, a}][rule];
                    (answer.yes ? n.yes : n.no) += 1;
                }
            }
        }
        // The user's own answers, from an even chance: what decides in a phase that is theirs.
        const auto own_value = [](const Counts& n) {
            return rounded(2 * (1 + n.yes) / (2 + n.yes + n.no) - 1);
        };
        const auto add = [&](std::uint32_t user, std::size_t a, Condition c, double value) {
            Statement s = reward(a, std::move(c), value);
            s.user = users_[user];
            base.statements.push_back(std::move(s));
        };
        const std::size_t everywhere = Condition::any(schema_).coverage();
        for (std::uint32_t user = 0; user < users_.size(); ++user)
            for (const Phase& phase : schema_.activity().phases) {
                // The cells of the phase where the user's answers say the opposite of the group
                // with confidence, or that an expert kept as the user's.
                std::vector<std::pair<std::size_t, const Statement*>> exceptions;
                // The cells whose group rule other users do not support (a profile of few
                // users, a cell the user answered first): the rule says no group's taste to
                // weigh the user's answers against, so they are weighed from an even chance,
                // and where they say the opposite of the rule with confidence they decide for
                // the user in that cell. Such a cell tells nothing of the group's taste, so it
                // does not make the phase the user's.
                std::vector<std::pair<std::size_t, const Statement*>> unsupported;
                // And the phase as a whole: is the user's taste there the group's or their own?
                // The group's: each cell's rule at its chance p. Their own (as users.rules has
                // it, a user's own likes of a phase replace the group's): each action of the
                // phase liked or not, whatever the situation, either equally likely before. A
                // user whose taste is their own says no to what the group predicts in whichever
                // cell, and no cell need gather enough of it; where their own like is also the
                // group's, their yes answers there are what both tastes predict, and do not
                // count against their own (as they would against answers at random).
                double log_group = 0; // the user's answers' log chance under the group rules
                double log_own = 0;   // and under their own, summed over liked or not
                for (const std::size_t a : phase.actions) {
                    const auto it = cells.find({user, a});
                    if (it == cells.end()) continue;
                    Counts all;
                    for (const auto& [rule, n] : it->second) {
                        if (forced(user, a)) {
                            exceptions.emplace_back(a, rule);
                            continue;
                        }
                        // The group's taste is what its other users showed: a cell whose rule
                        // the user's answers alone made would count their own taste as the
                        // group's, against their taste being their own.
                        if (!supported(view(a), rule, user)) {
                            if (opposite_even(rule->value, n.yes, n.no) >= exception_confidence)
                                unsupported.emplace_back(a, rule);
                            continue;
                        }
                        const double p = group_chance(rule->value);
                        if (opposite(p, n.yes, n.no) >= exception_confidence)
                            exceptions.emplace_back(a, rule);
                        log_group += n.yes * std::log(p) + n.no * std::log(1 - p);
                        all.yes += n.yes;
                        all.no += n.no;
                    }
                    log_own += log_liked_or_not(all.yes, all.no);
                }
                // A taste of one's own is rare before any answer (odds of 1 in 19, the chance
                // of 1 - exception_confidence): the posterior must reach the same confidence.
                const double odds = exception_confidence / (1 - exception_confidence);
                const bool pooled = log_own - log_group >= 2 * std::log(odds);
                if (exceptions.empty() && !pooled) {
                    for (const auto& [a, rule] : unsupported)
                        add(user, a, rule->condition, own_value(cells[{user, a}][rule]));
                    continue;
                }
                exceptions.insert(exceptions.end(), unsupported.begin(), unsupported.end());
                // A user whose taste in a phase differs from the group's has a taste of their
                // own there (users.rules: a user's own likes of a phase replace the group's):
                // the group's rules of the phase no longer tell for them, their own answers do,
                // and an action they never answered there is an even chance, to be tried. Every
                // action gets a rule from all their answers to it, so that no cell of the phase
                // falls back to the group's rule (which would put an action they like below the
                // ones they said no to); in an exception cell, a more specific one from the
                // cell's answers.
                for (const std::size_t a : phase.actions) {
                    bool everywhere_cell = false;
                    for (const auto& [action, rule] : exceptions)
                        if (action == a) {
                            add(user, a, rule->condition, own_value(cells[{user, a}][rule]));
                            everywhere_cell =
                                everywhere_cell || rule->condition.coverage() == everywhere;
                        }
                    if (everywhere_cell) continue;
                    const auto n = anywhere.find({user, a});
                    add(user, a, Condition::any(schema_),
                        n == anywhere.end() ? 0.0 : own_value(n->second));
                }
            }
        if (order == Order::canonical) base.normalize(schema_);
        return base;
    }

    std::vector<Evidence> evidence() const override { return group_->evidence(); }
    std::optional<Statement> deciding(std::size_t action, const Situation& s) const override {
        return most_specific(group_rules(), action, s);
    }
    const Learner& group() const override { return group_->group(); }

private:
    enum class State {
        fed,    // to the group learner
        held,   // back from it, while it is its user's alone
        expert, // back from it by an exception verdict: never released
    };
    struct Answer {
        Situation situation;
        std::uint32_t user;
        bool yes;
        State state;
        std::unique_ptr<FeedbackReward> held; // what to feed if it is released
    };

    static const Statement* deciding(const std::vector<const Statement*>& rules,
                                     const Situation& s) {
        const Statement* best = nullptr;
        for (const Statement* r : rules)
            if (r->condition.matches(s) &&
                (!best || r->condition.coverage() < best->condition.coverage()))
                best = r;
        return best;
    }

    std::uint32_t user_index(const std::string& name) {
        const auto [it, fresh] =
            user_ids_.try_emplace(name, static_cast<std::uint32_t>(users_.size()));
        if (fresh) users_.push_back(name);
        return it->second;
    }

    // Whether an expert kept this user's answers to this action as their own.
    bool forced(std::uint32_t user, std::size_t action) const {
        return forced_.contains({user, action});
    }

    // The group learner's rules, built again only after it learned: the layer weighs every
    // answer against them (the deciding rule, whether it is well supported) and reads them at
    // every rule_base, far more often than they change.
    const RuleBase& group_rules() const {
        if (!group_rules_) group_rules_ = group_->rule_base(Order::any);
        return *group_rules_;
    }

    void to_group(const FeedbackReward& fr, const Verdict* verdict) {
        group_rules_.reset();
        views_.clear();
        group_->consume(fr, verdict);
        for (auto& c : group_->take_contradictions())
            contradictions_.push_back(std::move(c));
    }

    // The group rules' reading of the answers to one action: its group reward rules, the one
    // deciding each answer (answers_' order), and per rule the users who gave it an agreeing
    // answer that the group learned from. Kept while the group rules are (an answer held back
    // changes no rule and no agreeing user: it is only read in).
    struct View {
        std::vector<const Statement*> rules;
        std::vector<const Statement*> decides;
        std::unordered_map<std::string, const Statement*> at; // many answers share a situation
        std::map<const Statement*, std::set<std::uint32_t>> agreeing;
    };

    const View& view(std::size_t action) const {
        if (views_.empty()) views_.resize(answers_.size());
        auto& v = views_[action];
        if (!v) {
            v.emplace();
            for (const auto& s : group_rules().statements)
                if (s.kind == StatementKind::reward && s.action == action && s.user.empty())
                    v->rules.push_back(&s);
        }
        const auto& answers = answers_[action];
        for (std::size_t i = v->decides.size(); i < answers.size(); ++i) {
            const Answer& answer = answers[i];
            const auto [at, fresh] = v->at.try_emplace(
                std::string(answer.situation.begin(), answer.situation.end()), nullptr);
            if (fresh) at->second = deciding(v->rules, answer.situation);
            v->decides.push_back(at->second);
            if (at->second && answer.state == State::fed &&
                answer.yes == positive(at->second->value))
                v->agreeing[at->second].insert(answer.user);
        }
        return *v;
    }

    // Whether at least exception_supporting_users users other than `user` gave `rule` (one of
    // `v`'s) an agreeing answer that the group learned from and that the rule decides: a rule
    // only the user's own answers made, or one nobody confirmed, tells nothing of how the
    // user's taste differs from the group's (a rule for the combinations nobody answered yet is
    // supported by none of the answers elsewhere). Both the hold-back and the tests ask it.
    static bool supported(const View& v, const Statement* rule, std::uint32_t user) {
        const auto it = v.agreeing.find(rule);
        if (it == v.agreeing.end()) return false;
        return it->second.size() - it->second.count(user) >= exception_supporting_users;
    }

    void feed(const FeedbackReward& fr, const Verdict* verdict) {
        if (fr.user.empty()) {
            // No user to keep an exception for: the expert's exception verdict changes nothing.
            const bool theirs = verdict && verdict->kind == Verdict::Kind::exception;
            to_group(fr, theirs ? nullptr : verdict);
            return;
        }
        const std::uint32_t user = user_index(fr.user);
        const bool yes = positive(fr.value);
        const auto rule = deciding(fr.action, fr.situation);
        auto& answers = answers_[fr.action];
        auto hold = [&](State state) {
            answers.push_back(
                {fr.situation, user, yes, state, std::make_unique<FeedbackReward>(fr)});
        };
        if (verdict && verdict->kind == Verdict::Kind::exception) {
            // The expert's: the user's answers to this action are their own from now on, in
            // every cell (the contradicted rule's cell changes as the group learner learns).
            forced_.insert({user, fr.action});
            hold(State::expert);
            return;
        }
        if (!verdict && forced(user, fr.action)) {
            hold(State::expert);
            return;
        }
        // An answer against a group rule that other users' answers support is held back while
        // it is this user's alone; an expert's verdict on it is the expert's word: it is fed.
        const bool against =
            rule && positive(rule->value) != yes &&
            !released_.contains({fr.action, key(rule->condition), yes, profile_of(fr.situation)});
        // Only an answer against the rule asks whether it is supported (which reads every
        // answer to the action, once per group learning).
        const auto well_supported = [&] {
            const View& v = view(fr.action);
            return supported(v, deciding(v.rules, fr.situation), user);
        };
        if (!verdict && against && well_supported()) {
            hold(State::held);
            release(fr.action, rule->condition, yes, profile_of(fr.situation));
            return;
        }
        answers.push_back({fr.situation, user, yes, State::fed, nullptr});
        to_group(fr, verdict);
    }

    // The profile values of a situation: a user's, which the group rules may tell apart.
    Situation profile_of(const Situation& s) const {
        return {s.begin(), s.begin() + static_cast<std::ptrdiff_t>(schema_.profile_size())};
    }

    // When, among the users of one profile who answered `action` inside `cell`, at least two
    // answered mostly `yes` against the group rule, and they are at least half of them, the
    // group rule is what is wrong for that profile (an attribute it has not learned yet, not
    // one user's taste): their held answers go to the group learner, in order, and answers of
    // that kind there are the group's from then on. Users of the same profile, since the group
    // rules cannot tell them apart: two exceptional users among many of one profile stay
    // exceptions, a profile that answers otherwise than the rest does not.
    void release(std::size_t action, const Condition& cell, bool yes, const Situation& profile) {
        const auto of_profile = [&](const Situation& s) {
            return std::equal(profile.begin(), profile.end(), s.begin());
        };
        std::map<std::uint32_t, std::pair<std::size_t, std::size_t>> peers; // (yes-like, not)
        for (const Answer& answer : answers_[action])
            if (answer.state != State::expert && cell.matches(answer.situation) &&
                of_profile(answer.situation)) {
                auto& [like, unlike] = peers[answer.user];
                ++(answer.yes == yes ? like : unlike);
            }
        std::size_t against = 0;
        for (const auto& [user, n] : peers)
            against += n.first > n.second;
        if (against < 2 || 2 * against < peers.size()) return;
        released_.insert({action, key(cell), yes, profile});
        std::vector<std::unique_ptr<FeedbackReward>> released;
        for (Answer& answer : answers_[action])
            if (answer.state == State::held && answer.yes == yes &&
                cell.matches(answer.situation) && of_profile(answer.situation)) {
                answer.state = State::fed;
                released.push_back(std::move(answer.held));
            }
        for (const auto& fr : released)
            to_group(*fr, nullptr);
    }

    static std::vector<ValueMask> key(const Condition& c) {
        std::vector<ValueMask> masks(c.size());
        for (std::size_t i = 0; i < c.size(); ++i)
            masks[i] = c.mask(i);
        return masks;
    }

    const Schema& schema_;
    std::unique_ptr<Learner> group_;
    mutable std::optional<RuleBase> group_rules_;    // group_'s, while it learned nothing new
    mutable std::vector<std::optional<View>> views_; // per action, while group_rules_ is kept
    std::vector<std::string> users_;
    std::unordered_map<std::string, std::uint32_t> user_ids_;
    std::vector<std::vector<Answer>> answers_; // per action, with a user, in arrival order
    std::set<std::pair<std::uint32_t, std::size_t>> forced_; // (user, action) kept by an expert
    // The cells (action, condition, answer, profile) whose answers against the group rule were
    // released to the group learner: answers of that kind are no one user's exception any more.
    std::set<std::tuple<std::size_t, std::vector<ValueMask>, bool, Situation>> released_;
};

} // namespace

std::unique_ptr<Learner> with_exceptions(const Schema& schema, std::unique_ptr<Learner> group) {
    return std::make_unique<ExceptionLearner>(schema, std::move(group));
}

std::size_t answers_to_exception(double group_value) {
    const double p = group_chance(group_value);
    std::size_t n = 1;
    while (opposite(p, p >= 0.5 ? 0 : n, p >= 0.5 ? n : 0) < exception_confidence)
        ++n;
    return n;
}

} // namespace rapport::learn

#include "learn/cells.hpp"
#include "learn/learners.hpp"

#include <string>
#include <unordered_map>

namespace rapport::learn {

namespace {

std::string situation_key(const Situation& s) {
    return std::string(s.begin(), s.end());
}

// ---------------------------------------------------------------------------------------
// Algorithm 1, exactly: a feedback reward inside a learned reward of the same action either
// agrees with it (the values are averaged) or contradicts it (both go to EC, nothing is
// added); a situation no learned reward covers becomes a new learned reward.

class DirectLearner final : public Learner {
public:
    DirectLearner(const Schema& schema, const RuleBase& initial)
        : schema_(schema)
        , exact_(actions()) {
        for (const auto& s : initial.statements) {
            if (s.kind != StatementKind::reward) continue;
            // Rules the learner wrote cover one situation each and are found by hash; rules an
            // expert generalised by hand are matched one by one.
            if (s.condition.coverage() == 1) {
                Situation situation(schema.size());
                for (std::size_t i = 0; i < schema.size(); ++i)
                    situation[i] = static_cast<std::uint8_t>(std::countr_zero(s.condition.mask(i)));
                exact_[s.action].emplace(situation_key(situation), rules_.size());
            } else {
                general_.push_back(rules_.size());
            }
            rules_.push_back({s.action, s.condition, s.value});
        }
    }

    void restore(const FeedbackReward&, const Verdict*) override {
    } // its whole state is in its rules

    void consume(const FeedbackReward& fr, const Verdict* verdict) override {
        if (verdict) apply(*verdict, fr);
        bool added = false;
        bool attention = false;
        auto visit = [&](Learned& lr) {
            if (positive(lr.value) == positive(fr.value)) {
                lr.value = (lr.value + fr.value) / 2; // fct: the average of both
                added = true;
            } else {
                contradictions_.push_back({fr.action, lr.condition, lr.value, fr});
                attention = true;
            }
        };
        for (const std::size_t i : general_)
            if (rules_[i].action == fr.action && rules_[i].condition.matches(fr.situation))
                visit(rules_[i]);
        const auto it = exact_[fr.action].find(situation_key(fr.situation));
        if (it != exact_[fr.action].end()) visit(rules_[it->second]);
        if (!added && !attention) add_exact(fr);
    }

    // The expert's decision on a contradiction with this feedback reward: drop the contradicted
    // rules (keep-feedback), or split them on the attribute, leaving out fr's value (split).
    void apply(const Verdict& verdict, const FeedbackReward& fr) {
        std::vector<std::size_t> opposed;
        for (const std::size_t i : general_)
            if (rules_[i].action == fr.action && rules_[i].condition.matches(fr.situation) &&
                positive(rules_[i].value) != positive(fr.value))
                opposed.push_back(i);
        const auto it = exact_[fr.action].find(situation_key(fr.situation));
        if (it != exact_[fr.action].end() &&
            positive(rules_[it->second].value) != positive(fr.value)) {
            // A rule for this very situation: no attribute can split it, keep-feedback drops it.
            if (verdict.kind == Verdict::Kind::keep_feedback) exact_[fr.action].erase(it);
        }
        for (const std::size_t i : opposed) {
            Condition& c = rules_[i].condition;
            const ValueMask rest =
                c.mask(verdict.attribute) & ~(ValueMask{1} << fr.situation[verdict.attribute]);
            if (verdict.kind == Verdict::Kind::split && rest != 0) {
                c.set_mask(verdict.attribute, rest);
            } else if (verdict.kind == Verdict::Kind::keep_feedback) {
                std::erase(general_, i);
            }
        }
    }

    void add_exact(const FeedbackReward& fr) {
        exact_[fr.action].emplace(situation_key(fr.situation), rules_.size());
        rules_.push_back({fr.action, Condition::exactly(schema_, fr.situation), fr.value});
    }

    std::optional<Statement> deciding(std::size_t action, const Situation& s) const override {
        // A learned rule covers one situation: it is the most specific.
        if (const auto it = exact_[action].find(situation_key(s)); it != exact_[action].end())
            return reward(action, rules_[it->second].condition, rules_[it->second].value);
        const Learned* best = nullptr;
        for (const std::size_t i : general_)
            if (rules_[i].action == action && rules_[i].condition.matches(s) &&
                (!best || rules_[i].condition.coverage() < best->condition.coverage()))
                best = &rules_[i];
        if (!best) return std::nullopt;
        return reward(action, best->condition, best->value);
    }

    RuleBase rule_base(Order order) const override {
        RuleBase base;
        base.activity = schema_.activity_index();
        base.statements.reserve(rules_.size());
        // The rules still in force: those the verdicts dropped are in no index any more.
        for (const auto& per_action : exact_)
            for (const auto& [key, i] : per_action)
                base.statements.push_back(
                    reward(rules_[i].action, rules_[i].condition, rules_[i].value));
        for (const std::size_t i : general_)
            base.statements.push_back(
                reward(rules_[i].action, rules_[i].condition, rules_[i].value));
        if (order == Order::canonical) base.normalize(schema_);

        return base;
    }

private:
    struct Learned {
        std::size_t action;
        Condition condition;
        double value;
    };
    std::size_t actions() const { return schema_.activity().actions.size(); }

    const Schema& schema_;
    std::vector<Learned> rules_;
    std::vector<std::unordered_map<std::string, std::size_t>> exact_; // per action
    std::vector<std::size_t> general_;
};

} // namespace

std::unique_ptr<Learner> make_direct_learner(const Schema& schema, const RuleBase& initial) {
    return std::make_unique<DirectLearner>(schema, initial);
}

} // namespace rapport::learn

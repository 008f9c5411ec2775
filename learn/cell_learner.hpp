// The learner shared by the generalised learner and the oracle baseline.
#pragma once

#include "learn/cells.hpp"
#include "learn/learner.hpp"

#include <algorithm>

namespace rapport::learn {

// What the generalised and oracle learners share: every feedback reward is backed up, and an
// action's learned rewards are the cells of its backups under its important attributes, each
// valued by the running average of Algorithm 1. With no important attribute an action has one
// reward over `*` on every attribute, as Algorithm 2 has after its first feedback reward.

class CellLearner : public Learner {
public:
    CellLearner(const Schema& schema, const RuleBase& initial)
        : schema_(schema) {
        const std::size_t n = schema.activity().actions.size();
        actions_.reserve(n);
        for (std::size_t a = 0; a < n; ++a)
            actions_.emplace_back(schema.size());
        for (const auto& s : initial.statements)
            if (s.kind == StatementKind::important) set_important(actions_[s.action], s.attributes);
    }

    void restore(const FeedbackReward& fr, const Verdict* verdict) override {
        ActionState& st = actions_[fr.action];
        if (verdict) apply(st, *verdict, fr);
        add_backup(st, fr);
    }

    RuleBase rule_base(Order order) const override {
        RuleBase base;
        base.activity = schema_.activity_index();
        for (std::size_t a = 0; a < actions_.size(); ++a) {
            const ActionState& st = actions_[a];
            if (!st.important.empty()) base.statements.push_back(important(a, st.important));
            for (const auto& [key, cell] : st.cells.cells()) {
                Condition c = Condition::any(schema_);
                for (std::size_t k = 0; k < st.important.size(); ++k)
                    c.set_mask(st.important[k], ValueMask{1} << static_cast<std::uint8_t>(key[k]));
                base.statements.push_back(reward(a, std::move(c), cell.value));
            }
        }
        if (order == Order::canonical) base.normalize(schema_);
        return base;
    }

    std::optional<Statement> deciding(std::size_t action, const Situation& s) const override {
        const ActionState& st = actions_[action];
        const Cell* cell = st.cells.find(s.data());
        if (!cell) return std::nullopt;
        return reward(action, cell_condition(st, s), cell->value);
    }

protected:
    struct ActionState {
        explicit ActionState(std::size_t attributes)
            : backups(attributes) {}
        Backups backups;
        std::vector<std::size_t> important; // ascending
        Partition cells;                    // the learned rewards
        std::vector<Partition> without;     // per important attribute: cells without it
    };

    // Re-partitions the backups after the important attributes changed.
    void set_important(ActionState& st, std::vector<std::size_t> important) {
        std::sort(important.begin(), important.end());
        st.important = std::move(important);
        st.cells = Partition(st.important);
        st.cells.rebuild(st.backups);
        st.without.clear();
        if (!track_without_) return;
        for (const std::size_t x : st.important) {
            std::vector<std::size_t> rest;
            for (const std::size_t y : st.important)
                if (y != x) rest.push_back(y);
            st.without.emplace_back(std::move(rest), x);
            st.without.back().rebuild(st.backups);
        }
    }

    void add_backup(ActionState& st, const FeedbackReward& fr) {
        st.backups.add(fr.situation, fr.value);
        const auto i = static_cast<std::uint32_t>(st.backups.size() - 1);
        st.cells.add(st.backups, i);
        for (auto& p : st.without)
            p.add(st.backups, i);
    }

    // An expert's decision on a contradiction with this feedback reward: set aside the
    // opposite backups of its cell (keep-feedback), or make the attribute important (split).
    void apply(ActionState& st, const Verdict& verdict, const FeedbackReward& fr) {
        std::vector<std::size_t> important = st.important;
        if (verdict.kind == Verdict::Kind::split) {
            if (std::find(important.begin(), important.end(), verdict.attribute) == important.end())
                important.push_back(verdict.attribute);
        } else if (const Cell* cell = st.cells.find(fr.situation.data())) {
            for (const std::uint32_t i : cell->members)
                if (positive(st.backups.value(i)) != positive(fr.value)) st.backups.discard(i);
        }
        set_important(st, std::move(important));
    }

    Condition cell_condition(const ActionState& st, const Situation& s) const {
        Condition c = Condition::any(schema_);
        for (const std::size_t x : st.important)
            c.set_mask(x, ValueMask{1} << s[x]);
        return c;
    }

    const Schema& schema_;
    std::vector<ActionState> actions_;
    bool track_without_ = false;
};

} // namespace rapport::learn

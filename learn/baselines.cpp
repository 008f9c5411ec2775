#include "learn/baselines.hpp"

#include "learn/cell_learner.hpp"
#include "learn/cells.hpp"
#include "learn/learners.hpp"

#include <map>
#include <string>

namespace rapport::learn {

namespace {

// The oracle: told the true important attributes, it only fills in the cells.
class OracleLearner final : public CellLearner {
public:
    using CellLearner::CellLearner;
    void consume(const FeedbackReward& fr, const Verdict* verdict) override {
        restore(fr, verdict);
    }
};

// Knows the users: +1 where a `like` rule matches, -1 elsewhere (the most specific decides).
class OmniscientLearner final : public Learner {
public:
    OmniscientLearner(const Schema& schema, const RuleBase& users) {
        rules_.activity = schema.activity_index();
        std::vector<bool> liked_everywhere(schema.activity().actions.size(), false);
        for (const auto& s : users.statements) {
            if (s.kind != StatementKind::like || !s.user.empty()) continue;
            rules_.statements.push_back(reward(s.action, s.condition, +1));
            if (s.condition == Condition::any(schema)) liked_everywhere[s.action] = true;
        }
        for (std::size_t a = 0; a < liked_everywhere.size(); ++a)
            if (!liked_everywhere[a])
                rules_.statements.push_back(reward(a, Condition::any(schema), -1));
        rules_.normalize(schema);
    }
    void restore(const FeedbackReward&, const Verdict*) override {}
    void consume(const FeedbackReward&, const Verdict*) override {}
    RuleBase rule_base(Order) const override { return rules_; }

private:
    RuleBase rules_;
};

// The oracle, and per user with likes of their own an oracle of that user's answers in the
// phases those likes are in, told the attributes the user's own likes test.
class OracleExceptionsLearner final : public Learner {
public:
    OracleExceptionsLearner(const Schema& schema, const RuleBase& users)
        : schema_(schema)
        , group_(schema, true_important_attributes(users, schema)) {
        const Activity& activity = schema.activity();
        struct Own {
            std::vector<bool> phases;
            std::vector<std::vector<bool>> tested; // per action, per attribute
        };
        std::map<std::string, Own, std::less<>> own;
        for (const auto& s : users.statements) {
            if (s.kind != StatementKind::like || s.user.empty()) continue;
            auto [it, fresh] = own.try_emplace(s.user);
            if (fresh) {
                it->second.phases.assign(activity.phases.size(), false);
                it->second.tested.assign(activity.actions.size(),
                                         std::vector<bool>(schema.size(), false));
            }
            it->second.phases[activity.actions[s.action].phase] = true;
            for (std::size_t i = 0; i < schema.size(); ++i)
                if (!s.condition.is_any(schema, i)) it->second.tested[s.action][i] = true;
        }
        for (const auto& [name, o] : own) {
            RuleBase important_attributes;
            important_attributes.activity = schema.activity_index();
            for (std::size_t a = 0; a < o.tested.size(); ++a) {
                std::vector<std::size_t> attributes;
                for (std::size_t i = 0; i < schema.size(); ++i)
                    if (o.tested[a][i]) attributes.push_back(i);
                if (!attributes.empty())
                    important_attributes.statements.push_back(important(a, std::move(attributes)));
            }
            users_.try_emplace(name, User{o.phases, OracleLearner(schema, important_attributes)});
        }
    }

    void tell(std::string_view user) {
        const auto it = users_.find(user);
        current_ = it == users_.end() ? nullptr : &it->second;
    }

    void restore(const FeedbackReward& fr, const Verdict* verdict) override {
        learner_of(fr).restore(fr, verdict);
    }
    void consume(const FeedbackReward& fr, const Verdict* verdict) override {
        learner_of(fr).restore(fr, verdict);
    }

    RuleBase rule_base(Order order) const override {
        RuleBase base = group_.rule_base(Order::any);
        const Activity& activity = schema_.activity();
        for (const auto& [name, u] : users_)
            for (auto& s : u.learner.rule_base(Order::any).statements) {
                // The user's important attributes are the oracle's knowledge, not a rule.
                if (s.kind != StatementKind::reward || !u.phases[activity.actions[s.action].phase])
                    continue;
                s.user = name;
                base.statements.push_back(std::move(s));
            }
        if (order == Order::canonical) base.normalize(schema_);
        return base;
    }

private:
    struct User {
        std::vector<bool> phases; // those the user has likes of their own in
        OracleLearner learner;
    };
    Learner& learner_of(const FeedbackReward& fr) {
        if (current_ && current_->phases[schema_.activity().actions[fr.action].phase])
            return current_->learner;
        return group_;
    }

    const Schema& schema_;
    OracleLearner group_;
    std::map<std::string, User, std::less<>> users_;
    User* current_ = nullptr; // the user told, when they have likes of their own
};

} // namespace

std::optional<Method> method_named(std::string_view name) {
    if (name == "oracle") return Method::oracle;
    if (name == "omniscient") return Method::omniscient;
    if (name == "oracle-exceptions") return Method::oracle_exceptions;
    if (const auto a = algorithm_named(name)) {
        switch (*a) {
        case Algorithm::direct:
            return Method::direct;
        case Algorithm::generalised:
            return Method::generalised;
        case Algorithm::robust:
            return Method::robust;
        }
    }
    return std::nullopt;
}

std::optional<Algorithm> algorithm_of(Method method) {
    switch (method) {
    case Method::direct:
        return Algorithm::direct;
    case Method::generalised:
        return Algorithm::generalised;
    case Method::robust:
        return Algorithm::robust;
    case Method::oracle:
    case Method::omniscient:
    case Method::oracle_exceptions:
        return std::nullopt;
    }
    return std::nullopt;
}

const char* method_name(Method method) {
    if (const auto a = algorithm_of(method)) return algorithm_name(*a);
    return method == Method::oracle       ? "oracle"
           : method == Method::omniscient ? "omniscient"
                                          : "oracle-exceptions";
}

std::unique_ptr<Learner> make_oracle(const Schema& schema, const RuleBase& important) {
    return std::make_unique<OracleLearner>(schema, important);
}

std::unique_ptr<Learner> make_omniscient(const Schema& schema, const RuleBase& users) {
    return std::make_unique<OmniscientLearner>(schema, users);
}

std::unique_ptr<Learner> make_oracle_exceptions(const Schema& schema, const RuleBase& users) {
    return std::make_unique<OracleExceptionsLearner>(schema, users);
}

void tell_user(Learner& learner, std::string_view user) {
    if (auto* oracle = dynamic_cast<OracleExceptionsLearner*>(&learner)) oracle->tell(user);
}

std::unique_ptr<Learner> make_contender(Method method, const Schema& schema,
                                        const RuleBase& users) {
    if (method == Method::oracle)
        return make_oracle(schema, true_important_attributes(users, schema));
    if (method == Method::omniscient) return make_omniscient(schema, users);
    if (method == Method::oracle_exceptions) return make_oracle_exceptions(schema, users);
    return make_learner(*algorithm_of(method), schema, RuleBase{});
}

RuleBase true_important_attributes(const RuleBase& users, const Schema& schema) {
    RuleBase out;
    out.activity = schema.activity_index();
    std::vector<std::vector<bool>> tested(schema.activity().actions.size(),
                                          std::vector<bool>(schema.size(), false));
    for (const auto& s : users.statements) {
        if (s.kind != StatementKind::like || !s.user.empty()) continue;
        for (std::size_t i = 0; i < schema.size(); ++i)
            if (!s.condition.is_any(schema, i)) tested[s.action][i] = true;
    }
    for (std::size_t a = 0; a < tested.size(); ++a) {
        std::vector<std::size_t> attributes;
        for (std::size_t i = 0; i < schema.size(); ++i)
            if (tested[a][i]) attributes.push_back(i);
        if (!attributes.empty()) out.statements.push_back(important(a, std::move(attributes)));
    }
    out.normalize(schema);
    return out;
}

} // namespace rapport::learn

#include "learn/baselines.hpp"

#include "learn/cell_learner.hpp"
#include "learn/cells.hpp"
#include "learn/learners.hpp"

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

} // namespace

std::optional<Method> method_named(std::string_view name) {
    if (name == "oracle") return Method::oracle;
    if (name == "omniscient") return Method::omniscient;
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
        return std::nullopt;
    }
    return std::nullopt;
}

const char* method_name(Method method) {
    if (const auto a = algorithm_of(method)) return algorithm_name(*a);
    return method == Method::oracle ? "oracle" : "omniscient";
}

std::unique_ptr<Learner> make_oracle(const Schema& schema, const RuleBase& important) {
    return std::make_unique<OracleLearner>(schema, important);
}

std::unique_ptr<Learner> make_omniscient(const Schema& schema, const RuleBase& users) {
    return std::make_unique<OmniscientLearner>(schema, users);
}

std::unique_ptr<Learner> make_contender(Method method, const Schema& schema,
                                        const RuleBase& users) {
    if (method == Method::oracle)
        return make_oracle(schema, true_important_attributes(users, schema));
    if (method == Method::omniscient) return make_omniscient(schema, users);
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

#include "engine/compiler.hpp"

#include <algorithm>
#include <bit>
#include <limits>
#include <stdexcept>
#include <string>

namespace rapport::engine {

namespace {

// Calls visit(situation index) for every situation a condition covers, as an odometer over
// the allowed values of each attribute; its buffers are reused from rule to rule.
class Walker {
public:
    explicit Walker(const StateSpace& space)
        : schema_(space.schema())
        , stride_(schema_.size(), 1) {
        const std::size_t n = schema_.size();
        for (std::size_t i = n; i-- > 1;)
            stride_[i - 1] = stride_[i] * schema_.cardinality(i);
        allowed_.resize(n);
        at_.resize(n);
    }

    // Calls visit(first, count) for each run of consecutive situation indices the condition
    // covers: the attributes after the last one it restricts vary fastest, so a condition that
    // leaves them free covers whole runs, which callers fill in a tight loop.
    template <typename Visit>
    void runs(const Condition& c, Visit visit) {
        const std::size_t n = schema_.size();
        std::size_t free_from = n; // attributes [free_from, n) allow every value
        while (free_from > 0 && c.is_any(schema_, free_from - 1))
            --free_from;
        const std::uint64_t run = n == 0           ? 1
                                  : free_from == 0 ? stride_[0] * schema_.cardinality(0)
                                                   : stride_[free_from - 1];
        std::uint64_t index = 0;
        for (std::size_t i = 0; i < free_from; ++i) {
            allowed_[i].clear();
            for (ValueMask m = c.mask(i); m != 0; m &= m - 1)
                allowed_[i].push_back(static_cast<std::uint8_t>(std::countr_zero(m)));
            if (allowed_[i].empty()) return;
            index += allowed_[i][0] * stride_[i];
            at_[i] = 0;
        }
        visit(index, run);
        while (true) {
            std::size_t i = free_from;
            while (i-- > 0) {
                index -= allowed_[i][at_[i]] * stride_[i];
                if (++at_[i] < allowed_[i].size()) {
                    index += allowed_[i][at_[i]] * stride_[i];
                    break;
                }
                at_[i] = 0;
                index += allowed_[i][0] * stride_[i];
            }
            if (i == static_cast<std::size_t>(-1)) return;
            visit(index, run);
        }
    }

    template <typename Visit>
    void operator()(const Condition& c, Visit visit) {
        runs(c, [&](std::uint64_t first, std::uint64_t count) {
            for (std::uint64_t sit = first; sit < first + count; ++sit)
                visit(sit);
        });
    }

private:
    const Schema& schema_;
    std::vector<std::uint64_t> stride_;
    std::vector<std::vector<std::uint8_t>> allowed_;
    std::vector<std::size_t> at_;
};

} // namespace

std::uint64_t table_bytes(const StateSpace& space) {
    if (!space.countable()) return std::numeric_limits<std::uint64_t>::max();
    const std::uint64_t cells = space.states();
    const std::uint64_t actions = space.schema().activity().actions.size();
    if (cells > std::numeric_limits<std::uint64_t>::max() / (actions * 5))
        return std::numeric_limits<std::uint64_t>::max();
    return cells * actions * (sizeof(float) + sizeof(bool));
}

bool has_rules_for(const RuleBase& rules, std::string_view user) {
    if (user.empty()) return false;
    return std::any_of(rules.statements.begin(), rules.statements.end(),
                       [&](const Statement& s) { return s.user == user; });
}

CompiledRewards compile_rewards(const StateSpace& space, const RuleBase& rules, Combine combine,
                                std::string_view user) {
    CompiledRewards out;
    compile_rewards(space, rules, combine, out, user);
    return out;
}

void require_activity_of(const Schema& schema, const RuleBase& rules) {
    if (rules.activity != schema.activity_index())
        throw std::invalid_argument("rules for activity " + std::to_string(rules.activity) +
                                    " where the schema is of activity '" + schema.activity().name +
                                    "' (" + std::to_string(schema.activity_index()) + ")");
}

void compile_rewards(const StateSpace& space, const RuleBase& rules, Combine combine,
                     CompiledRewards& out, std::string_view user) {
    require_activity_of(space.schema(), rules);
    const Activity& activity = space.schema().activity();
    const auto states = static_cast<Eigen::Index>(space.states());
    const auto actions = static_cast<Eigen::Index>(activity.actions.size());
    out.rewards.setZero(states, actions);
    out.valid.setConstant(states, actions, false);
    for (std::uint64_t sit = 0; sit < space.situations(); ++sit)
        for (std::size_t p = 0; p < activity.phases.size(); ++p)
            for (const std::size_t a : activity.phases[p].actions)
                out.valid(static_cast<Eigen::Index>(space.state(sit, p)),
                          static_cast<Eigen::Index>(a)) = true;

    // A user's rules rank before every group rule: their rank is their coverage, a group
    // rule's is past every coverage (a tabled space has far fewer than 2^63 situations).
    constexpr std::uint64_t group_rank = std::uint64_t{1} << 63;
    struct Rule {
        std::uint64_t coverage; // the rank: smaller decides
        const Statement* statement;
    };
    std::vector<std::vector<Rule>> rewards(activity.actions.size());
    Walker walk(space);
    bool any_forbid = false;
    for (const auto& s : rules.statements) {
        if (!applies_to(s, user)) continue;
        if (s.kind == StatementKind::forbid) {
            any_forbid = true;
            const std::size_t p = activity.actions[s.action].phase;
            walk(s.condition, [&](std::uint64_t sit) {
                out.valid(static_cast<Eigen::Index>(space.state(sit, p)),
                          static_cast<Eigen::Index>(s.action)) = false;
            });
        } else if (s.kind == StatementKind::reward) {
            rewards[s.action].push_back(
                {std::min<std::uint64_t>(s.condition.coverage(), group_rank - 1) +
                     (s.user.empty() ? group_rank : 0),
                 &s});
        }
    }
    // Per action, rules from the most specific: the first coverage that reaches a situation
    // decides it, and only rules of that same coverage are averaged in.
    std::vector<std::uint64_t> decided_at;
    std::vector<double> sum;
    std::vector<std::uint32_t> count;
    for (std::size_t a = 0; a < rewards.size(); ++a) {
        if (rewards[a].empty()) continue;
        const std::size_t p = activity.actions[a].phase;
        const auto column = static_cast<Eigen::Index>(a);
        if (combine == Combine::sum) {
            for (const Rule& r : rewards[a])
                walk(r.statement->condition, [&](std::uint64_t sit) {
                    out.rewards(static_cast<Eigen::Index>(space.state(sit, p)), column) +=
                        static_cast<float>(r.statement->value);
                });
            continue;
        }
        std::stable_sort(rewards[a].begin(), rewards[a].end(),
                         [](const Rule& x, const Rule& y) { return x.coverage < y.coverage; });
        decided_at.assign(space.situations(), std::numeric_limits<std::uint64_t>::max());
        sum.assign(space.situations(), 0.0);
        count.assign(space.situations(), 0);
        for (const Rule& r : rewards[a]) {
            const double value = r.statement->value;
            walk.runs(r.statement->condition, [&](std::uint64_t first, std::uint64_t n) {
                for (std::uint64_t sit = first; sit < first + n; ++sit) {
                    if (decided_at[sit] < r.coverage) continue;
                    decided_at[sit] = r.coverage;
                    sum[sit] += value;
                    ++count[sit];
                }
            });
        }
        for (std::uint64_t sit = 0; sit < space.situations(); ++sit)
            if (count[sit] > 0)
                out.rewards(static_cast<Eigen::Index>(space.state(sit, p)), column) =
                    static_cast<float>(sum[sit] / count[sit]);
    }
    // Forbidden actions carry no reward, so the table reads the same whatever the mask. (Rewards
    // are only written in their action's own phase, so without forbid rules none is invalid.)
    if (any_forbid) out.rewards = out.valid.select(out.rewards, 0.0f);
}

std::vector<ActionReward> evaluate_phase(const Schema& schema, const RuleBase& rules,
                                         const Situation& situation, std::size_t phase,
                                         Combine combine, std::string_view user) {
    require_activity_of(schema, rules);
    const Activity& activity = schema.activity();
    if (phase >= activity.phases.size())
        throw std::invalid_argument("phase " + std::to_string(phase) + " of activity '" +
                                    activity.name + "', which has " +
                                    std::to_string(activity.phases.size()));
    if (situation.size() != schema.size())
        throw std::invalid_argument("a situation of " + std::to_string(situation.size()) +
                                    " values for a schema of " + std::to_string(schema.size()) +
                                    " attributes");
    for (std::size_t i = 0; i < situation.size(); ++i)
        if (situation[i] >= schema.cardinality(i))
            throw std::invalid_argument("value " + std::to_string(situation[i]) +
                                        " of attribute '" + schema.attribute(i).name +
                                        "', which has " + std::to_string(schema.cardinality(i)));
    std::vector<ActionReward> out;
    for (const std::size_t a : activity.phases[phase].actions) {
        ActionReward r;
        r.action = a;
        for (const auto& s : rules.statements) {
            if (s.action != a || !applies_to(s, user) || !s.condition.matches(situation)) continue;
            if (s.kind == StatementKind::forbid) r.forbidden_by.push_back(&s);
            if (s.kind == StatementKind::reward) r.matched.push_back(&s);
        }
        r.valid = r.forbidden_by.empty();
        if (combine == Combine::sum) {
            r.decided = r.matched;
            float total = 0; // summed in float, in rule order, as the table is
            for (const Statement* s : r.matched)
                total += static_cast<float>(s->value);
            r.reward = total;
        } else if (!r.matched.empty()) {
            // The user's matching rules, when there are some, are the more specific.
            const bool own = std::any_of(r.matched.begin(), r.matched.end(),
                                         [](const Statement* s) { return !s->user.empty(); });
            std::uint64_t best = std::numeric_limits<std::uint64_t>::max();
            for (const Statement* s : r.matched)
                if (s->user.empty() != own)
                    best = std::min<std::uint64_t>(best, s->condition.coverage());
            double total = 0;
            for (const Statement* s : r.matched)
                if (s->user.empty() != own && s->condition.coverage() == best) {
                    r.decided.push_back(s);
                    total += s->value;
                }
            r.reward = static_cast<float>(total / static_cast<double>(r.decided.size()));
        }
        if (!r.valid) r.reward = 0;
        out.push_back(std::move(r));
    }
    return out;
}

} // namespace rapport::engine

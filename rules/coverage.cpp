#include "rules/coverage.hpp"

#include <bit>

namespace rapport {

namespace {

class CoverageSearch {
public:
    CoverageSearch(const Schema& schema, std::vector<const Condition*> rules)
        : schema_(schema)
        , rules_(std::move(rules)) {}

    // Finds a situation of `cube` that no rule matches.
    CoverageResult search(const Condition& cube, Situation& example) {
        if (++work_ > budget) return CoverageResult::too_complex;
        const Condition* cutting = nullptr;
        for (const Condition* r : rules_) {
            if (!r->intersects(cube)) continue;
            if (r->contains(cube)) return CoverageResult::covered;
            if (!cutting) cutting = r;
        }
        if (!cutting) {
            example.resize(schema_.size());
            for (std::size_t i = 0; i < schema_.size(); ++i)
                example[i] = static_cast<std::uint8_t>(std::countr_zero(cube.mask(i)));
            return CoverageResult::uncovered;
        }
        // Split the cube on the first attribute the rule cuts: inside and outside the rule.
        for (std::size_t i = 0; i < schema_.size(); ++i) {
            const ValueMask inside = cube.mask(i) & cutting->mask(i);
            const ValueMask outside = cube.mask(i) & ~cutting->mask(i);
            if (outside == 0) continue;
            for (const ValueMask part : {outside, inside}) {
                Condition sub = cube;
                sub.set_mask(i, part);
                const auto r = search(sub, example);
                if (r != CoverageResult::covered) return r;
            }
            return CoverageResult::covered;
        }
        return CoverageResult::covered; // unreachable: the rule contains the cube
    }

private:
    static constexpr std::size_t budget = 200'000;
    const Schema& schema_;
    std::vector<const Condition*> rules_;
    std::size_t work_ = 0;
};

} // namespace

PhaseCoverage like_coverage(const RuleBase& rules, const Schema& schema, std::size_t phase) {
    std::vector<const Condition*> likes;
    for (const auto& s : rules.statements)
        if (s.kind == StatementKind::like && s.user.empty() &&
            schema.activity().actions[s.action].phase == phase)
            likes.push_back(&s.condition);
    PhaseCoverage out;
    CoverageSearch search(schema, std::move(likes));
    out.result = search.search(Condition::any(schema), out.example);
    return out;
}

} // namespace rapport

// Learning an activity's dynamics from traces (issue 11): how each context attribute changed
// after each action, as `after` statements with a minimum count and a prior, so that one
// observation does not become a certainty.
#pragma once

#include "rules/rule_base.hpp"
#include "rules/trace.hpp"

#include <map>
#include <tuple>
#include <vector>

namespace rapport {

struct DynamicsOptions {
    std::size_t min_count = 5; // observations of (action, attribute, value before) to say anything
    double prior = 1;          // pseudo-count added to every value (a Dirichlet prior)
};

class DynamicsCounts {
public:
    explicit DynamicsCounts(const Schema& schema)
        : schema_(schema) {}

    // Counts, for every robot action the user accepted (or did not answer), the context just
    // before it against the context after the env obsels that follow it. An action the user
    // refused was not carried out and changes nothing. `trace` must be valid for the domain.
    void add(const Trace& trace);

    // `after ACTION when ATTRIBUTE = BEFORE: ATTRIBUTE = ...` for every combination observed
    // often enough in which the attribute ever changed, in canonical order.
    RuleBase statements(const DynamicsOptions& options) const;

private:
    const Schema& schema_;
    // (action, attribute, value before) -> count per value after
    std::map<std::tuple<std::size_t, std::size_t, std::size_t>, std::vector<std::size_t>> counts_;
};

} // namespace rapport

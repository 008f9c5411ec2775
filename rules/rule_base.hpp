// A rule base for one activity (paper, Definition 4): learned and hand-written rewards,
// forbidden actions, important attributes, and simulated users' likes.
#pragma once

#include "rules/comments.hpp"
#include "rules/condition.hpp"
#include "rules/domain.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace rapport {

// Declared in the canonical order of DESIGN §3.
enum class StatementKind { important, forbid, reward, like };

// Where a statement was read from, for `explain`; not part of a rule's identity.
struct Origin {
    std::string file;
    std::uint32_t line = 0;
};

struct Statement {
    StatementKind kind = StatementKind::reward;
    std::size_t action = 0;
    Condition condition;                 // forbid, reward, like
    double value = 0;                    // reward
    std::vector<std::size_t> attributes; // important: schema indices, ascending
    Comments comments;
    Origin origin;

    bool operator==(const Statement& o) const {
        return kind == o.kind && action == o.action && condition == o.condition &&
               value == o.value && attributes == o.attributes && comments == o.comments;
    }
};

struct RuleBase {
    std::size_t activity = 0;
    std::vector<Statement> statements;
    Comments header_comments;              // above and after `rules for ...`
    std::vector<std::string> end_comments; // after the last statement

    // Sorts statements into the canonical order of DESIGN §3.
    void normalize(const Schema& schema);
    bool operator==(const RuleBase&) const = default;
};

// The canonical order of two statements of one rule base.
bool canonical_less(const Schema& schema, const Statement& a, const Statement& b);

} // namespace rapport

// A rule base for one activity (paper, Definition 4): learned and hand-written rewards,
// forbidden actions, important attributes, and simulated users' likes.
#pragma once

#include "rules/diagnostic.hpp"
#include "rules/domain.hpp"
#include "rules/statement.hpp"

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace rapport {

// `learned by LEARNER` (docs/formats.md#rule-files): which learner wrote a rule file, so that
// the file itself, and git, say it. The grammar takes any name; the learn layer decides which
// names are learners, and reports an unknown one at `line`:`column`.
struct LearnedBy {
    std::string learner; // empty: the file has no `learned by` line
    // `learned by LEARNER with exceptions`: the learner learns each user's exceptions on top
    // of the group's rules (learn/exceptions.hpp), and the `for user` reward rules are its.
    bool exceptions = false;
    std::uint32_t line = 0;   // where the name is written, 1-based; 0 when not read from a file
    std::uint32_t column = 0; // 1-based, in bytes
    Span span;                // the name's bytes in the text read, for a diagnostic's caret
    Comments comments;        // above and after the line

    // Where the line was written is layout, not content: two rule bases that name the same
    // learner are equal wherever the line was.
    bool operator==(const LearnedBy& o) const {
        return learner == o.learner && exceptions == o.exceptions && comments == o.comments;
    }
};

struct RuleBase {
    std::size_t activity = 0;
    std::vector<Statement> statements;
    Comments header_comments;              // above and after `rules for ...`
    std::vector<std::string> end_comments; // after the last statement
    LearnedBy learned_by; // last, so that a brace list of the fields above leaves it empty

    // Sorts statements into the canonical order of docs/formats.md#canonical-form.
    void normalize(const Schema& schema);
    bool operator==(const RuleBase&) const = default;
};

// Whether `id` can be written as the user id of a rule about one user (`for user ID`,
// docs/formats.md#rules-about-one-user): 1 to max_name_bytes bytes of letters, digits and
// `_ . @ -`. (The grammar also refuses a keyword there.)
bool is_rule_user_id(std::string_view id);

// The canonical order of two statements of one rule base.
bool canonical_less(const Schema& schema, const Statement& a, const Statement& b);

} // namespace rapport

// One statement of a rule file (or an `after` statement of a domain file): what an action is
// worth, forbidden or liked in which situations, what matters for it, or what it does to the
// context.
#pragma once

#include "rules/comments.hpp"
#include "rules/condition.hpp"

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace rapport {

// Declared in the canonical order of docs/formats.md#canonical-form.
enum class StatementKind { important, forbid, reward, like, after };

// How one context attribute changes after an action: each value with its probability.
struct Effect {
    std::size_t attribute = 0;                            // a schema index of a context attribute
    std::vector<std::pair<std::size_t, double>> outcomes; // value, probability; in value order
    bool operator==(const Effect&) const = default;
};

// Where a statement was read from, for `explain`; not part of a rule's identity.
struct Origin {
    std::string file;
    std::uint32_t line = 0;
};

struct Statement {
    StatementKind kind = StatementKind::reward;
    std::size_t action = 0;
    // forbid, reward, like: the knowledge base's user id of a rule about one user (`for user
    // ID`, docs/formats.md#rules-about-one-user); empty for a rule about every user.
    std::string user;
    Condition condition;                 // forbid, reward, like
    double value = 0;                    // reward
    std::vector<std::size_t> attributes; // important: schema indices, ascending
    std::vector<Effect> effects;         // after: in attribute order
    Comments comments;
    Origin origin;

    bool operator==(const Statement& o) const {
        return kind == o.kind && action == o.action && user == o.user && condition == o.condition &&
               value == o.value && attributes == o.attributes && effects == o.effects &&
               comments == o.comments;
    }
};

} // namespace rapport

// Comments kept with the model element they belong to, so that the canonical printer can
// write them back where an expert put them.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace rapport {

struct Comments {
    std::vector<std::string> before; // whole-line comments above the element, "# ..." each
    std::string after;               // a comment ending the element's last line, or empty
    std::uint32_t after_column = 0;  // its column as written; the printer keeps it if it fits

    bool empty() const { return before.empty() && after.empty(); }
    // Columns are layout, not content: two models are equal when their comment texts are.
    bool operator==(const Comments& o) const { return before == o.before && after == o.after; }
};

// A block such as `profile { ... }`: comments on its opening line and before its closing brace.
struct BlockComments {
    Comments head;                 // before the block, and after its `{`
    std::vector<std::string> tail; // inside the block, after its last element
    Comments close;                // `after`: a comment after the closing `}`
    bool operator==(const BlockComments&) const = default;
};

} // namespace rapport

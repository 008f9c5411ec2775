// Gives every comment of a file to the model element it belongs to: a comment on its own line
// to the element that follows it, a comment ending a line to the element on that line.
#pragma once

#include "grammar/source_text.hpp"
#include "rules/comments.hpp"

#include <vector>

namespace rapport::grammar {

struct CommentNode {
    Span span;                      // the element as parsed
    Comments* leaf = nullptr;       // an element without children, or
    BlockComments* block = nullptr; // a `{ ... }` block
    std::vector<CommentNode> children;
};

// `top` holds the file's top-level elements in order; comments after the last go to `end`.
void attach_comments(const SourceText& source, std::vector<CommentNode>& top,
                     std::vector<std::string>& end);

} // namespace rapport::grammar

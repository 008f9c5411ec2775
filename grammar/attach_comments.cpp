#include "grammar/attach_comments.hpp"

#include <algorithm>

namespace rapport::grammar {

namespace {

class Attacher {
public:
    explicit Attacher(const SourceText& source)
        : source_(source) {}

    void place(const RawComment& c, std::vector<CommentNode>& level,
               std::vector<std::string>& sink) {
        // The first element that starts after the comment, and the one before it.
        auto next = std::upper_bound(
            level.begin(), level.end(), c.offset,
            [](std::uint32_t off, const CommentNode& n) { return off < n.span.begin; });
        CommentNode* prev = next == level.begin() ? nullptr : &*(next - 1);
        if (prev && c.offset < prev->span.end) {
            if (prev->block) {
                place_inside(c, *prev);
            } else {
                prev->leaf->before.push_back(c.text); // inside a multi-line element: lift it
            }
            return;
        }
        if (prev && prev->span.end > prev->span.begin &&
            source_.line_of(c.offset) == source_.line_of(prev->span.end - 1)) {
            Comments& target = prev->block ? prev->block->close : *prev->leaf;
            set_after(target, c);
            return;
        }
        if (next != level.end()) {
            (next->block ? next->block->head.before : next->leaf->before).push_back(c.text);
            return;
        }
        sink.push_back(c.text);
    }

private:
    void place_inside(const RawComment& c, CommentNode& block) {
        const bool on_opening_line = source_.line_of(c.offset) == source_.line_of(block.span.begin);
        if (on_opening_line &&
            (block.children.empty() || c.offset < block.children.front().span.begin)) {
            set_after(block.block->head, c);
            return;
        }
        place(c, block.children, block.block->tail);
    }

    void set_after(Comments& target, const RawComment& c) {
        target.after = c.text;
        target.after_column = source_.column_of(c.offset);
    }

    const SourceText& source_;
};

} // namespace

static void trim(const SourceText& source, std::vector<CommentNode>& nodes) {
    for (auto& n : nodes) {
        n.span.end = source.trim_end(n.span.begin, n.span.end);
        trim(source, n.children);
    }
}

void attach_comments(const SourceText& source, std::vector<CommentNode>& top,
                     std::vector<std::string>& end) {
    trim(source, top);
    Attacher attacher(source);

    for (const auto& c : source.comments())
        attacher.place(c, top, end);
}

} // namespace rapport::grammar

// Byte-level facts about one input text: where its lines start, its comments, and the checks
// made before any parsing (size, byte-order mark, bytes outside ASCII).
#pragma once

#include "rules/diagnostic.hpp"

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace rapport::grammar {

struct RawComment {
    std::uint32_t offset; // of the '#'
    std::string text;     // from '#' to the end of the line, trailing spaces and '\r' removed
};

class SourceText {
public:
    explicit SourceText(const SourceFile& file);

    const SourceFile& file() const { return *file_; }
    std::string_view text() const { return file_->text; }
    // Where parsing starts: after a UTF-8 byte-order mark, if any.
    std::uint32_t start() const { return start_; }
    std::uint32_t line_of(std::uint32_t offset) const;   // 0-based
    std::uint32_t column_of(std::uint32_t offset) const; // 1-based
    const std::vector<RawComment>& comments() const { return comments_; }

    // Reports what no parser should see: an oversized file, NUL bytes, bytes >= 0x80 outside
    // comments. Returns false when the file must not be parsed.
    bool check(Diagnostics& diagnostics) const;

    // The first offset at or after `offset` that is not white space or inside a comment.
    std::uint32_t skip_blank(std::uint32_t offset) const;
    // The span of the token starting at `offset` (an identifier, a number or one character).
    Span token_at(std::uint32_t offset) const;
    // `end` moved back over white space and comments, not before `begin`: a parser that tried
    // an optional token may have skipped them before giving up.
    std::uint32_t trim_end(std::uint32_t begin, std::uint32_t end) const;

private:
    const SourceFile* file_;
    std::uint32_t start_ = 0;
    std::vector<std::uint32_t> line_starts_;
    std::vector<RawComment> comments_;
};

} // namespace rapport::grammar

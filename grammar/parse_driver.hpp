// Runs one X3 rule at a time over a source text and turns failures into diagnostics, so that
// a file with several broken statements reports each of them.
#pragma once

#include "grammar/config.hpp"
#include "grammar/source_text.hpp"

#include <initializer_list>
#include <string>
#include <string_view>

namespace rapport::grammar {

class ParseDriver {
public:
    ParseDriver(const SourceText& source, Diagnostics& diagnostics)
        : source_(source)
        , diagnostics_(diagnostics)
        , positions_(source.text().data())
        , offset_(source.skip_blank(source.start())) {}

    bool at_end() const { return offset_ >= source_.text().size(); }
    std::uint32_t offset() const { return offset_; }
    std::string_view next_word() const;
    const Positions& positions() const { return positions_; }
    Diagnostics& diagnostics() { return diagnostics_; }

    // Parses one item with `rule`; on failure reports it and returns false.
    template <typename Rule, typename Attribute>
    bool parse(const Rule& rule, Attribute& out) {
        const char* const base = source_.text().data();
        const char* first = base + offset_;
        const char* const last = base + source_.text().size();
        try {
            const bool ok = x3::phrase_parse(
                first, last, x3::with<positions_tag>(std::ref(positions_))[rule], skipper, out);
            if (!ok) {
                expected(offset_, rule.name);
                return false;
            }
            offset_ = static_cast<std::uint32_t>(first - base);
            return true;
        } catch (const x3::expectation_failure<iterator_type>& failure) {
            expected(static_cast<std::uint32_t>(failure.where() - base), failure.which());
            return false;
        }
    }

    // Reports "expected WHAT, found ..." at the first token at or after `offset`.
    void expected(std::uint32_t offset, std::string_view what);
    // Moves past the failed item to the next word from `keywords` that starts a new item.
    void recover(std::initializer_list<std::string_view> keywords);

private:
    const SourceText& source_;
    Diagnostics& diagnostics_;
    Positions positions_;
    std::uint32_t offset_;
    std::uint32_t failed_at_ = 0;
};

} // namespace rapport::grammar

#include "grammar/parse_driver.hpp"

#include <algorithm>
#include <array>

namespace rapport::grammar {

namespace {
constexpr std::array<std::string_view, 14> keywords = {
    "profile",   "feedback", "activity", "context", "phase", "rules", "for",
    "important", "reward",   "forbid",   "like",    "when",  "and",   "in"};

bool is_keyword(std::string_view word) {
    return std::find(keywords.begin(), keywords.end(), word) != keywords.end();
}
} // namespace

std::string_view ParseDriver::next_word() const {
    const Span t = source_.token_at(offset_);
    return source_.text().substr(t.begin, t.end - t.begin);
}

void ParseDriver::expected(std::uint32_t offset, std::string_view what) {
    const std::uint32_t at = source_.skip_blank(offset);
    failed_at_ = at;
    const Span token = source_.token_at(at);
    std::string message = "expected ";
    // Every parser that can fail after '>' is a named rule or a literal; a type name here
    // would be a grammar bug, and still must not reach the user.
    std::string shown(what.find("boost") == std::string_view::npos ? what : "valid syntax");
    std::replace(shown.begin(), shown.end(), '"', '\''); // X3 quotes strings "=>", chars ':'
    message += shown;
    if (at >= source_.text().size()) {
        message += ", but the file ends here";
    } else {
        const std::string_view found = source_.text().substr(token.begin, token.end - token.begin);
        message += is_keyword(found) ? ", found keyword '" : ", found '";
        message += found;
        message += '\'';
    }
    diagnostics_.error(source_.file(), token, std::move(message));
}

void ParseDriver::recover(std::initializer_list<std::string_view> starts) {
    const std::string_view text = source_.text();
    // Skip at least the first token of the failed item, so that recovery always advances; a
    // keyword where the failed item went wrong starts the next item only on a later line
    // (`like like` is one broken statement, not two).
    std::uint32_t at = std::max(offset_, failed_at_);
    if (at == offset_ || source_.line_of(at) == source_.line_of(source_.skip_blank(offset_)))
        at = source_.token_at(source_.skip_blank(at)).end;
    while (true) {
        at = source_.skip_blank(at);
        if (at >= text.size()) break;
        const Span token = source_.token_at(at);
        const std::string_view word = text.substr(token.begin, token.end - token.begin);
        if (std::find(starts.begin(), starts.end(), word) != starts.end()) break;
        at = token.end;
    }
    offset_ = at;
}

} // namespace rapport::grammar

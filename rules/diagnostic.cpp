#include "rules/diagnostic.hpp"

#include <algorithm>

namespace rapport {

LineColumn line_column(std::string_view text, std::size_t offset) {
    offset = std::min(offset, text.size());
    std::uint32_t line = 1;
    std::size_t line_start = 0;
    for (std::size_t i = 0; i < offset; ++i) {
        if (text[i] == '\n') {
            ++line;
            line_start = i + 1;
        }
    }
    return {line, static_cast<std::uint32_t>(offset - line_start + 1)};
}

namespace {

std::string_view line_at(std::string_view text, std::size_t offset) {
    offset = std::min(offset, text.size());
    std::size_t begin = 0;
    if (offset > 0) {
        const std::size_t newline = text.rfind('\n', offset - 1);
        begin = newline == std::string_view::npos ? 0 : newline + 1;
    }
    std::size_t end = text.find('\n', offset);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(begin, end - begin);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    return line;
}

const char* severity_name(Severity s) {
    switch (s) {
    case Severity::error:
        return "error";
    case Severity::warning:
        return "warning";
    case Severity::note:
        return "note";
    }
    return "error";
}

// Source lines longer than this are shown cut around the caret, so a 1 MB line stays readable.
constexpr std::size_t max_shown_line = 200;

} // namespace

bool Diagnostics::admit(Severity severity) {
    if (severity == Severity::error) {
        if (error_count_ >= max_errors_) {
            if (!truncated_) {
                truncated_ = true;
                items_.push_back({Severity::note, items_.empty() ? "" : items_.back().file, 0, 0, 0,
                                  "too many errors; the rest are not shown", "", 0});
            }
            ++error_count_;
            return false;
        }
        ++error_count_;
    }
    return true;
}

void Diagnostics::add(Severity severity, const SourceFile& file, Span span, std::string message) {
    if (!admit(severity)) return;
    const auto at = line_column(file.text, span.begin);
    std::string_view line = line_at(file.text, span.begin);
    std::size_t caret = at.column - 1;
    std::size_t length = span.end > span.begin ? span.end - span.begin : 1;
    std::string prefix;
    if (line.size() > max_shown_line) {
        // Show a window around the caret, so a 1 MB line stays readable.
        const std::size_t from = caret > 40 ? caret - 40 : 0;
        if (from > 0) prefix = "...";
        line = line.substr(from, max_shown_line);
        caret = caret - from + prefix.size();
    }
    std::string shown = prefix + std::string(line);
    length =
        std::max<std::size_t>(1, std::min(length, shown.size() > caret ? shown.size() - caret : 1));
    items_.push_back({severity, file.name, at.line, at.column, static_cast<std::uint32_t>(length),
                      std::move(message), std::move(shown), static_cast<std::uint32_t>(caret)});
}

void Diagnostics::add_line(Severity severity, std::string file, std::uint32_t line,
                           std::string message) {
    if (!admit(severity)) return;
    items_.push_back({severity, std::move(file), line, 0, 0, std::move(message), "", 0});
}

void Diagnostics::add_file(Severity severity, std::string file, std::string message) {
    if (!admit(severity)) return;
    items_.push_back({severity, std::move(file), 0, 0, 0, std::move(message), "", 0});
}

void Diagnostics::sort_since(std::size_t first) {
    if (first >= items_.size()) return;
    // The "too many errors" note stays last.
    auto end = items_.end();
    if (truncated_ && items_.back().line == 0 && items_.back().severity == Severity::note) --end;
    std::stable_sort(items_.begin() + static_cast<std::ptrdiff_t>(first), end,
                     [](const Diagnostic& a, const Diagnostic& b) {
                         return a.line != b.line ? a.line < b.line : a.column < b.column;
                     });
}

std::string render(const Diagnostic& d) {
    std::string out = d.file;
    if (d.line > 0) {
        out += ':' + std::to_string(d.line);
        if (d.column > 0) out += ':' + std::to_string(d.column);
    }
    if (!out.empty()) out += ": ";
    out += severity_name(d.severity);
    out += ": ";
    out += d.message;
    out += '\n';
    if (d.line > 0 && d.column > 0) {
        out += "    ";
        out += d.source_line;
        out += '\n';
        out += "    ";
        // Copy tabs from the source line so the caret lines up in a terminal.
        for (std::size_t i = 0; i < d.caret_at; ++i)
            out += (i < d.source_line.size() && d.source_line[i] == '\t') ? '\t' : ' ';
        out += '^';
        for (std::uint32_t i = 1; i < d.length; ++i)
            out += '~';
        out += '\n';
    }
    return out;
}

} // namespace rapport

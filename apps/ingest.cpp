// `rapport ingest`: adds JSON Lines traces to a knowledge base, all of them or none.
#include "apps/cli.hpp"
#include "apps/progress.hpp"

#include "kb/knowledge_base.hpp"
#include "kb/trace_json.hpp"
#include "rules/error.hpp"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <vector>

namespace rapport::cli {

namespace {

// Reads lines, each kept only up to `limit` bytes: the rest of a longer line is skipped in
// chunks to its newline, never held, so that memory stays bounded whatever the input (a 512 MiB
// line costs no more than a 16 MiB one).
class LineReader {
public:
    enum class Status { line, too_long, end };

    LineReader(std::FILE* file, std::size_t limit)
        : file_(file)
        , limit_(limit)
        , buffer_(1 << 16) {}

    // The next line without its '\n' (a CR before it is the caller's), or too_long (`line`
    // then empty), or end.
    Status next(std::string& line) {
        line.clear();
        if (line.capacity() < limit_) line.reserve(limit_); // once: no doubling past the limit
        bool any = false, too_long = false;
        while (true) {
            if (begin_ == end_) {
                end_ = std::fread(buffer_.data(), 1, buffer_.size(), file_);
                begin_ = 0;
                if (end_ == 0) {
                    if (!any) return Status::end;
                    return too_long ? Status::too_long : Status::line; // a last line without '\n'
                }
            }
            any = true;
            const char* const from = buffer_.data() + begin_;
            const auto* newline = static_cast<const char*>(std::memchr(from, '\n', end_ - begin_));
            const std::size_t n =
                newline ? static_cast<std::size_t>(newline - from) : end_ - begin_;
            if (!too_long && line.size() + n > limit_) {
                too_long = true;
                line.clear();
            }
            if (!too_long) line.append(from, n);
            begin_ += n;
            if (newline) {
                ++begin_;
                return too_long ? Status::too_long : Status::line;
            }
        }
    }

    bool failed() const { return std::ferror(file_) != 0; }

private:
    std::FILE* file_;
    std::size_t limit_;
    std::vector<char> buffer_;
    std::size_t begin_ = 0, end_ = 0;
};

struct IngestCounts {
    std::size_t added = 0;
    std::size_t present = 0;
    std::size_t skipped = 0;
};

int run_ingest(const std::string& kb_path, const std::string& domain_path,
               std::vector<std::string> files, bool keep_going, const FeedbackOptions& options) {
    Diagnostics diagnostics;
    const auto domain = load_domain(domain_path, diagnostics);
    if (!domain) {
        print(diagnostics);
        return input_error;
    }
    if (files.empty()) files.push_back("-");
    // Open every input before touching the knowledge base, so a typo creates nothing.
    struct Close {
        void operator()(std::FILE* f) const { std::fclose(f); }
    };
    std::vector<std::unique_ptr<std::FILE, Close>> streams;
    for (const auto& path : files) {
        if (path == "-") {
            streams.push_back(nullptr);
            continue;
        }
        streams.emplace_back(std::fopen(path.c_str(), "rb"));
        if (!streams.back()) throw IoError(path + ": cannot open: " + std::strerror(errno));
    }
    kb::KnowledgeBase kb(kb_path, kb::OpenMode::create, upgrade_notice(kb_path));
    kb::Transaction transaction(kb.database());
    IngestCounts counts;
    Progress progress("ingest", "lines");
    bool failed = false; // without --keep-going, the first error stops all writing
    std::string line;    // one buffer for every line: its capacity is the limit, once
    for (std::size_t f = 0; f < files.size(); ++f) {
        const std::string& path = files[f];
        // A CR ending the line is not counted against the limit: one byte more is kept.
        LineReader in(streams[f] ? streams[f].get() : stdin, kb::max_trace_line_bytes + 1);
        const std::string name = path == "-" ? "<stdin>" : path;
        std::uint32_t number = 0;
        for (LineReader::Status status; (status = in.next(line)) != LineReader::Status::end;) {
            ++number;
            progress.tick();
            auto report = [&](const TraceError& e) {
                diagnostics.add_line(Severity::error, name, number,
                                     e.field.empty() ? e.message : e.field + ": " + e.message);
            };
            if (status == LineReader::Status::too_long) {
                report({"", kb::line_too_long_message()});
                failed = true;
                ++counts.skipped;
                continue;
            }
            if (!line.empty() && line.back() == '\r') line.pop_back();
            if (line.find_first_not_of(" \t") == std::string::npos) continue;
            auto parsed = kb::parse_trace_line(line);
            if (auto* e = std::get_if<TraceError>(&parsed)) {
                report(*e);
                failed = true;
                ++counts.skipped;
                continue;
            }
            Trace& trace = std::get<Trace>(parsed);
            const auto errors = validate_trace(trace, *domain);
            for (const auto& e : errors)
                report(e);
            if (!errors.empty()) {
                failed = true;
                ++counts.skipped;
                continue;
            }
            if (failed && !keep_going) continue; // keep validating, to report every error
            kb::canonicalize(trace, *domain);
            const auto rewards = extract_feedback_rewards(trace, *domain, options);
            switch (kb.add_trace(trace, rewards, *domain)) {
            case kb::AddOutcome::added:
                ++counts.added;
                // An answer that gives no feedback reward is kept in the trace, but said.
                for (const auto& e : unrewarded_answers(trace, *domain, options))
                    diagnostics.add_line(Severity::warning, name, number,
                                         e.field + ": " + e.message);
                break;
            case kb::AddOutcome::already_present:
                ++counts.present;
                break;
            case kb::AddOutcome::conflict:
                report({"trace", "a different trace with id '" + trace.id +
                                     "' is already in the knowledge base"});
                failed = true;
                ++counts.skipped;
                break;
            }
        }
        if (in.failed()) throw IoError(name + ": cannot read: " + std::strerror(errno));
    }
    progress.done();
    print(diagnostics);
    if (failed && !keep_going) {
        std::fprintf(
            stderr,
            "ingest: nothing ingested: %zu line%s with errors (use --keep-going to skip them)\n",
            counts.skipped, counts.skipped == 1 ? "" : "s");
        return input_error; // the transaction rolls back
    }
    transaction.commit();
    std::printf("ingest: %zu trace%s added, %zu already present", counts.added,
                counts.added == 1 ? "" : "s", counts.present);
    if (counts.skipped > 0) std::printf(", %zu skipped", counts.skipped);
    std::printf("\n");
    return failed ? input_error : success;
}

} // namespace

void add_ingest(CLI::App& app, int& exit_code) {
    auto* cmd =
        app.add_subcommand("ingest", "Add interaction traces (JSON Lines) to a knowledge base");
    auto kb = std::make_shared<std::string>();
    auto domain = std::make_shared<std::string>();
    auto files = std::make_shared<std::vector<std::string>>();
    auto keep_going = std::make_shared<bool>(false);
    auto window = std::make_shared<double>(0);
    cmd->add_option("--kb", *kb, "The knowledge base (an SQLite file; created if missing)")
        ->required();
    cmd->add_option("--domain", *domain, "The domain that traces are validated against")
        ->required();
    cmd->add_flag("--keep-going", *keep_going,
                  "Skip bad lines, land the rest, list what was skipped (exit 1)");
    auto* window_option =
        cmd->add_option("--answer-window", *window,
                        "Seconds after which an unanswered robot action gets the domain's "
                        "silence value as its feedback reward")
            ->check(CLI::Validator(
                [](const std::string& input) -> std::string {
                    const char* first = input.data();
                    const char* end = input.data() + input.size();
                    double value = 0;
                    const auto [ptr, ec] = std::from_chars(first, end, value);
                    if (first == end || ptr != end || ec != std::errc() || !std::isfinite(value) ||
                        value <= 0)
                        return "expected a positive number of seconds, found '" + input + "'";
                    return {};
                },
                "a positive number"));
    cmd->add_option("files", *files,
                    "JSON Lines files, one trace per line; - (the default) reads standard input");
    cmd->footer("One invocation is one transaction: every trace lands or none does. A trace "
                "already present "
                "is skipped; a different trace under an existing id is an error.");
    cmd->callback([=, &exit_code] {
        FeedbackOptions options;
        if (window_option->count() > 0) options.answer_window_seconds = *window;
        exit_code = run_ingest(*kb, *domain, *files, *keep_going, options);
    });
}

} // namespace rapport::cli

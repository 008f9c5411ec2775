// `rapport kb stats` and `rapport kb export`.
#include "apps/cli.hpp"

#include "kb/knowledge_base.hpp"
#include "kb/trace_json.hpp"
#include "rules/printable.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>

namespace rapport::cli {

namespace {

int run_stats(const std::string& path) {
    kb::KnowledgeBase kb(path, kb::OpenMode::read_only);
    const kb::Stats s = kb.stats();
    std::printf("users             %lld\n", static_cast<long long>(s.users));
    std::printf("traces            %lld\n", static_cast<long long>(s.traces));
    std::printf("open traces       %lld\n", static_cast<long long>(s.open_traces));
    std::printf("obsels            %lld\n", static_cast<long long>(s.obsels));
    std::printf("feedback rewards  %lld (%lld positive, %lld negative)\n",
                static_cast<long long>(s.feedback_rewards), static_cast<long long>(s.positive),
                static_cast<long long>(s.negative));
    std::printf("contradictions    %lld open, %lld resolved\n",
                static_cast<long long>(s.open_contradictions),
                static_cast<long long>(s.resolved_contradictions));
    // Names and texts from the file are escaped: a knowledge base is a file anyone can write.
    for (const auto& suggestion : s.suggestions)
        std::printf("suggested attribute: %s\n", printable(suggestion).c_str());
    if (!s.per_action.empty()) {
        std::vector<std::pair<std::string, std::string>> names;
        std::size_t aw = 8, bw = 6;
        for (const auto& a : s.per_action) {
            names.emplace_back(printable(a.activity), printable(a.action));
            aw = std::max(aw, names.back().first.size());
            bw = std::max(bw, names.back().second.size());
        }
        std::printf("\n%-*s  %-*s  %8s  %8s\n", static_cast<int>(aw), "activity",
                    static_cast<int>(bw), "action", "positive", "negative");
        for (std::size_t i = 0; i < s.per_action.size(); ++i)
            std::printf("%-*s  %-*s  %8lld  %8lld\n", static_cast<int>(aw), names[i].first.c_str(),
                        static_cast<int>(bw), names[i].second.c_str(),
                        static_cast<long long>(s.per_action[i].positive),
                        static_cast<long long>(s.per_action[i].negative));
    }
    return success;
}

int run_export(const std::string& path, const std::string& format) {
    if (format != "jsonl")
        throw UsageError("unknown export format '" + format + "'; the format is jsonl");
    kb::KnowledgeBase kb(path, kb::OpenMode::read_only);
    kb.for_each_trace([&](const Trace& t) {
        std::string line;
        try {
            // The JSON library escapes C0 controls; DEL and C1 too, so that an export shown on
            // a terminal can't drive it (the same JSON value: ingest reads back the same).
            line = terminal_safe_json(kb::to_json_line(t)) + "\n";
        } catch (const nlohmann::json::exception&) {
            // Ingest only stores JSON strings, but a knowledge base is a file anyone can write.
            throw IoError(path + ": trace '" + printable(t.id) +
                          "' holds text that is not UTF-8, which JSON cannot carry; nothing "
                          "after it was exported");
        }
        std::fwrite(line.data(), 1, line.size(), stdout);
    });
    if (std::fflush(stdout) != 0) throw IoError("standard output: cannot write");
    return success;
}

// A database error may quote what the knowledge base holds.
template <typename Run>
int with_printable_errors(Run run) {
    try {
        return run();
    } catch (const IoError& e) {
        throw IoError(printable(e.what()));
    }
}

} // namespace

void add_kb(CLI::App& app, int& exit_code) {
    auto* kb = app.add_subcommand("kb", "Inspect a knowledge base");
    kb->require_subcommand(1);
    auto path = std::make_shared<std::string>();
    auto* stats = kb->add_subcommand(
        "stats",
        "Counts of users, traces (and open ones), obsels, feedback rewards and contradictions");
    stats->add_option("--kb", *path, "The knowledge base")->required();
    stats->callback(
        [=, &exit_code] { exit_code = with_printable_errors([&] { return run_stats(*path); }); });
    auto format = std::make_shared<std::string>("jsonl");
    auto* exp = kb->add_subcommand(
        "export", "Write every trace back as JSON Lines, in the order they were added");
    exp->add_option("--kb", *path, "The knowledge base")->required();
    exp->add_option("--format", *format, "Output format (jsonl)")->capture_default_str();
    exp->callback([=, &exit_code] {
        exit_code = with_printable_errors([&] { return run_export(*path, *format); });
    });
}

} // namespace rapport::cli

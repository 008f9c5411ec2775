// `rapport kb stats` and `rapport kb export`.
#include "apps/cli.hpp"

#include "kb/knowledge_base.hpp"
#include "kb/trace_json.hpp"

#include <cstdio>

namespace rapport::cli {

namespace {

int run_stats(const std::string& path) {
    kb::KnowledgeBase kb(path, kb::OpenMode::read_only);
    const kb::Stats s = kb.stats();
    std::printf("users             %lld\n", static_cast<long long>(s.users));
    std::printf("traces            %lld\n", static_cast<long long>(s.traces));
    std::printf("obsels            %lld\n", static_cast<long long>(s.obsels));
    std::printf("feedback rewards  %lld (%lld positive, %lld negative)\n",
                static_cast<long long>(s.feedback_rewards), static_cast<long long>(s.positive),
                static_cast<long long>(s.negative));
    std::printf("contradictions    %lld open, %lld resolved\n",
                static_cast<long long>(s.open_contradictions),
                static_cast<long long>(s.resolved_contradictions));
    for (const auto& suggestion : s.suggestions)
        std::printf("suggested attribute: %s\n", suggestion.c_str());
    if (!s.per_action.empty()) {

        std::size_t aw = 8, bw = 6;
        for (const auto& a : s.per_action) {
            aw = std::max(aw, a.activity.size());
            bw = std::max(bw, a.action.size());
        }
        std::printf("\n%-*s  %-*s  %8s  %8s\n", static_cast<int>(aw), "activity",
                    static_cast<int>(bw), "action", "positive", "negative");
        for (const auto& a : s.per_action)
            std::printf("%-*s  %-*s  %8lld  %8lld\n", static_cast<int>(aw), a.activity.c_str(),
                        static_cast<int>(bw), a.action.c_str(), static_cast<long long>(a.positive),
                        static_cast<long long>(a.negative));
    }
    return success;
}

int run_export(const std::string& path, const std::string& format) {
    if (format != "jsonl")
        throw UsageError("unknown export format '" + format + "'; the format is jsonl");
    kb::KnowledgeBase kb(path, kb::OpenMode::read_only);
    kb.for_each_trace([](const Trace& t) {
        const std::string line = kb::to_json_line(t) + "\n";
        std::fwrite(line.data(), 1, line.size(), stdout);
    });
    if (std::fflush(stdout) != 0) throw IoError("standard output: cannot write");
    return success;
}

} // namespace

void add_kb(CLI::App& app, int& exit_code) {
    auto* kb = app.add_subcommand("kb", "Inspect a knowledge base");
    kb->require_subcommand(1);
    auto path = std::make_shared<std::string>();
    auto* stats = kb->add_subcommand(
        "stats", "Counts of users, traces, obsels, feedback rewards and contradictions");
    stats->add_option("--kb", *path, "The knowledge base")->required();
    stats->callback([=, &exit_code] { exit_code = run_stats(*path); });
    auto format = std::make_shared<std::string>("jsonl");
    auto* exp = kb->add_subcommand(
        "export", "Write every trace back as JSON Lines, in the order they were added");
    exp->add_option("--kb", *path, "The knowledge base")->required();
    exp->add_option("--format", *format, "Output format (jsonl)")->capture_default_str();
    exp->callback([=, &exit_code] { exit_code = run_export(*path, *format); });
}

} // namespace rapport::cli

// `rapport kb stats`, `rapport kb users` and `rapport kb export`.
#include "apps/cli.hpp"

#include "kb/knowledge_base.hpp"
#include "kb/trace_json.hpp"
#include "rules/printable.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <optional>

namespace rapport::cli {

namespace {

// A probability as `kb users` shows it: two decimals.
std::string probability_text(double p) {
    char buffer[16];
    std::snprintf(buffer, sizeof buffer, "%.2f", p);
    return buffer;
}

std::string fmt_inferred(const std::string& attribute, const std::string& value, double p) {
    return printable(attribute) + "=" + printable(value) + " (inferred, " + probability_text(p) +
           ")";
}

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

// Each user's profile: the values their latest trace gave, then each unknown attribute with what
// profile completion inferred of it: `attribute=value (inferred, 0.97)` when the likeliest value
// has at least kb::known_probability (shown as known), else `attribute=? (v1 0.60, v2 0.40)`.
// With a domain, an unknown attribute nothing was inferred of yet shows as `attribute=?`.
int run_users(const std::string& path, const std::string& domain_path) {
    std::optional<Domain> domain;
    if (!domain_path.empty()) {
        Diagnostics diagnostics;
        domain = load_domain(domain_path, diagnostics);
        if (!domain) {
            print(diagnostics);
            return input_error;
        }
    }
    kb::KnowledgeBase kb(path, kb::OpenMode::read_only);
    const auto users = kb.users();
    std::size_t width = 4;
    for (const auto& u : users)
        width = std::max(width, printable(u.name).size());
    std::printf("%-*s  %6s  %s\n", static_cast<int>(width), "user", "traces", "profile");
    for (const auto& u : users) {
        std::string line;
        auto item = [&](const std::string& text) { line += (line.empty() ? "" : "  ") + text; };
        for (const auto& [k, v] : u.profile)
            item(printable(k) + "=" + printable(v));
        std::vector<std::string> unknown; // in the order inferred, then the domain's others
        for (const auto& i : u.inferred)
            if (std::find(unknown.begin(), unknown.end(), i.attribute) == unknown.end())
                unknown.push_back(i.attribute);
        if (domain)
            for (const auto& a : domain->profile)
                if (std::none_of(u.profile.begin(), u.profile.end(),
                                 [&](const auto& p) { return p.first == a.name; }) &&
                    std::find(unknown.begin(), unknown.end(), a.name) == unknown.end())
                    unknown.push_back(a.name);
        for (const auto& attribute : unknown) {
            std::vector<const kb::InferredValue*> values;
            for (const auto& i : u.inferred)
                if (i.attribute == attribute) values.push_back(&i);
            if (!values.empty() && values.front()->probability >= kb::known_probability) {
                item(fmt_inferred(attribute, values.front()->value, values.front()->probability));
                continue;
            }
            std::string text = printable(attribute) + "=?";
            for (std::size_t k = 0; k < values.size(); ++k)
                text += std::string(k == 0 ? " (" : ", ") + printable(values[k]->value) + " " +
                        probability_text(values[k]->probability) +
                        (k + 1 == values.size() ? ")" : "");
            item(text);
        }
        std::printf("%-*s  %6lld  %s\n", static_cast<int>(width), printable(u.name).c_str(),
                    static_cast<long long>(u.traces), line.c_str());
    }
    if (std::fflush(stdout) != 0) throw IoError("standard output: cannot write");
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
    auto domain = std::make_shared<std::string>();
    auto* users = kb->add_subcommand(
        "users",
        "Each user's profile, with the values inferred where their traces left it unknown");
    users->add_option("--kb", *path, "The knowledge base")->required();
    users->add_option("--domain", *domain,
                      "The domain, to show the unknown attributes nothing was inferred of yet");
    users->footer("An unknown value inferred with probability at least 0.95 shows as known: "
                  "attribute=value (inferred, P); one less certain shows as attribute=? with "
                  "each value's probability. `rapport learn` infers them.");
    users->callback([=, &exit_code] {
        exit_code = with_printable_errors([&] { return run_users(*path, *domain); });
    });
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

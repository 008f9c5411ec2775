// A progress line on stderr for long work, shown only when stderr is a terminal.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdio>
#include <string>
#include <unistd.h>

namespace rapport::cli {

class Progress {
public:
    Progress(std::string what, std::string unit, std::size_t total = 0)
        : what_(std::move(what))
        , unit_(std::move(unit))
        , total_(total)
        , enabled_(::isatty(2) == 1) {}
    ~Progress() { done(); }

    void tick(std::size_t n = 1) {
        count_ += n;
        if (!enabled_) return;
        const auto now = std::chrono::steady_clock::now();
        if (now - last_ < std::chrono::milliseconds(100)) return;
        last_ = now;
        if (total_ > 0) {
            const int width = 30;
            const int filled = static_cast<int>(width * count_ / total_);
            std::fprintf(stderr, "\r%s [%s%s] %zu/%zu %s", what_.c_str(),
                         std::string(filled, '#').c_str(), std::string(width - filled, ' ').c_str(),
                         count_, total_, unit_.c_str());
        } else {
            std::fprintf(stderr, "\r%s: %zu %s", what_.c_str(), count_, unit_.c_str());
        }
        shown_ = true;
    }

    void done() {
        if (shown_) std::fprintf(stderr, "\r\033[K");
        shown_ = false;
    }

private:
    std::string what_, unit_;
    std::size_t total_, count_ = 0;
    bool enabled_, shown_ = false;
    std::chrono::steady_clock::time_point last_{};
};

} // namespace rapport::cli

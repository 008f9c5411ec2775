#include "rules/suggest.hpp"

#include "rules/limits.hpp"

#include <algorithm>
#include <numeric>

namespace rapport {

namespace {
std::size_t edit_distance(std::string_view a, std::string_view b) {
    std::vector<std::size_t> row(b.size() + 1);
    std::iota(row.begin(), row.end(), 0);
    for (std::size_t i = 1; i <= a.size(); ++i) {
        std::size_t diagonal = row[0];
        row[0] = i;
        for (std::size_t j = 1; j <= b.size(); ++j) {
            const std::size_t up = row[j];
            row[j] =
                std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
            diagonal = up;
        }
    }
    return row[b.size()];
}
} // namespace

std::string closest_name(std::string_view name, const std::vector<std::string_view>& candidates) {
    constexpr std::size_t longest_compared = max_name_bytes; // a longer one suggests nothing
    if (name.size() > longest_compared) return {};
    std::string_view best;
    std::size_t best_distance = std::max<std::size_t>(1, name.size() / 3) + 1;
    for (const auto candidate : candidates) {
        if (candidate.size() > longest_compared) continue;
        const std::size_t d = edit_distance(name, candidate);
        // A prefix such as 'teen' for 'teenage' is a likely slip too.
        const bool prefix = name.size() >= 3 && candidate.starts_with(name);
        const std::size_t score = prefix ? std::min<std::size_t>(d, 1) : d;
        if (score < best_distance) {
            best_distance = score;
            best = candidate;
        }
    }
    return std::string(best);
}

std::string did_you_mean(std::string_view name, const std::vector<std::string_view>& candidates) {
    const std::string best = closest_name(name, candidates);
    return best.empty() ? std::string() : "; did you mean '" + best + "'?";
}

} // namespace rapport

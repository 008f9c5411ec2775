#include "rules/domain.hpp"

#include <algorithm>
#include <limits>

namespace rapport {

namespace {
template <typename Range>
std::optional<std::size_t> index_by_name(const Range& range, std::string_view name) {
    for (std::size_t i = 0; i < range.size(); ++i)
        if (range[i].name == name) return i;
    return std::nullopt;
}
} // namespace

std::optional<std::size_t> Attribute::value_index(std::string_view value) const {
    for (std::size_t i = 0; i < values.size(); ++i)
        if (values[i] == value) return i;
    return std::nullopt;
}

std::optional<std::size_t> Activity::action_index(std::string_view name) const {
    return index_by_name(actions, name);
}
std::optional<std::size_t> Activity::phase_index(std::string_view name) const {
    return index_by_name(phases, name);
}
std::optional<std::size_t> Domain::activity_index(std::string_view name) const {
    return index_by_name(activities, name);
}
std::optional<std::size_t> Domain::feedback_index(std::string_view name) const {
    return index_by_name(feedback, name);
}

Schema::Schema(const Domain& domain, std::size_t activity)
    : domain_(&domain)
    , activity_(activity) {
    for (const auto& a : domain.profile)
        attributes_.push_back(&a);
    for (const auto& a : domain.activities[activity].context)
        attributes_.push_back(&a);
    for (const Attribute* a : attributes_)
        cardinalities_.push_back(a->values.size());
}

std::optional<std::size_t> Schema::find(std::string_view name) const {
    for (std::size_t i = 0; i < attributes_.size(); ++i)
        if (attributes_[i]->name == name) return i;
    return std::nullopt;
}

std::size_t Schema::situation_count() const {
    std::size_t n = 1;
    for (const auto* a : attributes_) {
        const std::size_t k = a->values.size();
        if (k != 0 && n > std::numeric_limits<std::size_t>::max() / k)
            return std::numeric_limits<std::size_t>::max();
        n *= k;
    }
    return n;
}

} // namespace rapport

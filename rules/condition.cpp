#include "rules/condition.hpp"

#include "rules/domain.hpp"

#include <limits>

namespace rapport {

Condition Condition::any(const Schema& schema) {
    Condition c;
    c.masks_.resize(schema.size());
    for (std::size_t i = 0; i < schema.size(); ++i)
        c.masks_[i] = full_mask(schema.cardinality(i));
    return c;
}

Condition Condition::exactly(const Schema& schema, const Situation& situation) {
    Condition c;
    c.masks_.resize(schema.size());
    for (std::size_t i = 0; i < schema.size(); ++i)
        c.masks_[i] = ValueMask{1} << situation[i];
    return c;
}

bool Condition::is_any(const Schema& schema, std::size_t attribute) const {
    return masks_[attribute] == full_mask(schema.cardinality(attribute));
}

bool Condition::contains(const Condition& other) const {
    for (std::size_t i = 0; i < masks_.size(); ++i)
        if ((other.masks_[i] & ~masks_[i]) != 0) return false;
    return true;
}

bool Condition::intersects(const Condition& other) const {
    for (std::size_t i = 0; i < masks_.size(); ++i)
        if ((other.masks_[i] & masks_[i]) == 0) return false;
    return true;
}

std::size_t Condition::coverage() const {
    std::size_t n = 1;
    for (const ValueMask m : masks_) {
        const auto k = static_cast<std::size_t>(std::popcount(m));
        if (k != 0 && n > std::numeric_limits<std::size_t>::max() / k)
            return std::numeric_limits<std::size_t>::max();
        n *= k;
    }
    return n;
}

namespace {
// Orders two masks of one attribute: the full one first, then by values ascending.
// As lists of values: below the lowest bit where they differ both list the same values; the
// one with that bit lists the smaller value next and sorts first, unless the other lists
// nothing more (a prefix sorts first).
int compare_masks(ValueMask a, ValueMask b, ValueMask full) {
    if (a == b) return 0;
    if (a == full) return -1;
    if (b == full) return 1;
    const int d = std::countr_zero(a ^ b);
    const bool a_has = ((a >> d) & 1) != 0;
    const bool other_ends = ((a_has ? b : a) >> d) == 0;
    return a_has != other_ends ? -1 : 1;
}
} // namespace

int Condition::compare(const Schema& schema, const Condition& a, const Condition& b) {
    for (std::size_t i = 0; i < a.masks_.size(); ++i)
        if (const int c = compare_masks(a.masks_[i], b.masks_[i], full_mask(schema.cardinality(i)));
            c != 0)
            return c;
    return 0;
}

} // namespace rapport

// The backups of one action and their partition into cells by a set of attributes: the
// machinery shared by the generalised and oracle learners; and the statements learners write.
#pragma once

#include "rules/domain.hpp"
#include "rules/statement.hpp"
#include "rules/trace.hpp"

#include <cstddef>
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

namespace rapport::learn {

// The statements learners write.
inline Statement important(std::size_t action, std::vector<std::size_t> attributes) {
    Statement s;
    s.kind = StatementKind::important;
    s.action = action;
    s.attributes = std::move(attributes);
    return s;
}

inline Statement reward(std::size_t action, Condition condition, double value) {
    Statement s;
    s.kind = StatementKind::reward;
    s.action = action;
    s.condition = std::move(condition);
    s.value = value;
    return s;
}

inline bool positive(double value) {
    return value >= 0;
} // the paper's feedback direction

// Every feedback reward of one action, in arrival order (the backup set BR).
class Backups {
public:
    explicit Backups(std::size_t attributes)
        : stride_(attributes) {}
    std::size_t size() const { return values_.size(); }
    const std::uint8_t* situation(std::size_t i) const { return situations_.data() + i * stride_; }
    double value(std::size_t i) const { return values_[i]; }
    // A backup an expert set aside (`keep-feedback`): kept, but no longer in any cell.
    bool discarded(std::size_t i) const { return i < discarded_.size() && discarded_[i]; }
    void discard(std::size_t i) {
        discarded_.resize(values_.size(), false);
        discarded_[i] = true;
    }

    std::size_t stride() const { return stride_; }
    void add(const Situation& s, double value) {
        situations_.insert(situations_.end(), s.begin(), s.end());
        values_.push_back(value);
    }

private:
    std::size_t stride_;
    std::vector<std::uint8_t> situations_;
    std::vector<double> values_;
    std::vector<bool> discarded_;
};

// One cell: the backups that share the values of the partition's attributes.
struct Cell {
    std::vector<std::uint32_t> members; // backup indices, in arrival order
    double value = 0;                   // the paper's running average fct(v_lr, v_fr)
    std::uint32_t positives = 0;
    std::uint32_t negatives = 0;
    std::uint64_t tracked_values = 0; // the values of the partition's tracked attribute seen here

    bool mixed() const { return positives > 0 && negatives > 0; }
};

class Partition {
public:
    Partition() = default;
    // `tracked` is an attribute outside the partition whose values each cell records.
    explicit Partition(std::vector<std::size_t> attributes, std::size_t tracked = SIZE_MAX)
        : attributes_(std::move(attributes))
        , tracked_(tracked) {}

    const std::vector<std::size_t>& attributes() const { return attributes_; }
    std::string key(const std::uint8_t* situation) const {
        std::string k(attributes_.size(), '\0');
        for (std::size_t i = 0; i < attributes_.size(); ++i)
            k[i] = static_cast<char>(situation[attributes_[i]]);
        return k;
    }
    const Cell* find(const std::uint8_t* situation) const {
        const auto it = cells_.find(key(situation));
        return it == cells_.end() ? nullptr : &it->second;
    }
    // Adds backup `i`: the first value of a cell sets its direction; later ones of the same
    // direction are averaged in, as Algorithm 1's fct; opposite ones leave the value alone.
    const Cell& add(const Backups& backups, std::uint32_t i) {
        Cell& c = cells_[key(backups.situation(i))];
        const double v = backups.value(i);
        if (c.members.empty())
            c.value = v;
        else if (positive(v) == positive(c.value))
            c.value = (c.value + v) / 2;
        const bool was_mixed = c.mixed();
        (positive(v) ? c.positives : c.negatives)++;
        if (!was_mixed && c.mixed()) ++mixed_;
        if (tracked_ != SIZE_MAX)
            c.tracked_values |= std::uint64_t{1} << backups.situation(i)[tracked_];
        c.members.push_back(i);
        return c;
    }
    void rebuild(const Backups& backups) {
        cells_.clear();
        mixed_ = 0;
        for (std::uint32_t i = 0; i < backups.size(); ++i)
            if (!backups.discarded(i)) add(backups, i);
    }
    // How many cells hold backups of both directions.
    std::size_t mixed_cells() const { return mixed_; }
    std::size_t tracked() const { return tracked_; }

    const std::unordered_map<std::string, Cell>& cells() const { return cells_; }

private:
    std::vector<std::size_t> attributes_;
    std::size_t tracked_ = SIZE_MAX;
    std::unordered_map<std::string, Cell> cells_;
    std::size_t mixed_ = 0;
};

} // namespace rapport::learn

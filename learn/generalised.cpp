#include "learn/cell_learner.hpp"
#include "learn/cells.hpp"
#include "learn/learners.hpp"

#include <algorithm>
#include <bit>

namespace rapport::learn {

namespace {

// ---------------------------------------------------------------------------------------
// Algorithm 2. The paper leaves its details open; the readings chosen here keep its promise
// (no information lost, generalise as far as the evidence allows):
// - The learned reward a feedback reward is compared with is its own cell (the most specific
//   learned reward covering it, the one the compiler lets decide).
// - On a contradiction, the related backups are that cell's backups with the cell's direction;
//   the attributes marked important are a smallest set that tells the feedback reward apart
//   from every one of them (greedy set cover), so that no more is specialised than needed.
// - A feedback reward identical on every attribute to an opposite backup cannot be explained
//   by any attribute (an exception, or an attribute missing from the domain, footnote 3): it
//   goes to EC for an expert and nothing is marked.
// - An attribute is falsely important when the backups stay consistent without it (no cell
//   of the others holds both directions) and the feedback reward's cell without it holds
//   backups of at least two of its values: the paper's "same feedback direction with only one
//   different attribute value", checked against all the backups.

class GeneralisedLearner final : public CellLearner {
public:
    GeneralisedLearner(const Schema& schema, const RuleBase& initial)
        : CellLearner(schema, initial) {
        track_without_ = true;
        for (auto& st : actions_)
            set_important(st, st.important);
    }

    void consume(const FeedbackReward& fr, const Verdict* verdict) override {
        ActionState& st = actions_[fr.action];
        if (verdict) apply(st, *verdict, fr);
        const std::uint8_t* s = fr.situation.data();
        if (const Cell* cell = st.cells.find(s);
            cell && positive(cell->value) != positive(fr.value)) {
            std::vector<std::uint32_t> related;
            for (const std::uint32_t i : cell->members)
                if (positive(st.backups.value(i)) == positive(cell->value)) related.push_back(i);
            const auto marked = explanation(st, fr, related);
            if (marked.empty()) {
                contradictions_.push_back(
                    {fr.action, cell_condition(st, fr.situation), cell->value, fr});
            } else {
                std::vector<std::size_t> important = st.important;
                important.insert(important.end(), marked.begin(), marked.end());
                add_backup(st, fr);
                set_important(st, std::move(important));
                unmark_false_important(st, fr);
                return;
            }
        }
        add_backup(st, fr);
        unmark_false_important(st, fr);
    }

private:
    // A smallest set of attributes (greedy) on which every related backup differs from `fr`;
    // empty when some related backup is the same situation.
    std::vector<std::size_t> explanation(const ActionState& st, const FeedbackReward& fr,
                                         std::vector<std::uint32_t> uncovered) const {
        const std::uint8_t* f = fr.situation.data();
        for (const std::uint32_t i : uncovered)
            if (std::equal(f, f + st.backups.stride(), st.backups.situation(i))) return {};
        std::vector<std::size_t> chosen;
        while (!uncovered.empty()) {
            std::size_t best = SIZE_MAX;
            std::size_t best_hits = 0;
            std::size_t best_mixed = SIZE_MAX;
            for (std::size_t x = 0; x < schema_.size(); ++x) {
                if (std::binary_search(st.important.begin(), st.important.end(), x) ||
                    std::find(chosen.begin(), chosen.end(), x) != chosen.end())
                    continue;
                std::size_t hits = 0;
                for (const std::uint32_t i : uncovered)
                    hits += st.backups.situation(i)[x] != f[x];
                if (hits == 0 || hits < best_hits) continue;
                // Among attributes that explain as much, the one that leaves the fewest mixed
                // cells over all the backups; then declaration order.
                const std::size_t mixed = mixed_cells_with(st, chosen, x, fr);
                if (hits > best_hits || mixed < best_mixed) {
                    best = x;
                    best_hits = hits;
                    best_mixed = mixed;
                }
            }
            chosen.push_back(best);
            std::erase_if(uncovered, [&](std::uint32_t i) {
                return st.backups.situation(i)[best] != f[best];
            });
        }
        return chosen;
    }

    std::size_t mixed_cells_with(const ActionState& st, const std::vector<std::size_t>& chosen,
                                 std::size_t x, const FeedbackReward& fr) const {
        std::vector<std::size_t> attributes = st.important;
        attributes.insert(attributes.end(), chosen.begin(), chosen.end());
        attributes.push_back(x);
        Partition p(std::move(attributes));
        p.rebuild(st.backups);
        const Cell* c = p.find(fr.situation.data());
        const bool fr_mixes = c && !c->mixed() && positive(c->value) != positive(fr.value);
        return p.mixed_cells() + (fr_mixes ? 1 : 0);
    }

    void unmark_false_important(ActionState& st, const FeedbackReward& fr) {
        for (std::size_t k = 0; k < st.without.size(); ++k) {
            const Partition& p = st.without[k];
            if (p.mixed_cells() != 0) continue;
            const Cell* c = p.find(fr.situation.data());
            if (!c || std::popcount(c->tracked_values) < 2) continue;
            std::vector<std::size_t> rest = p.attributes();
            set_important(st, std::move(rest));
            k = SIZE_MAX; // the partitions were rebuilt: check the remaining attributes again
        }
    }
};

} // namespace

std::unique_ptr<Learner> make_generalised_learner(const Schema& schema, const RuleBase& initial) {
    return std::make_unique<GeneralisedLearner>(schema, initial);
}

} // namespace rapport::learn

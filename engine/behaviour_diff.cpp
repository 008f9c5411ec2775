#include "engine/behaviour_diff.hpp"

#include "engine/dynamics.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <map>
#include <string_view>
#include <tuple>
#include <unordered_map>

namespace rapport::engine {

// ---------------------------------------------------------------------------------------------
// Count

Count::Count(std::uint64_t n) {
    for (; n != 0; n >>= 32)
        limbs_.push_back(static_cast<std::uint32_t>(n));
}

Count& Count::operator+=(const Count& other) {
    if (limbs_.size() < other.limbs_.size()) limbs_.resize(other.limbs_.size(), 0);
    std::uint64_t carry = 0;
    for (std::size_t i = 0; i < limbs_.size(); ++i) {
        const std::uint64_t sum =
            carry + limbs_[i] + (i < other.limbs_.size() ? other.limbs_[i] : 0U);
        limbs_[i] = static_cast<std::uint32_t>(sum);
        carry = sum >> 32;
    }
    if (carry != 0) limbs_.push_back(static_cast<std::uint32_t>(carry));
    return *this;
}

Count& Count::operator*=(std::uint32_t factor) {
    if (factor == 0) {
        limbs_.clear();
        return *this;
    }
    std::uint64_t carry = 0;
    for (auto& limb : limbs_) {
        const std::uint64_t product = std::uint64_t{limb} * factor + carry;
        limb = static_cast<std::uint32_t>(product);
        carry = product >> 32;
    }
    if (carry != 0) limbs_.push_back(static_cast<std::uint32_t>(carry));
    return *this;
}

std::strong_ordering operator<=>(const Count& a, const Count& b) {
    if (a.limbs_.size() != b.limbs_.size()) return a.limbs_.size() <=> b.limbs_.size();
    for (std::size_t i = a.limbs_.size(); i-- > 0;)
        if (a.limbs_[i] != b.limbs_[i]) return a.limbs_[i] <=> b.limbs_[i];
    return std::strong_ordering::equal;
}

std::string Count::str() const {
    if (limbs_.empty()) return "0";
    // Nine decimal digits at a time, by long division of the limbs.
    std::vector<std::uint32_t> n = limbs_;
    std::vector<std::uint32_t> groups;
    while (!n.empty()) {
        std::uint64_t rest = 0;
        for (std::size_t i = n.size(); i-- > 0;) {
            const std::uint64_t cur = (rest << 32) | n[i];
            n[i] = static_cast<std::uint32_t>(cur / 1'000'000'000U);
            rest = cur % 1'000'000'000U;
        }
        groups.push_back(static_cast<std::uint32_t>(rest));
        while (!n.empty() && n.back() == 0)
            n.pop_back();
    }
    std::string out = std::to_string(groups.back());
    for (std::size_t i = groups.size() - 1; i-- > 0;) {
        const std::string g = std::to_string(groups[i]);
        out += std::string(9 - g.size(), '0') + g;
    }
    return out;
}

std::string Count::grouped() const {
    const std::string digits = str();
    std::string out;
    for (std::size_t i = 0; i < digits.size(); ++i) {
        if (i > 0 && (digits.size() - i) % 3 == 0) out += ',';
        out += digits[i];
    }
    return out;
}

double Count::share_of(const Count& whole) const {
    // Each number as its top three limbs (at least 64 significant bits) times a power of two.
    auto approx = [](const Count& c, int& exponent) {
        long double v = 0;
        const std::size_t low = c.limbs_.size() > 3 ? c.limbs_.size() - 3 : 0;
        for (std::size_t i = c.limbs_.size(); i-- > low;)
            v = v * 4294967296.0L + c.limbs_[i];
        exponent = static_cast<int>(32 * low);
        return v;
    };
    if (whole.is_zero()) return 0;
    int ea = 0, eb = 0;
    const long double a = approx(*this, ea);
    const long double b = approx(whole, eb);
    return static_cast<double>(std::ldexp(a / b, ea - eb));
}

Count count_situations(const Condition& condition) {
    Count n(1);
    for (std::size_t i = 0; i < condition.size(); ++i)
        n *= static_cast<std::uint32_t>(std::popcount(condition.mask(i)));
    return n;
}

bool BehaviourDiff::same() const {
    return std::all_of(phases.begin(), phases.end(),
                       [](const PhaseDiff& p) { return p.changed.is_zero(); });
}

namespace {

using Masks = std::vector<ValueMask>;

bool intersects(const ValueMask* a, const ValueMask* b, std::size_t n) {
    for (std::size_t i = 0; i < n; ++i)
        if ((a[i] & b[i]) == 0) return false;
    return true;
}

// Does `outer` hold every situation of `inner`?
bool contains(const ValueMask* outer, const ValueMask* inner, std::size_t n) {
    for (std::size_t i = 0; i < n; ++i)
        if ((inner[i] & ~outer[i]) != 0) return false;
    return true;
}

const ValueMask* masks_of(const Condition& c, Masks& buffer) {
    buffer.resize(c.size());
    for (std::size_t i = 0; i < c.size(); ++i)
        buffer[i] = c.mask(i);
    return buffer.data();
}

Count count_of(const ValueMask* box, std::size_t n) {
    Count c(1);
    for (std::size_t i = 0; i < n; ++i)
        c *= static_cast<std::uint32_t>(std::popcount(box[i]));
    return c;
}

// The situation space cut into regions (boxes: a value set per attribute) by a binary tree of
// splits on one attribute's values. Every condition the partition was refined by matches each
// region everywhere or nowhere.
class Partition {
public:
    Partition(const Schema& schema, std::size_t max_regions)
        : schema_(schema)
        , n_(schema.size())
        , max_regions_(max_regions)
        , split_on_(schema.size(), false) {
        const Condition any = Condition::any(schema);
        for (std::size_t i = 0; i < n_; ++i)
            boxes_.push_back(any.mask(i));
        nodes_.push_back(Node{});
        nodes_[0].region = 0;
        leaf_.push_back(0);
        outside_.push_back(false);
    }

    std::size_t attributes() const { return n_; }
    std::size_t regions() const { return leaf_.size(); }
    const ValueMask* box(std::uint32_t r) const { return boxes_.data() + std::size_t{r} * n_; }
    bool split_on(std::size_t attribute) const { return split_on_[attribute]; }

    Condition condition(const ValueMask* box) const {
        Condition c = Condition::any(schema_);
        for (std::size_t i = 0; i < n_; ++i)
            c.set_mask(i, box[i]);
        return c;
    }
    // A situation of region r: its first value of every attribute.
    Situation representative(std::uint32_t r) const {
        Situation s(n_);
        for (std::size_t i = 0; i < n_; ++i)
            s[i] = static_cast<std::uint8_t>(std::countr_zero(box(r)[i]));
        return s;
    }

    std::uint32_t locate(const Situation& s) const {
        std::uint32_t at = 0;
        while (nodes_[at].region < 0) {
            const Node& node = nodes_[at];
            at = (node.in >> s[node.attribute]) & 1U ? node.child_in : node.child_out;
        }
        return static_cast<std::uint32_t>(nodes_[at].region);
    }

    // Calls visit(region) for every region the box intersects, until visit returns false;
    // returns whether it never did.
    template <typename Visit>
    bool intersecting(const ValueMask* masks, Visit visit) const {
        stack_.assign(1, 0);
        while (!stack_.empty()) {
            const Node& node = nodes_[stack_.back()];
            stack_.pop_back();
            if (node.region >= 0) {
                const auto r = static_cast<std::uint32_t>(node.region);
                if (intersects(box(r), masks, n_) && !visit(r)) return false;
                continue;
            }
            const ValueMask m = masks[node.attribute];
            if (m & node.out) stack_.push_back(node.child_out);
            if (m & node.in) stack_.push_back(node.child_in);
        }
        return true;
    }

    // Splits region r until no condition cuts any of its pieces (the first piece keeps r).
    // With a focus, only the pieces some focus condition meets are refined: the focus
    // conditions first, then the cuts; the pieces outside every focus condition are left
    // whole and marked outside().
    void refine(std::uint32_t r, std::vector<const ValueMask*> cuts,
                const std::vector<const ValueMask*>* focus = nullptr) {
        struct Task {
            std::uint32_t node;
            std::vector<const ValueMask*> cuts, focus;
        };
        std::vector<Task> tasks;
        tasks.push_back(
            {leaf_[r], std::move(cuts), focus ? *focus : std::vector<const ValueMask*>{}});
        while (!tasks.empty()) {
            Task task = std::move(tasks.back());
            tasks.pop_back();
            const auto region = static_cast<std::uint32_t>(nodes_[task.node].region);
            const ValueMask* c = nullptr;
            if (focus) {
                std::erase_if(task.focus, [&](const ValueMask* f) {
                    work(1);
                    return !intersects(box(region), f, n_);
                });
                outside_[region] = task.focus.empty();
                if (task.focus.empty()) continue;
                for (const ValueMask* f : task.focus)
                    if (!contains(f, box(region), n_)) {
                        c = f;
                        break;
                    }
            }
            if (!c) {
                std::erase_if(task.cuts, [&](const ValueMask* x) {
                    work(1);
                    return !intersects(box(region), x, n_) || contains(x, box(region), n_);
                });
                if (task.cuts.empty()) continue;
                c = task.cuts.front();
            }
            // Split on the first attribute the cutting condition restricts here.
            std::size_t i = 0;
            while ((box(region)[i] & ~c[i]) == 0)
                ++i;
            if (regions() >= max_regions_)
                throw DiffLimit("the rules cut the situations into more than " +
                                std::to_string(max_regions_) + " regions");
            const ValueMask in = box(region)[i] & c[i];
            const ValueMask out = box(region)[i] & ~c[i];
            const auto piece = static_cast<std::uint32_t>(regions());
            const Masks copy(box(region), box(region) + n_);
            boxes_.insert(boxes_.end(), copy.begin(), copy.end());
            boxes_[std::size_t{region} * n_ + i] = in;
            boxes_[std::size_t{piece} * n_ + i] = out;
            split_on_[i] = true;
            const auto a = static_cast<std::uint32_t>(nodes_.size());
            nodes_.push_back(Node{});
            nodes_.back().region = region;
            nodes_.push_back(Node{});
            nodes_.back().region = piece;
            Node& node = nodes_[task.node];
            node = Node{static_cast<std::uint32_t>(i), in, out, a, a + 1, -1};
            leaf_[region] = a;
            leaf_.push_back(a + 1);
            outside_.push_back(false);
            tasks.push_back({a + 1, task.cuts, task.focus});
            tasks.push_back({a, std::move(task.cuts), std::move(task.focus)});
        }
    }

    // A region no focus condition meets (see refine): the same in both rule bases.
    bool outside(std::uint32_t r) const { return outside_[r]; }

    // Counts elementary steps; past the budget the partition is too complex to answer on.
    void work(std::uint64_t steps) const {
        work_ += steps;
        if (work_ > work_budget)
            throw DiffLimit("comparing the rules takes more than " + std::to_string(work_budget) +
                            " steps");
    }

private:
    static constexpr std::uint64_t work_budget = 4'000'000'000;
    struct Node {
        std::uint32_t attribute = 0;
        ValueMask in = 0, out = 0; // the values of each child (within this node's values)
        std::uint32_t child_in = 0, child_out = 0;
        std::int64_t region = -1; // a leaf: its region
    };
    const Schema& schema_;
    std::size_t n_;
    std::size_t max_regions_;
    std::vector<ValueMask> boxes_; // regions x attributes
    std::vector<Node> nodes_;
    std::vector<std::uint32_t> leaf_; // per region, its node
    std::vector<bool> outside_;       // per region
    std::vector<bool> split_on_;
    mutable std::vector<std::uint32_t> stack_;
    mutable std::uint64_t work_ = 0;
};

// Refines the partition until every action of a phase before the last takes each whole region,
// for every combination of its outcomes, into one region: then the next phase's values are the
// same after the action from every situation of a region, so are its Q values and choices.
void stabilise(Partition& part, const Schema& schema, const std::vector<const Dynamics*>& sides) {
    const Activity& activity = schema.activity();
    std::vector<std::size_t> moving;
    for (std::size_t a = 0; a < activity.actions.size(); ++a)
        if (activity.actions[a].phase + 1 < activity.phases.size()) moving.push_back(a);
    const std::size_t n = part.attributes();
    bool changed = true;
    Masks image;
    std::vector<std::uint32_t> hits;
    while (changed) {
        changed = false;
        for (std::uint32_t r = 0; r < part.regions();) {
            const Situation rep = part.representative(r);
            bool split = false;
            for (const Dynamics* dynamics : sides) {
                for (const std::size_t a : moving) {
                    const auto effects = dynamics->effects(rep, a);
                    // The attributes the action sets, each with the values it may take.
                    std::vector<std::pair<std::size_t, std::vector<std::size_t>>> sets;
                    for (std::size_t x = 0; x < effects.size(); ++x) {
                        if (!effects[x] || !part.split_on(x)) continue; // an untested attribute
                        std::vector<std::size_t> values;
                        for (const auto& [v, p] : effects[x]->outcomes)
                            if (p != 0) values.push_back(v);
                        sets.emplace_back(x, std::move(values));
                    }
                    if (sets.empty()) continue;
                    // Every combination of outcomes, as an odometer.
                    std::vector<std::size_t> at(sets.size(), 0);
                    while (!split) {
                        image.assign(part.box(r), part.box(r) + n);
                        for (std::size_t k = 0; k < sets.size(); ++k)
                            image[sets[k].first] = ValueMask{1} << sets[k].second[at[k]];
                        hits.clear();
                        part.intersecting(image.data(), [&](std::uint32_t q) {
                            hits.push_back(q);
                            return true;
                        });
                        part.work(hits.size() + 1);
                        if (hits.size() > 1) {
                            // Pull each region the image meets back onto r: its values on the
                            // attributes the action does not set.
                            std::vector<Masks> pulled;
                            for (const std::uint32_t q : hits) {
                                Masks m(part.box(q), part.box(q) + n);
                                for (const auto& [x, values] : sets)
                                    m[x] = full_mask(schema.cardinality(x));
                                pulled.push_back(std::move(m));
                            }
                            std::vector<const ValueMask*> cuts;
                            for (const auto& m : pulled)
                                cuts.push_back(m.data());
                            part.refine(r, std::move(cuts));
                            split = true;
                            break;
                        }
                        std::size_t k = 0;
                        while (k < sets.size() && ++at[k] == sets[k].second.size())
                            at[k++] = 0;
                        if (k == sets.size()) break;
                    }
                    if (split) break;
                }
                if (split) break;
            }
            if (split) {
                changed = true; // r shrank: check it again; its new pieces come later
                continue;
            }
            ++r;
        }
    }
}

// What one action is worth in one region, as the compiler computes it.
struct Cell {
    float value = 0;  // the table's reward
    double shown = 0; // the same before rounding to float, for display
    bool valid = true;
};

// Fills cells[r] for one action, walking each of its rules' coverage over the regions.
void evaluate_action(const Partition& part, const std::vector<const Statement*>& statements,
                     Combine combine, std::vector<Cell>& cells) {
    const std::size_t regions = part.regions();
    cells.assign(regions, Cell{});
    std::vector<std::size_t> decided(regions, std::numeric_limits<std::size_t>::max());
    std::vector<double> sum(regions, 0);
    std::vector<std::uint32_t> count(regions, 0);
    Masks buffer;
    for (const Statement* s : statements) {
        const ValueMask* m = masks_of(s->condition, buffer);
        if (s->kind == StatementKind::forbid) {
            part.intersecting(m, [&](std::uint32_t r) {
                cells[r].valid = false;
                return true;
            });
            continue;
        }
        const std::size_t coverage = s->condition.coverage();
        part.intersecting(m, [&](std::uint32_t r) {
            if (combine == Combine::sum) {
                // Summed in float, in rule order, as the table is.
                cells[r].value += static_cast<float>(s->value);
                sum[r] += s->value;
                return true;
            }
            // The most specific rules decide; equally specific ones are averaged.
            if (coverage > decided[r]) return true;
            if (coverage < decided[r]) {
                decided[r] = coverage;
                sum[r] = 0;
                count[r] = 0;
            }
            sum[r] += s->value;
            ++count[r];
            return true;
        });
    }
    for (std::size_t r = 0; r < regions; ++r) {
        Cell& c = cells[r];
        if (combine == Combine::sum)
            c.shown = sum[r];
        else if (count[r] > 0) {
            c.shown = sum[r] / count[r];
            c.value = static_cast<float>(c.shown);
        }
        if (!c.valid) c.value = 0, c.shown = 0;
    }
}

// Summarises a set of whole regions as a few conditions that cover exactly them: a greedy
// cover on value sets (espresso-lite). Regions differing in one attribute's values merge;
// each condition then grows value by value while it stays inside the set; conditions the
// others cover are dropped; the result is checked to cover exactly the set, else the merged
// (disjoint) conditions are kept.
class Summariser {
public:
    Summariser(const Partition& part, const Schema& schema)
        : part_(part)
        , schema_(schema)
        , n_(schema.size())
        , mark_(part.regions(), 0) {
        for (std::size_t i = 0; i < n_; ++i)
            if (part.split_on(i)) tested_.push_back(i);
    }

    std::vector<CoveredCondition> operator()(const std::vector<std::uint32_t>& regions) {
        ++stamp_;
        for (const std::uint32_t r : regions)
            mark_[r] = stamp_;
        budget_ = 200'000 + 50 * regions.size();

        std::vector<Masks> merged;
        for (const std::uint32_t r : regions)
            merged.emplace_back(part_.box(r), part_.box(r) + n_);
        merge(merged);

        std::vector<Masks> cover = merged;
        std::sort(cover.begin(), cover.end(), [&](const Masks& a, const Masks& b) {
            return count_of(a.data(), n_) > count_of(b.data(), n_);
        });
        for (auto& box : cover)
            expand(box);
        drop_redundant(cover);
        if (!exact(cover, merged)) cover = merged;

        std::vector<CoveredCondition> out;
        for (const auto& box : cover)
            out.push_back({part_.condition(box.data()), count_of(box.data(), n_)});
        std::sort(out.begin(), out.end(),
                  [&](const CoveredCondition& a, const CoveredCondition& b) {
                      if (a.situations != b.situations) return a.situations > b.situations;
                      return Condition::compare(schema_, a.condition, b.condition) < 0;
                  });
        return out;
    }

private:
    bool spend(std::size_t steps) {
        if (budget_ < steps) {
            budget_ = 0;
            return false;
        }
        budget_ -= steps;
        return true;
    }

    // Is every situation of the box in the summarised set? (The partition covers the box, so
    // it is when every region it meets is in the set.)
    bool inside(const Masks& box) {
        std::size_t visited = 0;
        const bool ok = part_.intersecting(box.data(), [&](std::uint32_t r) {
            ++visited;
            return mark_[r] == stamp_;
        });
        spend(visited);
        return ok;
    }

    // Boxes equal but on one attribute merge into one, until none do. They stay disjoint.
    void merge(std::vector<Masks>& boxes) {
        for (bool again = true; again;) {
            again = false;
            for (const std::size_t i : tested_) {
                std::unordered_map<std::string, std::size_t> at;
                std::vector<Masks> out;
                for (auto& box : boxes) {
                    std::string key(reinterpret_cast<const char*>(box.data()),
                                    box.size() * sizeof(ValueMask));
                    std::fill_n(key.begin() + static_cast<std::ptrdiff_t>(i * sizeof(ValueMask)),
                                sizeof(ValueMask), '\0');
                    const auto [it, fresh] = at.emplace(std::move(key), out.size());
                    if (fresh) {
                        out.push_back(std::move(box));
                    } else {
                        out[it->second][i] |= box[i];
                        again = true;
                    }
                }
                boxes = std::move(out);
            }
        }
    }

    // Grows the box on each attribute, all values at once, else value by value, while it stays
    // inside the set.
    void expand(Masks& box) {
        for (const std::size_t i : tested_) {
            const ValueMask full = full_mask(schema_.cardinality(i));
            if (box[i] == full || budget_ == 0) continue;
            const ValueMask was = box[i];
            box[i] = full;
            if (inside(box)) continue;
            box[i] = was;
            for (ValueMask rest = full & ~was; rest != 0 && budget_ > 0; rest &= rest - 1) {
                const ValueMask bit = rest & (~rest + 1);
                box[i] |= bit;
                if (!inside(box)) box[i] &= ~bit;
            }
        }
    }

    // Whether the union of `boxes` (except `skip`) holds every situation of `box`: split the
    // box where a covering candidate cuts it, as an explicit stack (no recursion depth).
    // Answers false when the budget runs out.
    bool covered(const Masks& box, const std::vector<Masks>& boxes, std::size_t skip) {
        std::vector<Masks> stack{box};
        while (!stack.empty()) {
            Masks b = std::move(stack.back());
            stack.pop_back();
            if (!spend(boxes.size())) return false;
            const Masks* cutting = nullptr;
            bool done = false;
            for (std::size_t k = 0; k < boxes.size() && !done; ++k) {
                if (k == skip || !intersects(boxes[k].data(), b.data(), n_)) continue;
                if (contains(boxes[k].data(), b.data(), n_)) done = true;
                if (!cutting) cutting = &boxes[k];
            }
            if (done) continue;
            if (!cutting) return false;
            for (std::size_t i = 0; i < n_; ++i) {
                const ValueMask out = b[i] & ~(*cutting)[i];
                if (out == 0) continue;
                Masks outside = b;
                outside[i] = out;
                b[i] &= (*cutting)[i];
                stack.push_back(std::move(outside));
                stack.push_back(std::move(b));
                break;
            }
        }
        return true;
    }

    // Drops the boxes the others cover, the smallest first.
    void drop_redundant(std::vector<Masks>& boxes) {
        for (std::size_t k = boxes.size(); k-- > 0;) {
            if (budget_ == 0) return;
            if (covered(boxes[k], boxes, k)) boxes.erase(boxes.begin() + static_cast<long>(k));
        }
    }

    // The cover holds exactly the set: each of its boxes is inside, and it covers every merged
    // box (which together are the set).
    bool exact(const std::vector<Masks>& cover, const std::vector<Masks>& merged) {
        for (const auto& box : cover)
            if (!inside(box)) return false;
        for (const auto& box : merged)
            if (!covered(box, cover, cover.size())) return false;
        return true;
    }

    const Partition& part_;
    const Schema& schema_;
    std::size_t n_;
    std::vector<std::size_t> tested_;
    std::vector<std::uint32_t> mark_;
    std::uint32_t stamp_ = 0;
    std::size_t budget_ = 0;
};

// Each distinct condition once, in canonical order (so that the same rules in another order
// cut the same regions), as masks.
std::vector<Masks> distinct(const Schema& schema, std::vector<const Condition*> all) {
    std::sort(all.begin(), all.end(), [&](const Condition* a, const Condition* b) {
        return Condition::compare(schema, *a, *b) < 0;
    });
    all.erase(std::unique(all.begin(), all.end(),
                          [](const Condition* a, const Condition* b) { return *a == *b; }),
              all.end());
    std::vector<Masks> out;
    Masks buffer;
    for (const Condition* c : all) {
        masks_of(*c, buffer);
        out.push_back(buffer);
    }
    return out;
}

std::vector<const ValueMask*> pointers(const std::vector<Masks>& masks) {
    std::vector<const ValueMask*> out;
    for (const auto& m : masks)
        out.push_back(m.data());
    return out;
}

bool same_rule(const Statement* a, const Statement* b) {
    return a->kind == b->kind && a->condition == b->condition && a->value == b->value;
}

// The rules of one action that differ between the two sides: outside their conditions the
// action's reward and validity are the same. Summed in float (Combine::sum), the order of the
// rules counts too: every rule from the first place where the two lists differ. Otherwise the
// rules in one list and not the other (a multiset difference).
void differing(const std::vector<const Statement*>& a, const std::vector<const Statement*>& b,
               Combine combine, std::vector<const Condition*>& out) {
    if (combine == Combine::sum) {
        std::size_t k = 0;
        while (k < a.size() && k < b.size() && same_rule(a[k], b[k]))
            ++k;
        for (std::size_t i = k; i < a.size(); ++i)
            out.push_back(&a[i]->condition);
        for (std::size_t i = k; i < b.size(); ++i)
            out.push_back(&b[i]->condition);
        return;
    }
    std::vector<bool> matched(b.size(), false);
    for (const Statement* x : a) {
        bool found = false;
        for (std::size_t j = 0; j < b.size() && !found; ++j)
            if (!matched[j] && same_rule(x, b[j])) found = matched[j] = true;
        if (!found) out.push_back(&x->condition);
    }
    for (std::size_t j = 0; j < b.size(); ++j)
        if (!matched[j]) out.push_back(&b[j]->condition);
}

// Compares the two sides on one partition, phase by phase.
class Comparison {
public:
    Comparison(const Schema& schema, const std::vector<const RuleBase*>& sides,
               const std::vector<const Dynamics*>& dynamics, const DiffOptions& options,
               BehaviourDiff& out)
        : schema_(schema)
        , dynamics_(dynamics)
        , options_(options)
        , out_(out)
        , by_action_(2,
                     std::vector<std::vector<const Statement*>>(schema.activity().actions.size())) {
        for (std::size_t side = 0; side < 2; ++side)
            for (const auto& s : sides[side]->statements) // the group's behaviour
                if ((s.kind == StatementKind::forbid || s.kind == StatementKind::reward) &&
                    s.user.empty())
                    by_action_[side][s.action].push_back(&s);
    }

    // Each side's reward and forbid rules of an action, in rule order.
    const std::vector<const Statement*>& rules(std::size_t side, std::size_t action) const {
        return by_action_[side][action];
    }

    // Phase p on `part`, skipping the regions outside its focus. With `future`, Q adds the
    // discounted value of the next phase after each action (next_value, per side and region)
    // and `value` receives this phase's; without, the choice is the phase's rewards' alone.
    void phase(const Partition& part, std::size_t p, bool future,
               const std::vector<std::vector<double>>& next_value,
               std::vector<std::vector<double>>& value) {
        const Activity& activity = schema_.activity();
        const auto& actions = activity.phases[p].actions;
        const bool last = p + 1 == activity.phases.size();
        const std::size_t regions = part.regions();
        // cells[side][k][r]: action k of the phase in region r.
        std::vector<std::vector<std::vector<Cell>>> cells(
            2, std::vector<std::vector<Cell>>(actions.size()));
        for (std::size_t side = 0; side < 2; ++side)
            for (std::size_t k = 0; k < actions.size(); ++k)
                evaluate_action(part, by_action_[side][actions[k]], options_.combine,
                                cells[side][k]);

        std::map<std::pair<std::vector<std::size_t>, std::vector<std::size_t>>,
                 std::vector<std::uint32_t>>
            choice_groups;
        std::map<std::tuple<std::size_t, bool, double, bool, double>, std::vector<std::uint32_t>>
            reward_groups;
        PhaseDiff& pd = out_.phases[p];
        std::vector<double> q(actions.size());
        std::vector<std::size_t> best[2];
        for (std::uint32_t r = 0; r < regions; ++r) {
            if (part.outside(r)) continue;
            const Situation rep = part.representative(r);
            for (std::size_t side = 0; side < 2; ++side) {
                double top = -std::numeric_limits<double>::infinity();
                for (std::size_t k = 0; k < actions.size(); ++k) {
                    const Cell& c = cells[side][k][r];
                    if (!c.valid) continue;
                    double expected = 0;
                    if (future && !last)
                        for (const auto& [s, prob] : dynamics_[side]->next(rep, actions[k]))
                            expected += prob * next_value[side][part.locate(s)];
                    q[k] = static_cast<double>(c.value) + options_.discount * expected;
                    top = std::max(top, q[k]);
                }
                best[side].clear();
                const bool any = top > -std::numeric_limits<double>::infinity();
                for (std::size_t k = 0; k < actions.size() && any; ++k)
                    if (cells[side][k][r].valid &&
                        q[k] >= top - options_.tie_tolerance * (1 + std::abs(top)))
                        best[side].push_back(actions[k]);
                if (future) value[side][r] = any ? top : 0; // nothing allowed ends it: V = 0
            }
            const Count size = count_of(part.box(r), schema_.size());
            if (best[0] != best[1]) {
                choice_groups[{best[0], best[1]}].push_back(r);
                pd.changed += size;
                continue;
            }
            bool rewards_changed = false;
            for (std::size_t k = 0; k < actions.size(); ++k) {
                const Cell& a = cells[0][k][r];
                const Cell& b = cells[1][k][r];
                // A reward changes where the table's float changes and the rules' value does
                // (summing in float, rules in another order may round differently: no change).
                if (a.valid == b.valid && (!a.valid || a.value == b.value || a.shown == b.shown))
                    continue;
                reward_groups[{actions[k], a.valid, a.shown, b.valid, b.shown}].push_back(r);
                rewards_changed = true;
            }
            if (rewards_changed) pd.rewards_changed += size;
        }
        if (choice_groups.empty() && reward_groups.empty()) return;
        Summariser summarise(part, schema_);
        auto total = [&](const std::vector<std::uint32_t>& members) {
            Count n;
            for (const std::uint32_t r : members)
                n += count_of(part.box(r), schema_.size());
            return n;
        };
        for (auto& [key, members] : choice_groups)
            pd.changes.push_back({key.first, key.second, total(members), summarise(members)});
        // The largest change first; the map's order (by tie sets) breaks ties.
        std::stable_sort(pd.changes.begin(), pd.changes.end(),
                         [](const ChoiceChange& a, const ChoiceChange& b) {
                             return a.situations > b.situations;
                         });
        for (auto& [key, members] : reward_groups) {
            const auto& [action, from_valid, from, to_valid, to] = key;
            pd.reward_changes.push_back(
                {action, {from_valid, from}, {to_valid, to}, total(members), summarise(members)});
        }
        // By action in declaration order (the map's), then the largest first.
        std::stable_sort(pd.reward_changes.begin(), pd.reward_changes.end(),
                         [&](const RewardChange& a, const RewardChange& b) {
                             if (a.action != b.action) return a.action < b.action;
                             return a.situations > b.situations;
                         });
    }

private:
    const Schema& schema_;
    const std::vector<const Dynamics*>& dynamics_;
    const DiffOptions& options_;
    BehaviourDiff& out_;
    std::vector<std::vector<std::vector<const Statement*>>> by_action_;
};

} // namespace

BehaviourDiff diff_behaviour(const Schema& schema, const RuleBase& old_rules,
                             const RuleBase& new_rules, const DiffOptions& options) {
    const Activity& activity = schema.activity();
    const std::vector<const RuleBase*> sides{&old_rules, &new_rules};
    const Dynamics old_dynamics(schema, old_rules), new_dynamics(schema, new_rules);
    const std::vector<const Dynamics*> dynamics{&old_dynamics, &new_dynamics};

    BehaviourDiff out;
    out.situations = Count(1);
    for (std::size_t i = 0; i < schema.size(); ++i)
        out.situations *= static_cast<std::uint32_t>(schema.cardinality(i));
    out.phases.resize(activity.phases.size());
    for (std::size_t p = 0; p < activity.phases.size(); ++p)
        out.phases[p].phase = p;
    Comparison compare(schema, sides, dynamics, options, out);

    // Does some action before the last phase move the context?
    bool moving = false;
    auto moves = [&](const Statement& s) {
        return s.kind == StatementKind::after &&
               activity.actions[s.action].phase + 1 < activity.phases.size();
    };
    for (const auto& s : activity.dynamics)
        moving = moving || moves(s);
    for (const RuleBase* side : sides)
        for (const auto& s : side->statements)
            moving = moving || moves(s);

    if (!moving) {
        // Each situation's phases form a chain of their own, and a phase's choice is its
        // rewards' alone: each phase on a partition of its own rules, refined only where a
        // rule differs between the sides (elsewhere nothing can change).
        for (std::size_t p = 0; p < activity.phases.size(); ++p) {
            std::vector<const Condition*> all, focus;
            for (const std::size_t a : activity.phases[p].actions) {
                for (std::size_t side = 0; side < 2; ++side)
                    for (const Statement* s : compare.rules(side, a))
                        all.push_back(&s->condition);
                differing(compare.rules(0, a), compare.rules(1, a), options.combine, focus);
            }
            if (focus.empty()) continue;
            const auto cuts = distinct(schema, all);
            const auto focused = distinct(schema, focus);
            const auto focus_pointers = pointers(focused);
            Partition part(schema, options.max_regions);
            part.refine(0, pointers(cuts), &focus_pointers);
            out.regions += part.regions();
            std::vector<std::vector<double>> unused;
            compare.phase(part, p, false, unused, unused);
        }
        return out;
    }

    // With dynamics, a phase's choice depends on the values of the states its actions reach:
    // one partition for all phases, cut by every rule and `after` statement (of the actions
    // before the last phase: those of the last lead to the final state), then stabilised.
    std::vector<const Condition*> all;
    for (const auto& s : activity.dynamics)
        if (moves(s)) all.push_back(&s.condition);
    for (const RuleBase* side : sides)
        for (const auto& s : side->statements)
            if (((s.kind == StatementKind::forbid || s.kind == StatementKind::reward) &&
                 s.user.empty()) ||
                moves(s))
                all.push_back(&s.condition);
    Partition part(schema, options.max_regions);
    part.refine(0, pointers(distinct(schema, all)));
    stabilise(part, schema, dynamics);
    out.regions = part.regions();
    // Backwards through the phases, as the solver's one pass: V of the next phase per region.
    std::vector<std::vector<double>> next_value(2, std::vector<double>(part.regions(), 0.0));
    std::vector<std::vector<double>> value = next_value;
    for (std::size_t p = activity.phases.size(); p-- > 0;) {
        compare.phase(part, p, true, next_value, value);
        std::swap(value, next_value);
    }
    return out;
}

} // namespace rapport::engine

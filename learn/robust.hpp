// Rapport's robust learner: its memory model, which bounds what it may keep.
#pragma once

#include "learn/learner.hpp"

#include <cstddef>
#include <memory>
#include <optional>
#include <vector>

namespace rapport::learn {

// The robust learner's memory model. It keeps, per action and candidate set of at most three
// attributes, a table of counts (robust_bytes_per_set, its weight included), which takes
// robust_bytes_per_used_table more once the action's feedback reaches it, and in it one entry
// per combination of the set's values that the feedback has shown (robust_bytes_per_cell; a
// yes shows it to the phase's other actions too); the
// figures are measured (glibc, libstdc++), with a margin. make_learner throws LearnerLimitError
// when the tables alone would pass robust_memory_limit (a domain of many attributes: the sets
// grow with the cube of their number), and consume or restore when the entries would; memory
// then grows with the feedback, never past the bound (`memory_limit`, for tests).
constexpr std::size_t robust_memory_limit = std::size_t{1} << 30;
constexpr std::size_t robust_bytes_per_set = 80;
constexpr std::size_t robust_bytes_per_used_table = 120;
constexpr std::size_t robust_bytes_per_cell = 40;
// Per situation answered, the answers of its phase's actions (a yes infers a no for the others
// not answered there): this much, and robust_bytes_per_situation_action per action of the phase
// (from the layout, not measured: a hash node of 80 bytes with its key, vector and hash, the
// bucket, and the vector's block of 8 bytes per action, with a margin).
constexpr std::size_t robust_bytes_per_situation = 128;
constexpr std::size_t robust_bytes_per_situation_action = 8;
// The number of candidate sets of a domain of `attributes` attributes (at most three each,
// the empty set included), and the bytes of their tables for `actions` actions.
double robust_candidate_sets(std::size_t attributes);
double robust_table_bytes(std::size_t attributes, std::size_t actions);

// The robust learner with another bound than robust_memory_limit (for tests).
std::unique_ptr<Learner> make_robust_learner(const Schema& schema, const RuleBase& initial,
                                             std::size_t memory_limit = robust_memory_limit);

// The robust learner's posterior over an action's chance of a yes in one situation, for
// Thompson sampling (engine/explore.hpp): a mixture, over its candidate sets of attributes, of
// one Beta distribution each, weighted by the set's posterior weight (the weights sum to 1).
// A set's component is its cell's Beta(w/2 + yes, w/2 + no + e·o) where the situation's
// combination has counts (o: the yes answers to the phase's other actions in its situations
// that this action was not answered in, e: the phase's weight of such an inferred no), else Beta(2g
// + l, 2(1 - g) + c - l) over its c answered combinations of total chance l, g the phase's guess
// for the action (1/2 before the phase has a liked combination): the mean the learner gives an
// unseen combination, with the weight of c + 2 answers. An action without feedback yet is Beta(1,
// 1). Sets under 1e-9 of the weight are left out.
struct BetaComponent {
    double weight = 1, alpha = 1, beta = 1;
    bool operator==(const BetaComponent&) const = default;
};
using ChancePosterior = std::vector<BetaComponent>;

// Per action of the learner's activity, in declaration order, the posterior in `situation`
// (profile values, then the context, Schema order); nullopt when `learner` is not the robust
// learner (make_learner(Algorithm::robust, ...), make_robust_learner). A robust learner fed the
// knowledge base's feedback rewards (KnowledgeBase::for_each_feedback_reward), or the one of a
// learn::Session with Algorithm::robust, has exactly the posterior its rule file was written
// from.
std::optional<std::vector<ChancePosterior>> robust_posteriors(const Learner& learner,
                                                              const Situation& situation);

} // namespace rapport::learn

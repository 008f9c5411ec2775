// Profile completion (paper, Definition 1: a profile value may be null; §VIII: profiles completed
// from the interaction traces): a distribution over the values a user's profile left unknown,
// from what the user answered so far under the group rules.
//
// The model. The unknown attributes U of the user get a uniform prior over every combination c
// of their values. Each feedback reward r of the user, its situation completed with c (the
// values r's trace gave stay), is an answer whose direction the rules predict: with the reward
// r's action gets there (engine::evaluate_phase, most specific rule) above 0 they predict a yes,
// below 0 a no, exactly 0 (no rule, or a forbidden action) nothing. Its likelihood is 1 - flip
// when r's direction (its value >= 0, the learners' direction) is the predicted one, flip when it
// is the other, and 1/2 when nothing is predicted. The posterior of c is proportional to the
// product of the likelihoods; each attribute's distribution is its marginal.
#pragma once

#include "rules/rule_base.hpp"
#include "rules/trace.hpp"

#include <algorithm>
#include <cstddef>
#include <stdexcept>
#include <vector>

namespace rapport::kb {
class KnowledgeBase;
}

namespace rapport::engine {

// The chance that an answer goes against what the rules predict (a wrong answer, or a rule
// still wrong).
inline constexpr double completion_flip = 0.1;
// The most combinations of unknown values completed at once (a decision, an inference).
inline constexpr std::size_t max_completions = 4096;

// The distribution over one profile attribute's values (schema index, one probability per value).
struct AttributeBelief {
    std::size_t attribute = 0;
    std::vector<double> probability;
    bool operator==(const AttributeBelief&) const = default;
    // The likeliest value (the first of equal ones) and its probability.
    std::size_t likeliest() const {
        return static_cast<std::size_t>(std::max_element(probability.begin(), probability.end()) -
                                        probability.begin());
    }
    double top() const { return probability[likeliest()]; }
};

// The refusal of a completion with more than max_completions combinations.
class CompletionLimitError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

// The marginal of each attribute of `unknown` (profile schema indices, ascending) given the
// user's `answers` (feedback rewards of the schema's activity), under `rules`. Throws
// CompletionLimitError beyond max_completions combinations, std::invalid_argument when flip is
// not in (0, 1/2).
std::vector<AttributeBelief> complete_profile(const Schema& schema, const RuleBase& rules,
                                              const std::vector<std::size_t>& unknown,
                                              const std::vector<FeedbackReward>& answers,
                                              double flip = completion_flip);

// A situation with its unknown values filled in, and how likely that is.
struct Completion {
    Situation situation;
    double probability = 0;
};

// Every way of filling the unknown_value entries of `situation` (profile attributes only), each
// attribute independently by its belief in `beliefs`, uniformly when it has none; those of
// probability 0 left out. Throws CompletionLimitError beyond max_completions.
std::vector<Completion> completions(const Schema& schema, const Situation& situation,
                                    const std::vector<AttributeBelief>& beliefs);

// Profile completion for every user of a knowledge base under `rules` (the group rules of the
// schema's activity): the attributes their latest trace leaves unknown, from their feedback
// rewards in the activity; what is stored is replaced (a user whose latest trace is whole has
// nothing inferred). Call inside a Transaction. Returns how many users have unknown values. A
// user beyond max_completions keeps nothing inferred (their values stay unknown).
std::size_t infer_profiles(kb::KnowledgeBase& kb, const Schema& schema, const RuleBase& rules);
// The same for one user, reading that user's traces only (the robot API after a learning step,
// for the users whose interactions it learned from). Returns whether the user has unknown
// values.
bool infer_profile(kb::KnowledgeBase& kb, const Schema& schema, const RuleBase& rules,
                   const std::string& user);
// A user's feedback rewards in the schema's activity, from the traces `kb` stores of them: what
// their profile completion weighs (the robot API adds an interaction's own answers to them).
std::vector<FeedbackReward> user_answers(kb::KnowledgeBase& kb, const Schema& schema,
                                         const std::string& user);

} // namespace rapport::engine

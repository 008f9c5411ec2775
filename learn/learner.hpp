// The learners a user picks (paper §VI, and Rapport's robust one): each consumes feedback
// rewards one at a time, in trace order, and rewrites a rule base of `important` statements and
// `reward` rules. The experiment's baselines are apart, in learn/baselines.hpp; the protocol
// that feeds a learner and keeps its rule file is learn/session.hpp.
#pragma once

#include "rules/rule_base.hpp"
#include "rules/trace.hpp"

#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace rapport::learn {

// direct: the paper's Algorithm 1; generalised: its Algorithm 2; robust: Rapport's own.
enum class Algorithm { direct, generalised, robust };

// The name a rule file's `learned by` line, the knowledge base and --algorithm use.
std::optional<Algorithm> algorithm_named(std::string_view name);
const char* algorithm_name(Algorithm algorithm);
// "direct, generalised or robust", for messages.
const char* algorithm_names();

// A feedback reward that contradicts a learned reward (the set EC of Algorithm 1).
struct Contradiction {
    std::size_t action = 0;
    Condition rule;        // the learned reward's condition
    double rule_value = 0; // and its value when the feedback arrived
    FeedbackReward feedback;
};

// An expert's resolution of a contradiction (`rapport review`), applied when its feedback
// reward is consumed. `keep-rule` needs none: the feedback reward is simply not fed.
struct Verdict {
    enum class Kind {
        keep_feedback, // the learned rule was wrong: it is dropped and the feedback counts
        split,         // `attribute` explains the difference
        // the feedback is its user's exception: it and that user's later answers in the
        // contradicted rule's cell are held back from the group, and the user's rule is written
        // (learn/exceptions.hpp)
        exception,
    };
    Kind kind = Kind::keep_feedback;
    std::size_t attribute = 0;
};

// The answers behind one learned reward rule (the robust learner's evidence).
struct Evidence {
    std::size_t action = 0;
    Condition rule;
    std::uint64_t yes = 0, no = 0;
};

class Learner {
public:
    virtual ~Learner() = default;

    // Replays a feedback reward that the rule base already reflects (the backups BR of
    // Algorithm 2), to restore the learner's state without learning from it again.
    virtual void restore(const FeedbackReward& feedback, const Verdict* verdict = nullptr) = 0;
    // Learns from one feedback reward.
    virtual void consume(const FeedbackReward& feedback, const Verdict* verdict = nullptr) = 0;

    // The learned rule base, in canonical order (Order::any skips the sorting, for a caller
    // such as the simulator's compiler that does not depend on the order).
    enum class Order { canonical, any };
    virtual RuleBase rule_base(Order order = Order::canonical) const = 0;

    // The yes and no answers behind each learned reward rule, for learners that keep them.
    virtual std::vector<Evidence> evidence() const { return {}; }

    // The learned reward rule about the group that decides for `situation` (the most specific
    // one matching, as the compiler picks it), or nullopt when none matches. By default from
    // rule_base(); learners that can find it without building every rule do.
    virtual std::optional<Statement> deciding(std::size_t action, const Situation& situation) const;

    // The learner that learns the group's rules: itself, or the one a layer wraps.
    virtual const Learner& group() const { return *this; }

    // The contradictions found since the last call.
    std::vector<Contradiction> take_contradictions() { return std::move(contradictions_); }

protected:
    std::vector<Contradiction> contradictions_;
};

// The group reward rule of `rules` that decides for `situation` (Learner::deciding).
std::optional<Statement> most_specific(const RuleBase& rules, std::size_t action,
                                       const Situation& situation);

// A learner refused a task it cannot do within its memory bound (README, "Limits"): an input
// error, reported with the message and exit code 1, before anything is written.
class LearnerLimitError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

// A learner over one activity, starting from `initial` (a learned rule file read back: its
// `reward` rules for direct, its `important` statements for generalised). The robust learner's
// state is its evidence: it is restored from the backups alone. Throws LearnerLimitError when
// the robust learner's tables would pass its memory bound (learn/robust.hpp).
std::unique_ptr<Learner> make_learner(Algorithm algorithm, const Schema& schema,
                                      const RuleBase& initial);

} // namespace rapport::learn

// The learning protocol, the one way every caller learns (`rapport learn`, `rapport simulate`,
// the robot API): expert resolutions applied, feedback consumed in trace order, the support of
// a contradicted rule counted once; and, for a rule file, hand statements merged, the file
// written atomically and the learner's state recorded in the knowledge base around it.
#pragma once

#include "learn/learner.hpp"
#include "rules/diagnostic.hpp"
#include "rules/domain.hpp"
#include "rules/rule_base.hpp"
#include "rules/trace.hpp"

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace rapport::kb {
class KnowledgeBase;
}

namespace rapport::learn {

// Experts' resolutions by the id of the feedback reward they concern: a verdict is applied when
// that feedback reward is fed; nullopt (keep-rule) means it is not fed at all.
using Verdicts = std::map<std::int64_t, std::optional<Verdict>>;

// A contradiction with its support: the feedback rewards fed before it that the contradicted
// rule matches and agrees with.
struct FoundContradiction {
    Contradiction contradiction;
    std::int64_t support = 0;
};

// Feeds one learner. Without `record_contradictions` (a simulation, whose contradictions nobody
// reviews) it keeps no history of the feedback and drops the contradictions.
class Session {
public:
    Session(const Schema& schema, std::unique_ptr<Learner> learner, Verdicts verdicts = {},
            bool record_contradictions = true);

    // A feedback reward the learner's starting rule base already reflects (restored, not
    // learned from again), and one that is new; either is skipped when a keep-rule verdict
    // concerns it, or when its situation has an unknown value.
    void restore(const FeedbackReward& feedback);
    void consume(const FeedbackReward& feedback);
    // The feedback rewards of a valid trace of the session's activity, in order.
    void consume(const Trace& trace);

    // How many new feedback rewards were fed (restored ones and skipped ones not counted).
    std::size_t consumed() const { return consumed_; }
    const Learner& learner() const { return *learner_; }
    // The contradictions found since the last call.
    std::vector<FoundContradiction> take_contradictions() { return std::move(found_); }

private:
    // nullptr: fed without a verdict; false: not fed.
    std::pair<bool, const Verdict*> verdict_of(const FeedbackReward& feedback) const;

    const Schema& schema_;
    std::unique_ptr<Learner> learner_;
    Verdicts verdicts_;
    bool record_;
    std::vector<std::vector<FeedbackReward>> fed_; // per action, when recording
    std::vector<FoundContradiction> found_;
    std::size_t consumed_ = 0;
};

struct LearnRequest;
struct LearnResult;

// A rule file's learner kept in memory between calls of learn_rule_file in one process (the
// robot API, `rapport serve`), so that a call feeds only the new feedback rewards instead of
// restoring every one again. It is used only when nothing it was learned from changed since:
// the same rule file, knowledge base and domain, the file as it was written, the same learner,
// resolutions and feedback consumed; otherwise the call restores as usual and keeps the new
// learner. Incremental learning equals a rebuild (tests/learn), so the file written is the same
// either way.
class KeptLearner {
public:
    KeptLearner();
    ~KeptLearner();
    KeptLearner(const KeptLearner&) = delete;
    KeptLearner& operator=(const KeptLearner&) = delete;
    // Whether the last call left a learner to continue.
    bool holds() const { return state_ != nullptr; }
    // The rule file as the last call wrote it, its statements' origins the lines they are on:
    // what reading it back gives, without the parse (nullptr when nothing is held).
    const RuleBase* written() const;

private:
    friend LearnResult learn_rule_file(kb::KnowledgeBase&, const Domain&, const LearnRequest&,
                                       Diagnostics&);
    struct State;
    std::unique_ptr<State> state_;
};

// Learning one rule file from a knowledge base.
struct LearnRequest {
    std::string rules;                  // the learned rule file, created if missing
    std::optional<Algorithm> algorithm; // default: the file's `learned by`, else robust
    std::string activity;               // of a new file, when the domain has several
    bool rebuild = false;               // start from an empty rule base, replay everything
    // Learn each user's exceptions (learn/exceptions.hpp); default: as the file's `learned by`
    // line says (`with exceptions`), else not.
    std::optional<bool> exceptions;
    // What the user may want to see meanwhile: a wait for another learner, an edited file,
    // resolutions being applied.
    std::function<void(const std::string&)> notice;
    // Continued when it fits, and replaced by this call's learner; the caller keeps it for the
    // same knowledge base and domain.
    KeptLearner* kept = nullptr;
};

struct LearnReport {
    Algorithm algorithm = Algorithm::generalised;
    std::size_t consumed = 0;         // feedback rewards fed this time
    std::size_t restored = 0;         // fed again to restore the learner (none when kept)
    std::int64_t total = 0;           // the knowledge base's last feedback reward id
    bool from_scratch = false;        // every feedback reward was fed again
    bool written = false;             // the file was created or changed
    std::vector<std::string> changes; // one line per change to the learned statements
    std::size_t new_contradictions = 0;
};

// Why nothing was learned: `input`, a rule file or the domain is wrong (or a learner's limit
// is passed); `request`, what was asked contradicts the file (another activity, another
// learner without --rebuild). The reasons are in the diagnostics.
enum class Refusal { none, input, request };

struct LearnResult {
    Refusal refusal = Refusal::none;
    LearnReport report;
};

// Feeds the rule file's learner the feedback rewards of its activity it has not consumed yet
// (every one on a rebuild, or when experts' resolutions changed since), then replaces the file
// atomically: first the new state is recorded as pending in the knowledge base, then the file
// is replaced, then the state is made current (a crash between the steps is recovered at the
// next call from the file that is there). Writers of one folder go one at a time. Throws
// IoError and kb::DatabaseError when a file or the database fails.
LearnResult learn_rule_file(kb::KnowledgeBase& kb, const Domain& domain,
                            const LearnRequest& request, Diagnostics& diagnostics);

} // namespace rapport::learn

// Interaction traces (paper, Definition 3) and the feedback rewards extracted from them
// (paper, Section VI): the input of every learner, whatever its source.
#pragma once

#include "rules/domain.hpp"

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace rapport {

enum class ObselKind { env, robot, user };

// The name of a kind in a trace (`env`, `robot`, `user`), and the kind of a name; the one
// table of them (docs/formats.md#traces).
const char* obsel_kind_name(ObselKind kind);
std::optional<ObselKind> obsel_kind_named(std::string_view name);
// Every kind's name, for a message: "env, robot or user".
std::string obsel_kind_list();

struct Obsel {
    ObselKind kind = ObselKind::env;
    std::string at;                                         // ISO 8601 time, or empty
    std::string subject;                                    // or empty
    std::string action;                                     // robot
    std::string feedback;                                   // user
    std::vector<std::pair<std::string, std::string>> attrs; // env: context attribute = value
    // robot: the probability that the deciding policy chose this action (for off-policy
    // evaluation); absent when no decision was logged with it.
    std::optional<double> probability;
    // user: the index in the trace's obsels of the robot obsel this answers; absent: the last
    // robot action not yet answered.
    std::optional<std::size_t> answers;
    bool operator==(const Obsel&) const = default;
};

struct Trace {
    std::string id;
    std::string user;
    std::string activity;
    // The profile values known; an attribute left out is unknown (docs/formats.md#traces).
    std::vector<std::pair<std::string, std::string>> profile;
    // Attributes a trace line gave as `null`: unknown, as if left out. Kept only so that their
    // names are checked; kb::canonicalize empties it.
    std::vector<std::string> null_profile;
    std::vector<Obsel> obsels;
    bool operator==(const Trace&) const = default;
};

// One problem of a trace: the field it concerns (`obsels[3].action`) and what is wrong.
struct TraceError {
    std::string field;
    std::string message;
};

// Checks a trace against the domain: known activity, profile attributes and values (each at
// most once; one left out, or given as null, is unknown), context attributes and values, actions,
// feedbacks; a feedback must come after some robot action, `answers` must name an earlier robot
// obsel, and the context must be known at the robot action an answer counts for
// (docs/formats.md#feedback-rewards).
std::vector<TraceError> validate_trace(const Trace& trace, const Domain& domain);

// The value of a profile attribute a trace does not give, in a FeedbackReward's situation: no
// attribute has that many values (a condition's mask has 64 bits).
inline constexpr std::uint8_t unknown_value = 0xFF;
// Whether a situation has an unknown value.
bool has_unknown(const Situation& situation);

// A user's reaction to one robot action in one situation.
struct FeedbackReward {
    std::size_t activity = 0;
    // Profile values (unknown_value where the trace gave none), then the context at that moment
    // (Schema order).
    Situation situation;
    std::size_t action = 0;
    // Index into Domain::feedback, or FeedbackReward::silence: the action was left unanswered
    // for the answer window, and `value` is the domain's silence value.
    std::size_t feedback = 0;
    double value = 0; // V(feedback)
    std::string trace;
    std::int64_t id = 0; // its row in a knowledge base, 0 when it has none
    // The index in the trace's obsels of the user obsel it came from, as extract_feedback_rewards
    // found it: a knowledge base stores each reward with that obsel without deciding again
    // which obsels are feedback rewards. A silence reward has no user obsel: it has its robot
    // obsel's index.
    std::size_t obsel = 0;
    // The number of obsels between the robot obsel it counts for and its answer: 0 when the
    // answer directly follows its action (and for a silence reward). `situation` is the context
    // at that action (action_obsel()). Last with `obsel`, so that a brace list of the fields
    // above leaves them 0.
    std::size_t obsels_between = 0;
    // Its trace's user (the knowledge base's user id), empty when the trace names none: what
    // the exception layer (learn/exceptions.hpp) weighs against the group rules.
    std::string user;

    // The index in the trace's obsels of the robot obsel it counts for.
    std::size_t action_obsel() const { return is_silence() ? obsel : obsel - 1 - obsels_between; }
    static constexpr std::size_t silence = static_cast<std::size_t>(-1);
    bool is_silence() const { return feedback == silence; }
    bool operator==(const FeedbackReward&) const = default;
};

// How feedback rewards are taken from a trace, beyond the domain.
struct FeedbackOptions {
    // With a domain silence value: a robot action left unanswered this long (judged on obsel
    // times) gets a feedback reward with the silence value. Absent: no silence rewards.
    std::optional<double> answer_window_seconds;
};

// The feedback rewards of a valid trace (docs/formats.md#feedback-rewards): a user obsel counts
// for the robot obsel it `answers`, else for the last robot action before it if that one is not
// yet answered; the situation is the context at that robot action; an action gets at most one
// feedback reward. In obsel order of the obsel each came from (FeedbackReward::obsel).
std::vector<FeedbackReward> extract_feedback_rewards(const Trace& trace, const Domain& domain,
                                                     const FeedbackOptions& options = {});

// The user obsels of a valid trace that give no feedback reward under the same rule, each with
// why (`obsels[3]`: "an answer with no unanswered robot action before it; ..."), in obsel order.
// extract_feedback_rewards and this one decide together: every user obsel is in exactly one.
std::vector<TraceError> unrewarded_answers(const Trace& trace, const Domain& domain,
                                           const FeedbackOptions& options = {});

// The name a knowledge base stores for a reward's feedback: the feedback value's name, or
// `silence` for a silence reward (no feedback value can be named so).
std::string_view feedback_name(const FeedbackReward& reward, const Domain& domain);

} // namespace rapport

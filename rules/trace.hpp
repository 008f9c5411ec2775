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
    std::vector<std::pair<std::string, std::string>> profile;
    std::vector<Obsel> obsels;
    bool operator==(const Trace&) const = default;
};

// One problem of a trace: the field it concerns (`obsels[3].action`) and what is wrong.
struct TraceError {
    std::string field;
    std::string message;
};

// Checks a trace against the domain: known activity, profile attributes and values (all of
// them), context attributes and values, actions, feedbacks; a feedback must come after some
// robot action, and the context must be known when a feedback reward is taken.
std::vector<TraceError> validate_trace(const Trace& trace, const Domain& domain);

// A user's reaction to one robot action in one situation.
struct FeedbackReward {
    std::size_t activity = 0;
    Situation situation; // profile values, then the context at that moment (Schema order)
    std::size_t action = 0;
    std::size_t feedback = 0; // index into Domain::feedback
    double value = 0;         // V(feedback)
    std::string trace;
    std::int64_t id = 0; // its row in a knowledge base, 0 when it has none
    // The index in the trace's obsels of the user obsel it came from, as extract_feedback_rewards
    // found it: a knowledge base stores each reward with that obsel without deciding again
    // which obsels are feedback rewards. Last, so that a brace list of the fields above leaves
    // it 0.
    std::size_t obsel = 0;
    bool operator==(const FeedbackReward&) const = default;
};

// The feedback rewards of a valid trace: one for each user obsel that directly follows a
// robot obsel (so a second feedback after one action does not count).
std::vector<FeedbackReward> extract_feedback_rewards(const Trace& trace, const Domain& domain);

} // namespace rapport

// The world an expert declares once (paper, Definitions 1 and 2): profile attributes,
// feedback values, and activities with their context attributes and ordered phases.
#pragma once

#include "rules/comments.hpp"
#include "rules/limits.hpp"
#include "rules/statement.hpp"

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace rapport {

struct Attribute {
    std::string name;
    std::vector<std::string> values;
    Comments comments;

    std::optional<std::size_t> value_index(std::string_view value) const;
    bool operator==(const Attribute&) const = default;
};

struct FeedbackValue {
    std::string name;
    double value = 0;
    Comments comments;
    bool operator==(const FeedbackValue&) const = default;
};

struct Phase {
    std::string name;
    std::vector<std::size_t> actions; // indices into Activity::actions, in declaration order
    Comments comments;
    bool operator==(const Phase&) const = default;
};

struct Action {
    std::string name;
    std::size_t phase = 0;
    bool operator==(const Action&) const = default;
};

struct Activity {
    std::string name;
    std::vector<Attribute> context;
    bool has_context_block = false; // `context { }` written, even if empty
    std::vector<Phase> phases;
    std::vector<Action> actions; // every action of every phase, phase by phase
    // The declared dynamics (paper, Definition 2: the HMM's matrix A): `after` statements,
    // in canonical order; their conditions are over this activity's schema.
    std::vector<Statement> dynamics;
    BlockComments comments;
    BlockComments context_comments;

    std::optional<std::size_t> action_index(std::string_view name) const;
    std::optional<std::size_t> phase_index(std::string_view name) const;
    bool operator==(const Activity&) const = default;
};

struct Domain {
    std::vector<Attribute> profile;
    bool has_profile_block = false;
    std::vector<FeedbackValue> feedback;
    // `silence = V` in the feedback block: the feedback reward of an action left unanswered for
    // the answer window (docs/formats.md#feedback-rewards); not a feedback an answer can give.
    std::optional<double> silence;
    Comments silence_comments;
    std::vector<Activity> activities;
    BlockComments profile_comments;
    BlockComments feedback_comments;
    std::vector<std::string> end_comments; // after the last block

    std::optional<std::size_t> activity_index(std::string_view name) const;
    std::optional<std::size_t> feedback_index(std::string_view name) const;
    bool operator==(const Domain&) const = default;
};

// The attributes a rule of one activity can constrain: the profile attributes, then the
// activity's context attributes (C_p and C_ac of the paper), indexed in that order.
class Schema {
public:
    Schema(const Domain& domain, std::size_t activity);

    const Domain& domain() const { return *domain_; }
    const Activity& activity() const { return domain_->activities[activity_]; }
    std::size_t activity_index() const { return activity_; }
    std::size_t size() const { return attributes_.size(); }
    std::size_t profile_size() const { return domain_->profile.size(); }
    bool is_profile(std::size_t attribute) const { return attribute < profile_size(); }
    const Attribute& attribute(std::size_t i) const { return *attributes_[i]; }
    std::size_t cardinality(std::size_t i) const { return cardinalities_[i]; }
    std::optional<std::size_t> find(std::string_view name) const;
    // Number of situations (profile × context combinations), saturating at SIZE_MAX.
    std::size_t situation_count() const;

private:
    const Domain* domain_;
    std::size_t activity_;
    std::vector<const Attribute*> attributes_;
    std::vector<std::size_t> cardinalities_; // kept at hand: the compiler and sorts ask often
};

} // namespace rapport

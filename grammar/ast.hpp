// The syntax trees of domain files and rule files, as written. Every node knows its span
// (x3::position_tagged); lowering turns these trees into the rules/ model.
#pragma once

#include <boost/optional.hpp>
#include <boost/spirit/home/x3/support/ast/position_tagged.hpp>

#include <string>
#include <vector>

namespace rapport::grammar::ast {

namespace x3 = boost::spirit::x3;

struct Identifier : x3::position_tagged {
    Identifier(std::string n = {})
        : name(std::move(n)) {}
    std::string name;
};

struct Number : x3::position_tagged {
    Number(std::string t = {})
        : text(std::move(t)) {}
    std::string text;
};

// ---- conditions and dynamics, in both file kinds ----

enum class TestOp { equal, not_equal, in };

struct TestValues {
    TestOp op = TestOp::equal;
    std::vector<Identifier> values;
};

struct Test : x3::position_tagged {
    Identifier attribute;
    TestValues rhs;
};

using Condition = std::vector<Test>;

struct Outcome : x3::position_tagged { // a value and its probability (1 when omitted)
    Identifier value;
    boost::optional<Number> probability;
};

struct Effect : x3::position_tagged {
    Identifier attribute;
    std::vector<Outcome> outcomes;
};

struct After : x3::position_tagged { // `after ACTION [when CONDITION]: EFFECT, ...`
    Identifier action;
    boost::optional<Identifier> user; // `for user ID`: parsed only to be refused with a reason
    boost::optional<Condition> condition;
    std::vector<Effect> effects;
};

// ---- rule files ----

// ---- domain files ----

struct Attribute : x3::position_tagged {
    Identifier name;
    std::vector<Identifier> values;
};

struct AttributeBlock : x3::position_tagged { // `profile { ... }` or `context { ... }`
    AttributeBlock(std::vector<Attribute> a = {})
        : attributes(std::move(a)) {}
    std::vector<Attribute> attributes;
};

struct FeedbackEntry : x3::position_tagged {
    Identifier name;
    Number value;
};

struct FeedbackBlock : x3::position_tagged {
    FeedbackBlock(std::vector<FeedbackEntry> e = {})
        : entries(std::move(e)) {}
    std::vector<FeedbackEntry> entries;
};

struct Phase : x3::position_tagged {
    Identifier name;
    std::vector<Identifier> actions;
};

struct Activity : x3::position_tagged {
    Identifier name;
    boost::optional<AttributeBlock> context;
    std::vector<Phase> phases;
    std::vector<After> dynamics;
};

struct Header : x3::position_tagged { // `rules for ACTIVITY`
    Header(Identifier a = {})
        : activity(std::move(a)) {}
    Identifier activity;
};

// `learned by LEARNER [with exceptions]`, right after the header
struct LearnedBy : x3::position_tagged {
    Identifier learner;
    bool exceptions = false;
};

struct Important : x3::position_tagged {
    Identifier action;
    boost::optional<Identifier> user; // `for user ID`: parsed only to be refused with a reason
    std::vector<Identifier> attributes;
};

struct Reward : x3::position_tagged {
    Identifier action;
    boost::optional<Identifier> user; // `for user ID`: a rule about one user
    boost::optional<Condition> condition;
    Number value;
};

struct Guarded : x3::position_tagged { // `forbid` and `like`: an action and a condition
    Identifier action;
    boost::optional<Identifier> user; // `for user ID`: a rule about one user
    boost::optional<Condition> condition;
};

} // namespace rapport::grammar::ast

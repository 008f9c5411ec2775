#pragma once

#include "grammar/common_def.hpp"
#include "grammar/domain_grammar.hpp"

namespace rapport::grammar::domain_rules {

using common::identifier;
using common::kw;
using common::number;

struct attribute_class : annotate_position {};
struct attributes_class;
struct alternatives_class;
struct feedback_entry_class : annotate_position {};
struct feedback_entries_class;
struct context_class : annotate_position {};
struct phase_class : annotate_position {};
struct profile_class : annotate_position {};
struct feedback_class : annotate_position {};
struct activity_class : annotate_position {};

const x3::rule<attribute_class, ast::Attribute> attribute = "an attribute";
const x3::rule<attributes_class, std::vector<ast::Attribute>> attributes = "attributes";
const x3::rule<alternatives_class, std::vector<ast::Identifier>> alternatives = "an identifier";
const x3::rule<feedback_entry_class, ast::FeedbackEntry> feedback_entry = "a feedback value";
const x3::rule<feedback_entries_class, std::vector<ast::FeedbackEntry>> feedback_entries =
    "feedback values";
const x3::rule<context_class, ast::AttributeBlock> context_block = "a context block";
const x3::rule<phase_class, ast::Phase> phase = "a phase";
const profile_type profile = "a profile block";
const feedback_type feedback = "a feedback block";
const activity_type activity = "an activity";

const auto alternatives_def = identifier % '|';
const auto attribute_def = identifier > ':' > alternatives;
const auto attributes_def = *attribute;
const auto feedback_entry_def = identifier > '=' > number;
const auto feedback_entries_def = *feedback_entry;
const auto context_block_def = kw("context") > '{' > attributes > '}';
const auto phase_def = kw("phase") > identifier > ':' > alternatives;
const auto profile_def = kw("profile") > '{' > attributes > '}';
const auto feedback_def = kw("feedback") > '{' > feedback_entries > '}';
const auto activity_def =
    kw("activity") > identifier > '{' > -context_block > *phase > *common::after > '}';

BOOST_SPIRIT_DEFINE(attribute, attributes, alternatives, feedback_entry, feedback_entries,
                    context_block, phase, profile, feedback, activity)

} // namespace rapport::grammar::domain_rules

namespace rapport::grammar {
const domain_rules::profile_type& profile_block() {
    return domain_rules::profile;
}
const domain_rules::feedback_type& feedback_block() {
    return domain_rules::feedback;
}
const domain_rules::activity_type& activity_block() {
    return domain_rules::activity;
}
} // namespace rapport::grammar

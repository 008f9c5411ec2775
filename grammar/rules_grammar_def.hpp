#pragma once

#include "grammar/common_def.hpp"
#include "grammar/rules_grammar.hpp"

namespace rapport::grammar::rules_rules {

using common::identifier;
using common::kw;
using common::number;
using common::when;

struct header_class : annotate_position {};
struct learned_by_class : annotate_position {};
struct important_class : annotate_position {};
struct reward_class : annotate_position {};
struct forbid_class : annotate_position {};
struct like_class : annotate_position {};
struct after_class : annotate_position {};

const header_type header = "'rules for'";
const learned_by_type learned_by = "'learned by'";
const important_type important = "an important statement";
const reward_type reward = "a reward statement";
const forbid_type forbid = "a forbid statement";
const like_type like = "a like statement";
const after_type after = "an after statement";
const auto after_def = common::after;

// The keywords after a statement's first are named rules, so that a missing one is reported
// by name (`expected 'for'`), not as `expected valid syntax`.
struct for_keyword_class;
struct by_keyword_class;
const x3::rule<for_keyword_class> for_keyword = "'for'";
const x3::rule<by_keyword_class> by_keyword = "'by'";
const auto for_keyword_def = kw("for");
const auto by_keyword_def = kw("by");

const auto header_def = kw("rules") > for_keyword > identifier;
// `learned` and `by` are not reserved: only here, right after the header, are they keywords.
const auto learned_by_def =
    kw("learned") > by_keyword > identifier > x3::matches[kw("with") > kw("exceptions")];
const auto important_def =
    kw("important") > identifier > -common::for_user > ':' > common::value_list;
const auto reward_def = kw("reward") > identifier > -common::for_user > -when > "=>" > number;
const auto forbid_def = kw("forbid") > identifier > -common::for_user > -when;
const auto like_def = kw("like") > identifier > -common::for_user > -when;

BOOST_SPIRIT_DEFINE(for_keyword, by_keyword, header, learned_by, important, reward, forbid, like,
                    after)

} // namespace rapport::grammar::rules_rules

namespace rapport::grammar {
const rules_rules::header_type& header_statement() {
    return rules_rules::header;
}
const rules_rules::learned_by_type& learned_by_statement() {
    return rules_rules::learned_by;
}
const rules_rules::important_type& important_statement() {
    return rules_rules::important;
}
const rules_rules::reward_type& reward_statement() {
    return rules_rules::reward;
}
const rules_rules::forbid_type& forbid_statement() {
    return rules_rules::forbid;
}
const rules_rules::like_type& like_statement() {
    return rules_rules::like;
}
} // namespace rapport::grammar

namespace rapport::grammar {
const rules_rules::after_type& after_statement() {
    return rules_rules::after;
}
} // namespace rapport::grammar

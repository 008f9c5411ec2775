#pragma once

#include "grammar/common_def.hpp"
#include "grammar/rules_grammar.hpp"

namespace rapport::grammar::rules_rules {

using common::identifier;
using common::kw;
using common::number;

struct test_class : annotate_position {};
struct test_values_class;
struct condition_class;
struct single_value_class;
struct value_list_class;
struct header_class : annotate_position {};
struct important_class : annotate_position {};
struct reward_class : annotate_position {};
struct forbid_class : annotate_position {};
struct like_class : annotate_position {};

inline const x3::symbols<ast::TestOp> comparison{{"=", ast::TestOp::equal},
                                                 {"!=", ast::TestOp::not_equal}};

const x3::rule<test_class, ast::Test> test = "a test";
const x3::rule<test_values_class, ast::TestValues> test_values = "'=', '!=' or 'in'";
const x3::rule<condition_class, ast::Condition> condition = "a condition";
const x3::rule<single_value_class, std::vector<ast::Identifier>> single_value = "a value";
const x3::rule<value_list_class, std::vector<ast::Identifier>> value_list = "an identifier";
const header_type header = "'rules for'";
const important_type important = "an important statement";
const reward_type reward = "a reward statement";
const forbid_type forbid = "a forbid statement";
const like_type like = "a like statement";

const auto test_def = identifier > test_values;
const auto single_value_def = x3::repeat(1)[identifier];
const auto value_list_def = identifier % ',';
const auto test_values_def =
    (comparison > single_value) | (kw("in") >> x3::attr(ast::TestOp::in) > '{' > value_list > '}');
const auto condition_def = test % kw("and");
const auto when = kw("when") > condition;
const auto header_def = kw("rules") > kw("for") > identifier;
const auto important_def = kw("important") > identifier > ':' > value_list;
const auto reward_def = kw("reward") > identifier > -when > "=>" > number;
const auto forbid_def = kw("forbid") > identifier > -when;
const auto like_def = kw("like") > identifier > -when;

BOOST_SPIRIT_DEFINE(test, test_values, condition, single_value, value_list, header, important,
                    reward, forbid, like)

} // namespace rapport::grammar::rules_rules

namespace rapport::grammar {
const rules_rules::header_type& header_statement() {
    return rules_rules::header;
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

// Tokens shared by both grammars. Included by exactly one _def.hpp each: the rules defined
// here are internal to that translation unit (each grammar instantiates its own copy).
#pragma once

#include "grammar/ast.hpp"
#include "grammar/ast_adapted.hpp"
#include "grammar/config.hpp"

namespace rapport::grammar::common {

// Characters are matched by explicit ranges, never by locale classification, so that bytes
// >= 0x80 can reach the parser without undefined behaviour.
inline const auto ident_first = x3::char_("a-zA-Z_");
inline const auto ident_rest = x3::char_("a-zA-Z0-9_");

// Every keyword of both file kinds is reserved in both.
inline const x3::symbols<x3::unused_type> keyword_symbols{
    {"profile", "feedback", "activity", "context", "phase", "rules", "for", "important", "reward",
     "forbid", "like", "when", "and", "in"}};
inline const auto keyword = x3::lexeme[keyword_symbols >> !ident_rest];

inline auto kw(const char* word) {
    return x3::lexeme[x3::lit(word) >> !ident_rest];
}

struct name_class;
struct identifier_class : annotate_position {};
struct number_text_class;
struct number_class : annotate_position {};

const x3::rule<name_class, std::string> name = "an identifier";
const x3::rule<identifier_class, ast::Identifier> identifier = "an identifier";
const x3::rule<number_text_class, std::string> number_text = "a number";
const x3::rule<number_class, ast::Number> number = "a number";

const auto name_def = x3::raw[x3::lexeme[ident_first >> *ident_rest]] - keyword;
const auto identifier_def = name;
const auto digits = +x3::char_("0-9");
// A number is digits with an optional fraction; `1e400` or `1.5x` is no number at all.
const auto number_text_def =
    x3::raw[x3::lexeme[-x3::char_("+-") >> digits >> -('.' >> digits) >> !(ident_rest | '.')]];
const auto number_def = number_text;

BOOST_SPIRIT_DEFINE(name, identifier, number_text, number)

// Conditions: tests joined by `and` (docs/formats.md#conditions).
struct test_class : annotate_position {};
struct test_values_class;
struct condition_class;
struct single_value_class;
struct value_list_class;
inline const x3::symbols<ast::TestOp> comparison{{"=", ast::TestOp::equal},
                                                 {"!=", ast::TestOp::not_equal}};
const x3::rule<test_class, ast::Test> test = "a test";
const x3::rule<test_values_class, ast::TestValues> test_values = "'=', '!=' or 'in'";
const x3::rule<condition_class, ast::Condition> condition = "a condition";
const x3::rule<single_value_class, std::vector<ast::Identifier>> single_value = "a value";
const x3::rule<value_list_class, std::vector<ast::Identifier>> value_list = "an identifier";
const auto test_def = identifier > test_values;
const auto single_value_def = x3::repeat(1)[identifier];
const auto value_list_def = identifier % ',';
const auto test_values_def = (comparison > single_value) |
                             ((kw("in") >> x3::attr(ast::TestOp::in)) > '{' > value_list > '}');
const auto condition_def = test % kw("and");
const auto when = kw("when") > condition;
BOOST_SPIRIT_DEFINE(test, test_values, condition, single_value, value_list)

// `for user ID` after a statement's action (docs/formats.md#rules-about-one-user). A user id is
// a knowledge base's user id written as one token: letters, digits and `_ . @ -`, not a keyword
// (so that `for user when` is no rule about a user named `when`). `user` is not reserved.
inline const auto user_char = x3::char_("a-zA-Z0-9_.@-");
struct user_keyword_class;
struct user_id_text_class;
struct user_id_class : annotate_position {};
struct for_user_class;
const x3::rule<user_keyword_class> user_keyword = "'user'";
const x3::rule<user_id_text_class, std::string> user_id_text = "a user id";
const x3::rule<user_id_class, ast::Identifier> user_id = "a user id";
const x3::rule<for_user_class, ast::Identifier> for_user = "'for user'";
const auto user_keyword_def = kw("user");
const auto user_id_text_def =
    !x3::lexeme[keyword_symbols >> !user_char] >> x3::raw[x3::lexeme[+user_char]];
const auto user_id_def = user_id_text;
const auto for_user_def = kw("for") > user_keyword > user_id;
BOOST_SPIRIT_DEFINE(user_keyword, user_id_text, user_id, for_user)

// Dynamics: `after ACTION [when CONDITION]: ATTRIBUTE = VALUE [P] | VALUE P ..., ...`.
struct outcome_class : annotate_position {};
struct outcomes_class;
struct effect_class : annotate_position {};
struct effects_class;
struct after_class : annotate_position {};
const x3::rule<outcome_class, ast::Outcome> outcome = "a value";
const x3::rule<outcomes_class, std::vector<ast::Outcome>> outcomes = "a value";
const x3::rule<effect_class, ast::Effect> effect = "an effect (attribute = value)";
const x3::rule<effects_class, std::vector<ast::Effect>> effects = "an effect (attribute = value)";
const x3::rule<after_class, ast::After> after = "an after statement";
const auto outcome_def = identifier >> -number;
const auto outcomes_def = outcome % '|';
const auto effect_def = identifier > '=' > outcomes;
const auto effects_def = effect % ',';
const auto after_def = kw("after") > identifier > -for_user > -when > ':' > effects;
BOOST_SPIRIT_DEFINE(outcome, outcomes, effect, effects, after)

} // namespace rapport::grammar::common

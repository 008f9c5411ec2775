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

} // namespace rapport::grammar::common

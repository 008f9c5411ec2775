// The grammar of rule files (docs/formats.md#rule-files), one statement at a time.
#pragma once

#include "grammar/ast.hpp"
#include "grammar/config.hpp"

namespace rapport::grammar {

namespace rules_rules {
struct header_class;
struct learned_by_class;
struct important_class;
struct reward_class;
struct forbid_class;
struct like_class;
struct after_class;
using header_type = x3::rule<header_class, ast::Header>;
using learned_by_type = x3::rule<learned_by_class, ast::LearnedBy>;
using important_type = x3::rule<important_class, ast::Important>;
using reward_type = x3::rule<reward_class, ast::Reward>;
using forbid_type = x3::rule<forbid_class, ast::Guarded>;
using like_type = x3::rule<like_class, ast::Guarded>;
using after_type = x3::rule<after_class, ast::After>;
BOOST_SPIRIT_DECLARE(header_type, learned_by_type, important_type, reward_type, forbid_type,
                     like_type, after_type)
} // namespace rules_rules

const rules_rules::header_type& header_statement();
const rules_rules::learned_by_type& learned_by_statement();
const rules_rules::important_type& important_statement();
const rules_rules::reward_type& reward_statement();
const rules_rules::forbid_type& forbid_statement();
const rules_rules::like_type& like_statement();
const rules_rules::after_type& after_statement();

} // namespace rapport::grammar

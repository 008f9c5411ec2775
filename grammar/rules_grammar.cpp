#include "grammar/rules_grammar_def.hpp"

namespace rapport::grammar::rules_rules {
BOOST_SPIRIT_INSTANTIATE(header_type, iterator_type, context_type)
BOOST_SPIRIT_INSTANTIATE(learned_by_type, iterator_type, context_type)
BOOST_SPIRIT_INSTANTIATE(important_type, iterator_type, context_type)
BOOST_SPIRIT_INSTANTIATE(reward_type, iterator_type, context_type)
BOOST_SPIRIT_INSTANTIATE(forbid_type, iterator_type, context_type)
BOOST_SPIRIT_INSTANTIATE(like_type, iterator_type, context_type)
BOOST_SPIRIT_INSTANTIATE(after_type, iterator_type, context_type)
} // namespace rapport::grammar::rules_rules

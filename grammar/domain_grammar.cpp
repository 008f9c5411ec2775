#include "grammar/domain_grammar_def.hpp"

namespace rapport::grammar::domain_rules {
BOOST_SPIRIT_INSTANTIATE(profile_type, iterator_type, context_type)
BOOST_SPIRIT_INSTANTIATE(feedback_type, iterator_type, context_type)
BOOST_SPIRIT_INSTANTIATE(activity_type, iterator_type, context_type)
} // namespace rapport::grammar::domain_rules

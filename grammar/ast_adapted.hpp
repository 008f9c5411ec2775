#pragma once

#include "grammar/ast.hpp"

#include <boost/fusion/include/adapt_struct.hpp>

BOOST_FUSION_ADAPT_STRUCT(rapport::grammar::ast::Attribute, name, values)
BOOST_FUSION_ADAPT_STRUCT(rapport::grammar::ast::FeedbackEntry, name, value)
BOOST_FUSION_ADAPT_STRUCT(rapport::grammar::ast::Phase, name, actions)
BOOST_FUSION_ADAPT_STRUCT(rapport::grammar::ast::Activity, name, context, phases, dynamics)
BOOST_FUSION_ADAPT_STRUCT(rapport::grammar::ast::TestValues, op, values)
BOOST_FUSION_ADAPT_STRUCT(rapport::grammar::ast::Test, attribute, rhs)
BOOST_FUSION_ADAPT_STRUCT(rapport::grammar::ast::LearnedBy, learner, exceptions)
BOOST_FUSION_ADAPT_STRUCT(rapport::grammar::ast::Important, action, user, attributes)
BOOST_FUSION_ADAPT_STRUCT(rapport::grammar::ast::Reward, action, user, condition, value)
BOOST_FUSION_ADAPT_STRUCT(rapport::grammar::ast::Guarded, action, user, condition)
BOOST_FUSION_ADAPT_STRUCT(rapport::grammar::ast::Outcome, value, probability)
BOOST_FUSION_ADAPT_STRUCT(rapport::grammar::ast::Effect, attribute, outcomes)
BOOST_FUSION_ADAPT_STRUCT(rapport::grammar::ast::After, action, user, condition, effects)

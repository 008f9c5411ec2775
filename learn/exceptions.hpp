// The exception layer (README, "Learning exceptions"): on top of a group learner, each user's
// own answers are weighed against what the group rules predict for them, and a `reward A for
// user U when CELL => V` rule is written where they say the opposite with confidence. One user's
// exceptions do not change the group rules: while they are that user's alone, the answers that
// disagree with a well-supported group rule are held back from the group learner.
#pragma once

#include "learn/learner.hpp"

#include <cstddef>
#include <memory>

namespace rapport::learn {

// A user's chance of a yes in a cell (the condition of the group reward rule that decides for
// the situation) has the prior Beta(w p, w (1 - p)): p = (1 + v) / 2 the group rule's value v
// read as a chance (for the robust learner it is its posterior mean), kept within
// [exception_clamp, 1 - exception_clamp] so that no group rule is certain; w =
// exception_prior_weight, the group's prediction counts as that many of the user's own answers.
// With the user's yes and no answers in the cell counted in, the cell is an exception when the
// posterior puts at least exception_confidence on the other side of 1/2 from p. And a whole
// phase is the user's exception when their answers in it, weighed under the group's chances
// against a taste of their own (each action of the phase liked or not whatever the situation,
// equally likely, a yes at the chance 1 - exception_clamp or exception_clamp; its prior odds
// 1 - exception_confidence to exception_confidence), give the own taste a posterior of at
// least exception_confidence.
// Both count only the cells whose group rule other users' answers support (as an answer is held
// back): a rule the user's own answers made says their taste, not the group's. In a cell whose
// rule is not supported (a profile of few users), the user's answers are weighed from an even
// chance, Beta(1, 1): where that posterior puts exception_confidence on the other side of 1/2
// from the rule, a rule about them in that cell, 2q - 1 with q that posterior's mean, decides
// for them; such a cell says nothing of the group's taste, and does not make the phase theirs
// (unless it already is, where it is one of its exception cells). In a phase with
// an exception, the user's taste is their own (as users.rules has it: a user's own likes of a
// phase replace the group's): every action of the phase gets a rule about them, 2q - 1 with q
// their own answers' chance of a yes from Beta(1, 1) over all their answers to it (0 for one
// they never answered), and in an exception cell a more specific one over the cell's answers.
constexpr double exception_prior_weight = 1;
constexpr double exception_clamp = 0.05;
constexpr double exception_confidence = 0.95;
// A group rule is well supported when at least this many users besides the one answering gave
// it an agreeing answer that the group learner learned from.
constexpr std::size_t exception_supporting_users = 2;

// Wraps a group learner (made from an empty rule base: the layer's state is the feedback, and
// restoring replays it through the group learner's consume, so that the answers held back are
// the same as when they were first consumed). Feedback rewards without a user go straight to
// the group learner.
std::unique_ptr<Learner> with_exceptions(const Schema& schema, std::unique_ptr<Learner> group);

// The smallest number of a user's answers in one cell, all of them opposite to a group rule of
// value `group_value`, that makes the cell an exception (for the README's table and tests).
std::size_t answers_to_exception(double group_value);

} // namespace rapport::learn

// Off-policy evaluation of a rule base from logged traces (`rapport evaluate`,
// docs/formats.md#evaluation): how often users would have said yes had the robot followed it.
//
// The estimand. Within a phase the robot's decisions are sequential (after a no it proposes
// again, refused actions excluded), so only each phase's FIRST proposal is a clean contextual
// bandit: its state is (profile, context at the action, phase) with nothing refused yet. The
// target policy is the rule base's greedy choice in that state, ties split uniformly
// (pi(a|s) = 1/|ties| for each action of greedy_ties). The reward of a sample is yes (a feedback
// value >= 0) for the yes rate, and the value itself for the mean feedback. A first proposal
// left unanswered gives no sample. The logged contexts are taken as given: with dynamics the
// context at a later phase depends on the earlier actions, and a target that would have chosen
// otherwise could have met another context there; the estimate does not model that.
//
// The estimators, each the mean over samples:
//   direct (DM)   sum_a pi(a|s) r^(s, a), over every sample;
//   IPS           w r, w = pi(a_logged|s) / mu_logged, over the samples with a logged probability;
//   doubly robust DM(s) + w (r - r^(s, a_logged)), over the same samples as IPS, with r^
//                 cross-fitted: a sample's model is fitted on the other folds' traces, since a
//                 model fitted on the sample itself predicts its answer and so cancels the
//                 correction that makes DR unbiased (measured: docs/experiment.md).
// Intervals, 95%. Direct and IPS: a bootstrap percentile interval over traces (the traces are
// the independent units; a trace's phases share its user), the models fitted once and kept
// fixed, so the direct method's shows the sampling of states, not the model's error. DR: a
// delete-a-block jackknife (10 contiguous blocks of traces, t quantile), its cross-fitted models
// refitted without each block. A bootstrap with the models kept fixed was too narrow for DR: each
// fold's model is fitted on the other folds' samples, so the samples' terms are not independent,
// and the estimates' spread over seeds was 1.4 times what the interval allowed, with no bias
// (docs/experiment.md; refitting the models in each of 1000 resamples would take minutes). The
// jackknife holds that variance and errs wide (for independent units its variance is at least
// the true one in expectation, the Efron-Stein inequality; measured about twice the spread).
#pragma once

#include "engine/compiler.hpp"
#include "rules/rule_base.hpp"
#include "rules/trace.hpp"

#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <vector>

namespace rapport::engine {

// One logged first proposal of a phase that was answered.
struct FirstProposal {
    std::size_t trace = 0; // index into the traces given: the bootstrap's unit
    Situation situation;   // profile values, then the context at the action
    std::size_t phase = 0;
    std::size_t action = 0;
    // mu: the logging policy's chance of this action; absent (or 0, which no weight can
    // correct) when the trace did not log one: the direct method only uses the sample.
    std::optional<double> probability;
    bool yes = false; // value >= 0, the learners' direction of a feedback
    double value = 0;
};

struct EvaluationLog {
    std::vector<FirstProposal> proposals;
    std::vector<FeedbackReward> rewards;    // every answer of the activity's traces, for the model
    std::vector<std::size_t> reward_traces; // per reward, the index of its trace
    std::size_t traces = 0;                 // of the activity
    std::size_t other_activities = 0;       // traces of other activities, left out
    // Traces of the activity whose profile is not fully known, left out: a first proposal's
    // situation must be whole to say what the evaluated rules would have done.
    std::size_t unknown_profiles = 0;
    std::size_t unanswered = 0;                 // first proposals without an answer: no sample
    std::size_t without_probability = 0;        // samples that only the direct method uses
    std::size_t traces_without_probability = 0; // traces with at least one such sample
};

// The first proposals of the schema's activity in valid traces (kb traces are validated when
// added). A robot obsel opens phase p when its action is one of p's and no phase at or after p
// has been opened; the phases run in their declared order. Answers as extract_feedback_rewards
// reads them, without silence rewards (silence is not an answer here).
EvaluationLog read_first_proposals(const std::vector<Trace>& traces, const Schema& schema);

// r^(s, a): the chance of a yes and the expected feedback value of an action in a situation.
// The chance is the robust learner's posterior mean fed every logged answer
// (learn::robust_posteriors): it generalises over the attributes that matter, where a
// per-situation Beta mean would fall back on the action's overall rate in the many situations
// with few answers (and that rate is biased towards yes, since the logging robot proposes what it
// expects to be liked). The value is p v_yes(a) + (1 - p) v_no(a), with v_yes(a) and v_no(a) the
// mean values of the action's yes and no answers (of all actions' when it has none; the domain's
// highest and lowest value when there are none at all): 2p - 1 for a domain of yes = +1 and
// no = -1. Throws learn::LearnerLimitError for a domain too large for the robust learner.
class RewardModel {
public:
    RewardModel(const Schema& schema, const std::vector<FeedbackReward>& rewards);
    ~RewardModel();
    RewardModel(const RewardModel&) = delete;
    RewardModel& operator=(const RewardModel&) = delete;
    // Per action of the activity.
    const std::vector<double>& chances(const Situation& situation) const;
    double value(std::size_t action, double chance) const;

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

struct EvaluationOptions {
    std::size_t bootstrap = 1000; // resamples of the traces, for direct's and IPS's intervals
    std::uint64_t seed = 1;
    Combine combine = Combine::most_specific;
    double discount = 0.95;
    // DR's cross-fitting: the trace of index t is in fold t % folds; 1: no cross-fitting (DR
    // then uses the direct method's model, fitted on everything).
    std::size_t folds = 5;
    // DR's interval: a delete-a-block jackknife over this many contiguous blocks of traces.
    std::size_t jackknife = 10;
};

// One estimator's figures: point estimates and their 95% percentile intervals; samples = 0
// (no estimate; the figures are NaN) when it had none.
struct Estimate {
    std::size_t samples = 0;
    double yes_rate = 0, low = 0, high = 0;
    double mean_feedback = 0, mean_low = 0, mean_high = 0;
};

struct Estimates {
    Estimate direct, ips, dr;
};

struct Evaluation {
    Estimates target;
    // With a baseline: its estimates, and target minus baseline, its interval from the same
    // resamples (paired).
    std::optional<Estimates> baseline, difference;
};

// The target's greedy choice in a first proposal's state: pi(a|s) per action of the activity
// (1/|ties| for the tied best valid actions, 0 elsewhere; all 0 when no action is valid, the
// target then proposes nothing and nobody says yes).
std::vector<double> target_policy(const Schema& schema, const RuleBase& rules,
                                  const Situation& situation, std::size_t phase, Combine combine,
                                  double discount);

// Fits the models on log.rewards and estimates. Throws std::invalid_argument when the log has
// no sample, options.bootstrap or options.folds is 0 or options.jackknife under 2,
// learn::LearnerLimitError when the domain is too large for the robust learner.
Evaluation evaluate(const Schema& schema, const EvaluationLog& log, const RuleBase& target,
                    const RuleBase* baseline, const EvaluationOptions& options);

} // namespace rapport::engine

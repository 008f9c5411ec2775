#include "engine/evaluate.hpp"

#include "engine/explore.hpp"
#include "engine/planner.hpp"
#include "learn/robust.hpp"

#include <boost/math/distributions/students_t.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <stdexcept>
#include <tuple>

namespace rapport::engine {

EvaluationLog read_first_proposals(const std::vector<Trace>& traces, const Schema& schema) {
    const Activity& activity = schema.activity();
    EvaluationLog log;
    for (std::size_t t = 0; t < traces.size(); ++t) {
        const Trace& trace = traces[t];
        if (trace.activity != activity.name) {
            ++log.other_activities;
            continue;
        }
        const auto rewards = extract_feedback_rewards(trace, schema.domain());
        if (std::any_of(rewards.begin(), rewards.end(),
                        [](const FeedbackReward& r) { return has_unknown(r.situation); })) {
            ++log.unknown_profiles;
            continue;
        }
        ++log.traces;
        std::map<std::size_t, const FeedbackReward*> answer_of; // by robot obsel
        for (const auto& r : rewards)
            answer_of[r.action_obsel()] = &r;
        log.rewards.insert(log.rewards.end(), rewards.begin(), rewards.end());
        log.reward_traces.insert(log.reward_traces.end(), rewards.size(), t);
        std::optional<std::size_t> opened; // the last phase a proposal opened
        bool missing = false;
        for (std::size_t i = 0; i < trace.obsels.size(); ++i) {
            const Obsel& o = trace.obsels[i];
            if (o.kind != ObselKind::robot) continue;
            const auto action = activity.action_index(o.action);
            if (!action) continue; // not in a valid trace
            std::optional<std::size_t> phase;
            for (std::size_t p = opened ? *opened + 1 : 0; p < activity.phases.size() && !phase;
                 ++p) {
                const auto& in = activity.phases[p].actions;
                if (std::find(in.begin(), in.end(), *action) != in.end()) phase = p;
            }
            if (!phase) continue; // another proposal of a phase already opened
            opened = phase;
            const auto answer = answer_of.find(i);
            if (answer == answer_of.end()) {
                ++log.unanswered;
                continue;
            }
            const FeedbackReward& r = *answer->second;
            FirstProposal fp;
            fp.trace = t;
            fp.situation = r.situation;
            fp.phase = *phase;
            fp.action = *action;
            if (o.probability && *o.probability > 0) fp.probability = o.probability;
            fp.yes = r.value >= 0;
            fp.value = r.value;
            if (!fp.probability) {
                ++log.without_probability;
                missing = true;
            }
            log.proposals.push_back(std::move(fp));
        }
        log.traces_without_probability += missing;
    }
    return log;
}

struct RewardModel::Impl {
    const Schema& schema;
    std::unique_ptr<learn::Learner> robust;
    std::vector<double> yes_value, no_value; // per action
    mutable std::map<Situation, std::vector<double>> chances;
};

RewardModel::RewardModel(const Schema& schema, const std::vector<FeedbackReward>& rewards)
    : impl_(std::make_unique<Impl>(
          Impl{schema, learn::make_robust_learner(schema, RuleBase{}), {}, {}, {}})) {
    const std::size_t actions = schema.activity().actions.size();
    // Sums and counts per action, then over all actions (the fallback).
    std::vector<double> yes_sum(actions + 1), no_sum(actions + 1);
    std::vector<std::size_t> yes_n(actions + 1), no_n(actions + 1);
    for (const auto& r : rewards) {
        impl_->robust->consume(r);
        for (const std::size_t k : {r.action, actions}) {
            if (r.value >= 0) {
                yes_sum[k] += r.value;
                ++yes_n[k];
            } else {
                no_sum[k] += r.value;
                ++no_n[k];
            }
        }
    }
    double highest = -std::numeric_limits<double>::infinity(), lowest = -highest;
    for (const auto& f : schema.domain().feedback) {
        highest = std::max(highest, f.value);
        lowest = std::min(lowest, f.value);
    }
    const auto mean = [&](const std::vector<double>& sum, const std::vector<std::size_t>& n,
                          std::size_t a, double otherwise) {
        return n[a] ? sum[a] / n[a] : n[actions] ? sum[actions] / n[actions] : otherwise;
    };
    for (std::size_t a = 0; a < actions; ++a) {
        impl_->yes_value.push_back(mean(yes_sum, yes_n, a, highest));
        impl_->no_value.push_back(mean(no_sum, no_n, a, lowest));
    }
}

RewardModel::~RewardModel() = default;

const std::vector<double>& RewardModel::chances(const Situation& situation) const {
    auto [it, added] = impl_->chances.try_emplace(situation);
    if (!added) return it->second;
    const auto posteriors = learn::robust_posteriors(*impl_->robust, situation);
    for (const auto& posterior : *posteriors) {
        double weight = 0, mean = 0;
        for (const auto& c : posterior) {
            weight += c.weight;
            mean += c.weight * c.alpha / (c.alpha + c.beta);
        }
        it->second.push_back(weight > 0 ? mean / weight : 0.5);
    }
    return it->second;
}

double RewardModel::value(std::size_t action, double chance) const {
    return chance * impl_->yes_value[action] + (1 - chance) * impl_->no_value[action];
}

std::vector<double> target_policy(const Schema& schema, const RuleBase& rules,
                                  const Situation& situation, std::size_t phase, Combine combine,
                                  double discount) {
    const auto plan = plan_phase(schema, rules, situation, phase, combine, discount);
    const auto open = open_actions(plan, {});
    std::vector<double> pi(schema.activity().actions.size(), 0.0);
    const auto ties = greedy_ties(open);
    for (const std::size_t k : ties)
        pi[open[k].action] = 1.0 / static_cast<double>(ties.size());
    return pi;
}

namespace {

// A sample's terms for one rule base, summed per trace: the direct method's over every sample,
// IPS's and DR's over the samples with a logged probability.
enum Term { dm_yes, dm_value, ips_yes, ips_value, dr_yes, dr_value, terms };

struct Unit {
    double all = 0, logged = 0; // sample counts
    std::vector<double> sums;   // terms per rule base
};

double percentile(std::vector<double>& values, double q) {
    std::sort(values.begin(), values.end());
    const double h = q * static_cast<double>(values.size() - 1);
    const auto below = static_cast<std::size_t>(std::floor(h));
    if (below + 1 >= values.size()) return values.back();
    return values[below] + (h - static_cast<double>(below)) * (values[below + 1] - values[below]);
}

// The estimate of one estimator from the totals: term pair (yes, value) over `count` samples.
struct Point {
    bool any = false;
    double yes = 0, value = 0;
};

} // namespace

Evaluation evaluate(const Schema& schema, const EvaluationLog& log, const RuleBase& target,
                    const RuleBase* baseline, const EvaluationOptions& options) {
    if (log.proposals.empty())
        throw std::invalid_argument("no answered first proposal to evaluate on");
    if (options.bootstrap == 0) throw std::invalid_argument("the bootstrap needs a resample");
    if (options.folds == 0) throw std::invalid_argument("cross-fitting needs a fold");
    if (options.jackknife < 2) throw std::invalid_argument("the jackknife needs two blocks");
    const RewardModel model(schema, log.rewards);
    std::vector<const RuleBase*> bases{&target};
    if (baseline) bases.push_back(baseline);
    const std::size_t width = terms * bases.size();

    // The jackknife's blocks: contiguous runs of traces in the log's order, so that a block
    // also holds the dependence between neighbouring traces of a robot that learns as it logs.
    std::size_t span = 0;
    for (const auto& fp : log.proposals)
        span = std::max(span, fp.trace + 1);
    for (const std::size_t t : log.reward_traces)
        span = std::max(span, t + 1);
    const auto block_of = [&](std::size_t trace) { return trace * options.jackknife / span; };

    // DR's models, without the traces of block `left_out` (of none: options.jackknife).
    const auto fit_folds = [&](std::size_t left_out) {
        std::vector<std::unique_ptr<RewardModel>> folds;
        if (options.folds > 1)
            for (std::size_t k = 0; k < options.folds; ++k) {
                std::vector<FeedbackReward> others;
                for (std::size_t i = 0; i < log.rewards.size(); ++i)
                    if (log.reward_traces[i] % options.folds != k &&
                        block_of(log.reward_traces[i]) != left_out)
                        others.push_back(log.rewards[i]);
                folds.push_back(std::make_unique<RewardModel>(schema, others));
            }
        return folds;
    };

    // The units, the traces with a sample in order, but those of block `left_out`.
    std::vector<std::map<std::pair<Situation, std::size_t>, std::vector<double>>> policies(
        bases.size());
    const auto units_of = [&](const std::vector<std::unique_ptr<RewardModel>>& folds,
                              std::size_t left_out) {
        std::vector<Unit> units;
        std::size_t last_trace = 0;
        for (const auto& fp : log.proposals) {
            if (block_of(fp.trace) == left_out) continue;
            if (units.empty() || fp.trace != last_trace) {
                units.push_back({0, 0, std::vector<double>(width, 0.0)});
                last_trace = fp.trace;
            }
            Unit& u = units.back();
            u.all += 1;
            u.logged += fp.probability ? 1 : 0;
            const auto& chances = model.chances(fp.situation);
            const RewardModel& crossed = folds.empty() ? model : *folds[fp.trace % folds.size()];
            const auto& crossed_chances = crossed.chances(fp.situation);
            const double r_yes = fp.yes ? 1 : 0;
            const double fitted_yes = crossed_chances[fp.action];
            const double fitted_value = crossed.value(fp.action, fitted_yes);
            for (std::size_t b = 0; b < bases.size(); ++b) {
                auto [it, added] = policies[b].try_emplace({fp.situation, fp.phase});
                if (added)
                    it->second = target_policy(schema, *bases[b], fp.situation, fp.phase,
                                               options.combine, options.discount);
                const auto& pi = it->second;
                double dm_y = 0, dm_v = 0, cross_y = 0, cross_v = 0;
                for (std::size_t a = 0; a < pi.size(); ++a)
                    if (pi[a] > 0) {
                        dm_y += pi[a] * chances[a];
                        dm_v += pi[a] * model.value(a, chances[a]);
                        cross_y += pi[a] * crossed_chances[a];
                        cross_v += pi[a] * crossed.value(a, crossed_chances[a]);
                    }
                double* s = &u.sums[b * terms];
                s[dm_yes] += dm_y;
                s[dm_value] += dm_v;
                if (!fp.probability) continue;
                const double w = pi[fp.action] / *fp.probability;
                s[ips_yes] += w * r_yes;
                s[ips_value] += w * fp.value;
                s[dr_yes] += cross_y + w * (r_yes - fitted_yes);
                s[dr_value] += cross_v + w * (fp.value - fitted_value);
            }
        }
        return units;
    };
    const auto units = units_of(fit_folds(options.jackknife), options.jackknife);

    // The estimates of a set of totals: per rule base and estimator, and the differences.
    const auto points = [&](double all, double logged, const std::vector<double>& sums) {
        std::vector<Point> out; // per (base, estimator), then (difference, estimator)
        for (std::size_t b = 0; b < bases.size(); ++b) {
            const double* s = &sums[b * terms];
            out.push_back({all > 0, s[dm_yes] / all, s[dm_value] / all});
            out.push_back({logged > 0, s[ips_yes] / logged, s[ips_value] / logged});
            out.push_back({logged > 0, s[dr_yes] / logged, s[dr_value] / logged});
        }
        if (baseline)
            for (std::size_t e = 0; e < 3; ++e)
                out.push_back(
                    {out[e].any, out[e].yes - out[3 + e].yes, out[e].value - out[3 + e].value});
        return out;
    };
    const auto totals = [&](const std::vector<Unit>& of) {
        double all = 0, logged = 0;
        std::vector<double> sums(width, 0.0);
        for (const auto& u : of) {
            all += u.all;
            logged += u.logged;
            for (std::size_t k = 0; k < width; ++k)
                sums[k] += u.sums[k];
        }
        return std::make_tuple(all, logged, sums);
    };
    auto [all, logged, sums] = totals(units);
    const auto point = points(all, logged, sums);

    // DR's delete-a-block jackknife, its models refitted without each block that has a sample.
    const std::size_t estimators = 3;
    std::vector<bool> sampled(options.jackknife, false);
    for (const auto& fp : log.proposals)
        sampled[block_of(fp.trace)] = true;
    std::vector<std::vector<Point>> left_out;
    for (std::size_t g = 0; g < options.jackknife; ++g) {
        if (!sampled[g]) continue;
        const auto kept = units_of(fit_folds(g), g);
        const auto [a, l, s] = totals(kept);
        left_out.push_back(points(a, l, s));
    }

    std::mt19937_64 random(options.seed);
    std::uniform_int_distribution<std::size_t> pick(0, units.size() - 1);
    std::vector<std::vector<double>> yes(point.size()), value(point.size());
    for (std::size_t r = 0; r < options.bootstrap; ++r) {
        double ra = 0, rl = 0;
        std::fill(sums.begin(), sums.end(), 0.0);
        for (std::size_t k = 0; k < units.size(); ++k) {
            const Unit& u = units[pick(random)];
            ra += u.all;
            rl += u.logged;
            for (std::size_t j = 0; j < width; ++j)
                sums[j] += u.sums[j];
        }
        const auto resampled = points(ra, rl, sums);
        for (std::size_t i = 0; i < resampled.size(); ++i)
            if (resampled[i].any && i % estimators != 2) { // dr's interval is the jackknife's
                yes[i].push_back(resampled[i].yes);
                value[i].push_back(resampled[i].value);
            }
    }

    // The half-widths of the jackknife's 95% interval of point i (yes rate, mean feedback):
    // Student's t quantile with blocks - 1 degrees of freedom times the standard error, over the
    // blocks whose removal left an estimate.
    const auto jackknife_half_width = [&](const std::vector<std::vector<Point>>& of,
                                          std::size_t i) {
        std::vector<std::pair<double, double>> kept;
        for (const auto& p : of)
            if (p[i].any) kept.emplace_back(p[i].yes, p[i].value);
        if (kept.size() < 2) return std::make_pair(0.0, 0.0);
        const auto n = static_cast<double>(kept.size());
        double mean_y = 0, mean_v = 0;
        for (const auto& [y, v] : kept) {
            mean_y += y / n;
            mean_v += v / n;
        }
        double ss_y = 0, ss_v = 0;
        for (const auto& [y, v] : kept) {
            ss_y += (y - mean_y) * (y - mean_y);
            ss_v += (v - mean_v) * (v - mean_v);
        }
        const double t = boost::math::quantile(boost::math::students_t(n - 1), 0.975);
        return std::make_pair(t * std::sqrt((n - 1) / n * ss_y), t * std::sqrt((n - 1) / n * ss_v));
    };
    const auto estimate = [&](std::size_t i, double samples) {
        Estimate e;
        e.samples = static_cast<std::size_t>(samples);
        if (!point[i].any || (yes[i].empty() && i % estimators != 2)) {
            const double nan = std::numeric_limits<double>::quiet_NaN();
            e.samples = 0;
            e.yes_rate = e.low = e.high = e.mean_feedback = e.mean_low = e.mean_high = nan;
            return e;
        }
        e.yes_rate = point[i].yes;
        e.mean_feedback = point[i].value;
        if (i % estimators == 2) { // dr
            const auto half = jackknife_half_width(left_out, i);
            e.low = e.yes_rate - half.first;
            e.high = e.yes_rate + half.first;
            e.mean_low = e.mean_feedback - half.second;
            e.mean_high = e.mean_feedback + half.second;
            return e;
        }
        e.low = percentile(yes[i], 0.025);
        e.high = percentile(yes[i], 0.975);
        e.mean_low = percentile(value[i], 0.025);
        e.mean_high = percentile(value[i], 0.975);
        return e;
    };
    const auto estimates = [&](std::size_t first) {
        return Estimates{estimate(first, all), estimate(first + 1, logged),
                         estimate(first + 2, logged)};
    };
    Evaluation result;
    result.target = estimates(0);
    if (baseline) {
        result.baseline = estimates(3);
        result.difference = estimates(6);
    }
    return result;
}

} // namespace rapport::engine

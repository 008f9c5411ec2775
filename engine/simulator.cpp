#include "engine/simulator.hpp"

#include "engine/dynamics.hpp"
#include "engine/mdp.hpp"
#include "engine/solver.hpp"
#include "kb/knowledge_base.hpp"
#include "learn/exceptions.hpp"
#include "learn/session.hpp"
#include "rules/learn_dynamics.hpp"

#include <algorithm>
#include <charconv>
#include <ctime>
#include <memory>
#include <set>
#include <stdexcept>

namespace rapport::engine {

std::string population_user(std::size_t k) {
    return "u" + std::to_string(k + 1);
}

bool in_population(std::string_view user, std::size_t n) {
    if (user.size() < 2 || user[0] != 'u' || user[1] == '0') return false;
    std::size_t k = 0;
    const auto end = user.data() + user.size();
    const auto [ptr, ec] = std::from_chars(user.data() + 1, end, k);
    return ec == std::errc() && ptr == end && k >= 1 && k <= n;
}

SimulatedUsers::SimulatedUsers(const Schema& schema, const RuleBase& likes)
    : schema_(schema)
    , likes_(schema.activity().actions.size()) {
    const Activity& activity = schema.activity();
    for (const auto& s : likes.statements) {
        if (s.kind != StatementKind::like) continue;
        if (s.user.empty()) {
            likes_[s.action].push_back(s.condition);
            continue;
        }
        auto [it, fresh] = own_.try_emplace(s.user);
        if (fresh) {
            it->second.phases.assign(activity.phases.size(), false);
            it->second.likes.resize(activity.actions.size());
        }
        it->second.phases[activity.actions[s.action].phase] = true;
        it->second.likes[s.action].push_back(s.condition);
    }
}

bool SimulatedUsers::likes(std::size_t action, const Situation& situation,
                           std::string_view user) const {
    const std::vector<Condition>* rules = &likes_[action];
    if (const auto it = own_.find(user);
        it != own_.end() && it->second.phases[schema_.activity().actions[action].phase])
        rules = &it->second.likes[action];
    return std::any_of(rules->begin(), rules->end(),
                       [&](const Condition& c) { return c.matches(situation); });
}

namespace {

// Simulated obsels' times (ISO 8601 UTC): a simulated clock, not the machine's, so that a run's
// traces are the same for the same seed and options. It starts at a fixed epoch and moves one
// second per obsel and one minute between traces. No learner reads them.
constexpr std::time_t simulated_epoch = 1704067200; // 2024-01-01T00:00:00Z

std::string simulated_time(std::uint64_t seconds) {
    const std::time_t t = simulated_epoch + static_cast<std::time_t>(seconds);
    std::tm utc{};
    gmtime_r(&t, &utc);
    char text[32];
    std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &utc);
    return text;
}

// The robot's current plan: Q per (phase state, action), from the last recompilation. The
// MDP's structure only changes with validity (forbid rules), so it is kept between re-plans
// and only its rewards are refreshed.
class Plan {
public:
    // `user`: whose rules about one user apply (empty: the group's only).
    Plan(const StateSpace& space, const Dynamics& dynamics, std::string user = {})
        : space_(space)
        , dynamics_(&dynamics)
        , user_(std::move(user)) {}

    // Plans with other dynamics from the next re-plan on.
    void use(const Dynamics& dynamics) {
        dynamics_ = &dynamics;
        built_ = false;
    }

    void replan(const RuleBase& rules, double discount) {
        auto compiled = compile_rewards(space_, rules, Combine::most_specific, user_);
        if (!built_ || !(compiled.valid == valid_).all()) {
            mdp_ = build_phase_mdp(space_, compiled, dynamics_);
            built_ = true;
            valid_ = std::move(compiled.valid);
        } else {
            for (std::uint64_t st = 0; st < mdp_.states; ++st)
                for (std::int64_t c = mdp_.first_choice[st]; c < mdp_.first_choice[st + 1]; ++c)
                    mdp_.choice_reward[static_cast<std::size_t>(c)] = compiled.rewards(
                        static_cast<Eigen::Index>(st),
                        static_cast<Eigen::Index>(mdp_.choice_action[static_cast<std::size_t>(c)]));
        }
        // In the order the MDP was built in; Q only for the states the robot meets (untried).
        SolverOptions options;
        options.discount = discount;
        options.keep_q = false;
        solve(mdp_, options, solution_);
    }

    // The untried valid actions of a state, in choice order, with their Q and immediate reward.
    std::vector<OpenAction> untried(std::uint64_t state, const std::vector<bool>& tried) const {
        std::vector<OpenAction> open;
        for (std::int64_t c = mdp_.first_choice[state]; c < mdp_.first_choice[state + 1]; ++c) {
            const std::size_t a = mdp_.choice_action[static_cast<std::size_t>(c)];
            if (!tried[a])
                open.push_back({a,
                                choice_value(mdp_, solution_, c),
                                mdp_.choice_reward[static_cast<std::size_t>(c)],
                                {},
                                0});
        }
        return open;
    }

private:
    const StateSpace& space_;
    const Dynamics* dynamics_;
    std::string user_;
    Mdp mdp_;
    ValidMask valid_;
    bool built_ = false;
    Solution solution_;
};

// The robot as the simulator always ran it: a plan of the whole phase MDP, re-solved every
// replan_every traces from a learner fed each trace.
class InProcessRobot final : public SimulatedRobot {
public:
    InProcessRobot(const Schema& schema, const RuleBase& users, learn::Method method,
                   const SimulationOptions& options)
        : InProcessRobot(schema, method, options,
                         contender(schema, users, method, options.exceptions)) {}

    InProcessRobot(const Schema& schema, learn::Method method, const SimulationOptions& options,
                   std::unique_ptr<learn::Learner> learner)
        : schema_(schema)
        , options_(options)
        , space_(schema)
        , learner_(learner.get())
        // Simulated contradictions go to no expert: the session keeps none.
        , session_(schema, std::move(learner), {}, false)
        , decisions_(decision_stream(options.seed))
        , thompson_(options.explore.kind == Exploration::Kind::thompson)
        // In a simulation the domain's `after` statements are the world's truth, and the robot
        // plans with them.
        , world_(schema, RuleBase{})
        , fixed_domain_(without_dynamics(schema.domain()))
        , fixed_schema_(fixed_domain_, schema.activity_index())
        , none_(fixed_schema_, RuleBase{})
        , plan_(space_, options.ignore_dynamics || options.learn_dynamics ? none_ : world_)
        , observed_(fixed_schema_) {
        // Thompson's posterior: the method's own learner when it is the robust one, else a
        // robust learner fed the same traces.
        if (thompson_ && method != learn::Method::robust)
            shadow_ = learn::make_robust_learner(schema, RuleBase{});
        replan(options.follow ? *options.follow
                              : session_.learner().rule_base(learn::Learner::Order::any));
    }

    void begin(const Trace& trace) override {
        posteriors_phase_ = npos;
        user_ = trace.user;
        // The profile values the trace leaves out, and what the user's answers so far say of
        // them under the group rules the robot has now (as `rapport learn` infers them).
        unknown_.clear();
        for (std::size_t a = 0; a < schema_.profile_size(); ++a)
            if (std::none_of(trace.profile.begin(), trace.profile.end(),
                             [&](const auto& p) { return p.first == schema_.attribute(a).name; }))
                unknown_.push_back(a);
        beliefs_ = unknown_.empty() ? std::vector<AttributeBelief>{} : beliefs(user_, unknown_);
        // This trace's own answers are evidence too: the trace so far, to take them from.
        if (!unknown_.empty()) current_ = trace;
    }

    std::optional<Decided> decide(std::size_t phase, const Situation& s,
                                  const std::vector<bool>& tried) override {
        const Plan& plan = plan_of(user_);
        std::vector<OpenAction> open;
        // The context stays during a phase, and the learner learns between traces: one
        // posterior per phase, in `in`.
        const auto posteriors_in = [&](const Situation& in) {
            if (!thompson_ || posteriors_phase_ == phase) return;
            posteriors_ = *learn::robust_posteriors(shadow_ ? *shadow_ : session_.learner(), in);
            posteriors_phase_ = phase;
        };
        if (!has_unknown(s)) {
            posteriors_in(s);
            open = plan.untried(space_.state(space_.index(s), phase), tried);
        } else {
            // As the robot API decides (expected_open); thompson's posterior is the likeliest
            // completion's.
            const auto completed = completions(schema_, s, beliefs_);
            std::size_t likeliest = 0;
            for (std::size_t c = 1; c < completed.size(); ++c)
                if (completed[c].probability > completed[likeliest].probability) likeliest = c;
            open = expected_open(completed, [&](const Situation& in) {
                return plan.untried(space_.state(space_.index(in), phase), tried);
            });
            posteriors_in(completed[likeliest].situation);
        }
        if (open.empty()) return std::nullopt;
        for (auto& o : open)
            if (thompson_) o.posterior = posteriors_[o.action];
        const auto choice = choose(options_.explore, open, decisions_, Ties::uniform);
        return Decided{open[choice.index].action, choice.probability};
    }

    // Each answer updates the belief about the unknown values (a no to an action that adult men
    // like says something of the gender), as the robot API does within an interaction.
    void observe(const Obsel& obsel) override {
        if (unknown_.empty()) return;
        current_.obsels.push_back(obsel);
        if (obsel.kind != ObselKind::user) return;
        const auto it = answers_.find(user_);
        std::vector<FeedbackReward> answers =
            it == answers_.end() ? std::vector<FeedbackReward>{} : it->second;
        for (auto& fr : extract_feedback_rewards(current_, schema_.domain()))
            if (fr.activity == schema_.activity_index()) answers.push_back(std::move(fr));
        beliefs_ = complete_profile(schema_, rules_, unknown_, answers);
    }

    void end(const Trace& trace) override {
        auto rewards = extract_feedback_rewards(trace, schema_.domain());
        if (options_.hide_profile > 0) {
            auto& mine = answers_[trace.user];
            mine.insert(mine.end(), rewards.begin(), rewards.end());
        }
        if (options_.follow) return; // a fixed rule base: nothing to learn, nothing to re-plan
        if (!unknown_.empty() && options_.learn_true_profile) {
            // The bound: learned from at once, as if the profile were whole. answers_ above
            // keeps them as seen, so that the beliefs are formed as without it.
            if (truth_.size() != schema_.size())
                throw std::logic_error("learn_true_profile: the trace ended without "
                                       "told_profile() giving the user's true values");
            for (auto& fr : rewards)
                for (const std::size_t a : unknown_)
                    fr.situation[a] = truth_[a];
            truth_.clear(); // told again before the next trace's end
        } else if (!unknown_.empty()) {
            // Rewards with hidden values wait until the user's belief (this trace's answers
            // included) reaches known_probability for every one; then they are all learned
            // from, the oldest first, with the inferred values.
            auto& waiting = waiting_[trace.user];
            waiting.insert(waiting.end(), rewards.begin(), rewards.end());
            rewards.clear();
            const bool known = std::all_of(beliefs_.begin(), beliefs_.end(), [](const auto& b) {
                return b.top() >= kb::known_probability;
            });
            if (known) {
                for (const auto& b : beliefs_)
                    for (auto& fr : waiting)
                        fr.situation[b.attribute] = static_cast<std::uint8_t>(b.likeliest());
                rewards = std::move(waiting);
                waiting_.erase(trace.user);
            }
        }
        learn::tell_user(*learner_, trace.user);
        for (const auto& fr : rewards) {
            if (fr.activity != schema_.activity_index()) continue;
            session_.consume(fr);
            if (shadow_ && !has_unknown(fr.situation)) shadow_->consume(fr);
        }
        if (options_.learn_dynamics) observed_.add(trace);
        if (++traces_ % options_.replan_every != 0) return;
        if (options_.learn_dynamics) {
            RuleBase now = observed_.statements({});
            if (!learned_ || !(now.statements == learned_dynamics_.statements)) {
                learned_dynamics_ = std::move(now);
                learned_ = std::make_unique<Dynamics>(fixed_schema_, learned_dynamics_);
                plan_.use(*learned_);
            }
        }
        replan(session_.learner().rule_base(learn::Learner::Order::any));
    }

    void told_profile(const Situation& truth) override { truth_ = truth; }

    RuleBase learned() const override { return session_.learner().rule_base(); }

    std::vector<AttributeBelief> beliefs(const std::string& user,
                                         const std::vector<std::size_t>& unknown) override {
        const auto it = answers_.find(user);
        static const std::vector<FeedbackReward> none;
        return complete_profile(schema_, rules_, unknown, it == answers_.end() ? none : it->second);
    }

private:
    static constexpr std::size_t npos = static_cast<std::size_t>(-1);
    static std::unique_ptr<learn::Learner> contender(const Schema& schema, const RuleBase& users,
                                                     learn::Method method, bool exceptions) {
        auto learner = learn::make_contender(method, schema, users);
        if (exceptions && learn::algorithm_of(method))
            return learn::with_exceptions(schema, std::move(learner));
        return learner;
    }

    void replan(RuleBase rules) {
        rules_ = std::move(rules);
        plan_.replan(rules_, options_.discount);
        // The users' own plans are solved again when next needed.
        ++version_;
        owners_.clear();
        for (const auto& s : rules_.statements)
            if (!s.user.empty()) owners_.insert(s.user);
    }

    // The plan for `user`: the group's, or theirs when the rules have rules about them.
    const Plan& plan_of(const std::string& user) {
        if (!owners_.contains(user)) return plan_;
        auto [it, fresh] =
            own_plans_.try_emplace(user,
                                   Plan(space_,
                                        options_.ignore_dynamics || options_.learn_dynamics
                                            ? none_
                                            : (learned_ ? *learned_ : world_),
                                        user),
                                   0);
        if (fresh || it->second.second != version_) {
            if (options_.learn_dynamics && learned_) it->second.first.use(*learned_);
            it->second.first.replan(rules_, options_.discount);
            it->second.second = version_;
        }
        return it->second.first;
    }

    static Domain without_dynamics(Domain d) {
        for (auto& a : d.activities)
            a.dynamics.clear();
        return d;
    }

    const Schema& schema_;
    SimulationOptions options_;
    StateSpace space_;
    learn::Learner* learner_; // the session's
    learn::Session session_;
    std::mt19937_64 decisions_;
    bool thompson_;
    std::unique_ptr<learn::Learner> shadow_;
    std::vector<learn::ChancePosterior> posteriors_;
    std::size_t posteriors_phase_ = npos;
    const Dynamics world_;
    const Domain fixed_domain_; // the schema points into it
    const Schema fixed_schema_;
    const Dynamics none_;
    Plan plan_;
    DynamicsCounts observed_;
    RuleBase learned_dynamics_;
    std::unique_ptr<Dynamics> learned_;
    std::size_t traces_ = 0;
    RuleBase rules_;                            // those planned with
    std::size_t version_ = 0;                   // of rules_
    std::set<std::string, std::less<>> owners_; // the users rules_ has rules about
    // Per user with rules of their own: their plan, and the version of rules_ it was solved for.
    std::map<std::string, std::pair<Plan, std::size_t>, std::less<>> own_plans_;
    // The current trace's user, the profile attributes it leaves unknown, and the beliefs about
    // them it began with.
    std::string user_;
    std::vector<std::size_t> unknown_;
    std::vector<AttributeBelief> beliefs_;
    Situation truth_; // the user's true values (told_profile), with learn_true_profile
    Trace current_;   // the trace so far, when it leaves values unknown
    // Per user, the feedback rewards not learned from yet for their hidden values.
    std::map<std::string, std::vector<FeedbackReward>, std::less<>> waiting_;
    // With hidden profile values: every user's feedback rewards so far, as the robot saw them.
    std::map<std::string, std::vector<FeedbackReward>, std::less<>> answers_;
};

} // namespace

std::unique_ptr<SimulatedRobot> in_process_robot(const Schema& schema, const RuleBase& users,
                                                 learn::Method method,
                                                 const SimulationOptions& options) {
    return std::make_unique<InProcessRobot>(schema, users, method, options);
}

SimulationResult simulate(const Schema& schema, const RuleBase& users, learn::Method method,
                          const SimulationOptions& options,
                          const std::function<void(const Trace&)>& on_trace,
                          const std::function<void(std::size_t)>& on_progress,
                          SimulatedRobot* given_robot) {
    const Activity& activity = schema.activity();
    const SimulatedUsers answers(schema, users);
    std::unique_ptr<SimulatedRobot> own;
    if (!given_robot) own = in_process_robot(schema, users, method, options);
    SimulatedRobot& robot = given_robot ? *given_robot : *own;
    const Domain& domain = schema.domain();
    // Feedback values: the domain's most and least favourable, for yes and no.
    std::size_t yes = 0, no = 0;
    for (std::size_t f = 0; f < domain.feedback.size(); ++f) {
        if (domain.feedback[f].value > domain.feedback[yes].value) yes = f;
        if (domain.feedback[f].value < domain.feedback[no].value) no = f;
    }

    // Separate streams: the users and contexts are the same for every algorithm. The robot's
    // decisions (ties, exploration) draw from their own (decision_stream).
    std::mt19937_64 situations(options.seed);
    std::mt19937_64 noise(options.seed ^ 0xD1B54A32D192ED03ULL);
    std::bernoulli_distribution flip(options.noise);

    SimulationResult result;
    result.method = method;
    // The domain's `after` statements move the world's context.
    const Dynamics world(schema, RuleBase{});
    std::mt19937_64 moves(options.seed ^ 0x2545F4914F6CDD1DULL);
    BlockFigures block;
    std::vector<bool> tried(activity.actions.size());
    std::uint64_t clock = 0; // seconds since simulated_epoch
    auto stamp = [&](Obsel& obsel) { obsel.at = simulated_time(clock++); };
    auto draw = [&](std::size_t i, std::mt19937_64& from) {
        return static_cast<std::uint8_t>(
            std::uniform_int_distribution<std::size_t>(0, schema.cardinality(i) - 1)(from));
    };
    // A population's profiles, drawn once from a stream of their own: the same users for every
    // algorithm and every trace count.
    std::vector<Situation> population(options.population);
    std::mt19937_64 people(options.seed ^ 0x9E3779B97F4A7C15ULL);
    for (auto& profile : population) {
        profile.resize(schema.profile_size());
        for (std::size_t i = 0; i < schema.profile_size(); ++i)
            profile[i] = draw(i, people);
    }
    // The profile values hidden from the robot, from a stream of their own (nothing is drawn
    // without --hide-profile, so that every other draw stays as it was): per user of a
    // population once, else per trace.
    std::mt19937_64 hiding(options.seed ^ 0xC2B2AE3D27D4EB4FULL);
    std::bernoulli_distribution hide(options.hide_profile);
    const auto draw_hidden = [&] {
        std::vector<bool> hidden(schema.profile_size(), false);
        if (options.hide_profile > 0)
            for (std::size_t i = 0; i < schema.profile_size(); ++i)
                hidden[i] = hide(hiding);
        return hidden;
    };
    std::vector<std::vector<bool>> hidden_of(population.size());
    for (auto& hidden : hidden_of)
        hidden = draw_hidden();
    std::map<std::string, std::size_t, std::less<>> user_traces; // for result.inferred
    for (std::size_t t = 1; t <= options.traces; ++t) {
        if (t > 1) clock += 60;
        Situation s(schema.size());
        std::string user = "sim";
        std::vector<bool> hidden;
        if (population.empty()) {
            for (std::size_t i = 0; i < schema.size(); ++i)
                s[i] = draw(i, situations);
            for (std::size_t i = 0; i < schema.profile_size(); ++i)
                user += "-" + schema.attribute(i).values[s[i]];
            hidden = draw_hidden();
            // Its name would tell what is hidden: a user of its own.
            if (std::find(hidden.begin(), hidden.end(), true) != hidden.end())
                user = "sim-t" + std::to_string(t);
        } else {
            const std::size_t k =
                std::uniform_int_distribution<std::size_t>(0, population.size() - 1)(situations);
            user = population_user(k);
            std::copy(population[k].begin(), population[k].end(), s.begin());
            for (std::size_t i = schema.profile_size(); i < schema.size(); ++i)
                s[i] = draw(i, situations);
            hidden = hidden_of[k];
        }
        std::vector<std::size_t> hidden_attributes;
        for (std::size_t i = 0; i < schema.profile_size(); ++i)
            if (hidden[i]) hidden_attributes.push_back(i);
        // What the robot sees of the situation: the hidden values unknown.
        const auto seen = [&](const Situation& truth) {
            Situation out = truth;
            for (const std::size_t i : hidden_attributes)
                out[i] = unknown_value;
            return out;
        };
        Trace trace;
        trace.id = "t" + std::to_string(t);
        trace.activity = activity.name;
        for (std::size_t i = 0; i < schema.profile_size(); ++i)
            if (!hidden[i])
                trace.profile.emplace_back(schema.attribute(i).name,
                                           schema.attribute(i).values[s[i]]);
        trace.user = user;
        Obsel env;
        env.kind = ObselKind::env;
        for (std::size_t i = schema.profile_size(); i < schema.size(); ++i)
            env.attrs.emplace_back(schema.attribute(i).name, schema.attribute(i).values[s[i]]);
        stamp(env);
        trace.obsels.push_back(env);
        robot.begin(trace);
        auto add = [&](Obsel obsel) {
            robot.observe(obsel);
            trace.obsels.push_back(std::move(obsel));
        };

        bool positive_trace = true;
        for (std::size_t p = 0; p < activity.phases.size(); ++p) {
            std::fill(tried.begin(), tried.end(), false);
            bool accepted = false, first = true;
            ++block.phases;
            while (!accepted) {
                const auto choice = hidden_attributes.empty() ? robot.decide(p, s, tried)
                                                              : robot.decide(p, seen(s), tried);
                if (!choice) break;
                const std::size_t a = choice->action;
                tried[a] = true;
                bool answer = answers.likes(a, s, trace.user);
                if (options.noise > 0 && flip(noise)) answer = !answer;
                if (first) {
                    block.first_accepted += answer;
                    block.first_feedback += domain.feedback[answer ? yes : no].value;
                    first = false;
                }
                ++block.actions;
                Obsel act;
                act.kind = ObselKind::robot;
                act.action = activity.actions[a].name;
                act.probability = choice->probability;
                Obsel reply;
                reply.kind = ObselKind::user;
                reply.feedback = domain.feedback[answer ? yes : no].name;
                stamp(act);
                stamp(reply);
                add(std::move(act));
                add(std::move(reply));
                if (answer) {
                    accepted = true;
                    // The accepted action moves the context; the robot observes the change.
                    if (!world.empty()) {
                        const auto next = world.next(s, a);
                        const double draw = std::uniform_real_distribution<double>(0, 1)(moves);
                        double cumulative = 0;
                        Situation moved = next.back().first;
                        for (const auto& [candidate, probability] : next)
                            if ((cumulative += probability) >= draw) {
                                moved = candidate;
                                break;
                            }
                        Obsel change;
                        change.kind = ObselKind::env;
                        for (std::size_t i = schema.profile_size(); i < schema.size(); ++i)
                            if (moved[i] != s[i])
                                change.attrs.emplace_back(schema.attribute(i).name,
                                                          schema.attribute(i).values[moved[i]]);
                        if (!change.attrs.empty()) {
                            stamp(change);
                            add(std::move(change));
                        }
                        s = std::move(moved);
                    }
                } else {
                    ++block.negative_actions;
                    positive_trace = false;
                }
            }
            if (!accepted) ++block.failed_phases;
        }
        block.positive_traces += positive_trace;
        ++block.traces;
        if (options.learn_true_profile)
            robot.told_profile(s); // its profile values are the true ones
        robot.end(trace);
        const std::size_t n = options.record_inferred ? ++user_traces[trace.user] : 0;
        if (options.record_inferred && !hidden_attributes.empty()) {
            const auto beliefs = robot.beliefs(trace.user, hidden_attributes);
            for (const auto& b : beliefs)
                result.inferred.push_back({trace.user, n, b.attribute, s[b.attribute],
                                           static_cast<std::uint8_t>(b.likeliest()), b.top()});
        }
        if (on_trace) on_trace(trace);
        if (block.traces == options.block || t == options.traces) {
            block.block_end = t;
            result.blocks.push_back(block);
            block = BlockFigures{};
        }
        if (on_progress) on_progress(t);
    }
    result.learned = robot.learned();
    // The end of the last block with a negative action; none if that is the final block.
    std::size_t last_bad = 0;
    for (const auto& b : result.blocks)
        if (b.negative_actions > 0) last_bad = b.block_end;
    if (result.blocks.empty() || last_bad < result.blocks.back().block_end)
        result.converged_after = last_bad;
    return result;
}

} // namespace rapport::engine

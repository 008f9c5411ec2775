#include "service/service.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <ctime>
#include <random>

#include <sys/resource.h>
#include <unistd.h>

namespace rapport::service {

namespace {

// A request body that is not what the API says: 400, naming the field.
struct BadRequest {
    std::string message;
    std::string path;
};

const char* type_name(const json& v) {
    return v.is_null() ? "null" : v.type_name(); // "object", "array", "string", "number", ...
}

std::string path_of(const std::string& parent, const std::string& key) {
    return parent.empty() ? key : parent + "." + key;
}

void expect_object(const json& v, const std::string& path) {
    if (!v.is_object())
        throw BadRequest{std::string("expected an object, found ") + type_name(v), path};
}

void only_keys(const json& object, std::initializer_list<const char*> keys,
               const std::string& path) {
    for (const auto& [key, value] : object.items())
        if (std::none_of(keys.begin(), keys.end(), [&](const char* k) { return key == k; }))
            throw BadRequest{"unknown field", path_of(path, key)};
}

std::string string_at(const json& object, const char* key, const std::string& path, bool required) {
    const auto it = object.find(key);
    if (it == object.end()) {
        if (required) throw BadRequest{"missing", path_of(path, key)};
        return {};
    }
    if (!it->is_string())
        throw BadRequest{std::string("expected a string, found ") + type_name(*it),
                         path_of(path, key)};
    return it->get<std::string>();
}

// With `null_is_unknown` (a trace's profile, as in a trace file) a null value is the same as a
// key left out.
robot::Values values_at(const json& object, const char* key, const std::string& path, bool required,
                        bool null_is_unknown = false) {
    const auto it = object.find(key);
    if (it == object.end()) {
        if (required) throw BadRequest{"missing", path_of(path, key)};
        return {};
    }
    const std::string here = path_of(path, key);
    expect_object(*it, here);
    robot::Values out;
    for (const auto& [name, value] : it->items()) {
        if (null_is_unknown && value.is_null()) continue;
        if (!value.is_string())
            throw BadRequest{std::string("expected a string, found ") + type_name(value),
                             path_of(here, name)};
        out[name] = value.get<std::string>();
    }
    return out;
}

// An empty body is an empty object.
const json& object_body(const json& body) {
    static const json empty = json::object();
    if (body.is_null()) return empty;
    expect_object(body, "");
    return body;
}

robot::Obsel obsel_of(const json& v, const std::string& path) {
    expect_object(v, path);
    only_keys(v, {"kind", "at", "subject", "attrs", "action", "feedback", "answers"}, path);
    robot::Obsel o;
    o.kind = string_at(v, "kind", path, true);
    o.at = string_at(v, "at", path, false);
    o.subject = string_at(v, "subject", path, false);
    o.attrs = values_at(v, "attrs", path, false);
    o.action = string_at(v, "action", path, false);
    o.feedback = string_at(v, "feedback", path, false);
    if (const auto it = v.find("answers"); it != v.end()) {
        if (!it->is_number_unsigned())
            throw BadRequest{std::string("expected the index of an obsel (an integer from 0), "
                                         "found ") +
                                 (it->is_number() ? it->dump() : type_name(*it)),
                             path_of(path, "answers")};
        o.answers = it->get<std::size_t>();
    }
    return o;
}

// The robot's diagnostics as one message: every error, the first line of each.
std::string message_of(const robot::Diagnostics& diagnostics) {
    std::string out;
    for (const auto& d : diagnostics)
        if (d.severity == robot::Severity::error)
            out += (out.empty() ? "" : "; ") + (d.file.empty() ? "" : d.file + ": ") + d.message;
    return out.empty() ? "failed, for no reason given" : out;
}

json option_json(const std::string& action, double reward, double value, const std::string& rule) {
    return {{"action", action}, {"reward", reward}, {"value", value}, {"rule", rule}};
}

json learned_json(const robot::Learned& l) {
    return {{"algorithm", l.algorithm},
            {"consumed", l.consumed},
            {"written", l.written},
            {"changes", l.changes},
            {"new_contradictions", l.new_contradictions}};
}

// An id no client can guess or collide with: 16 random hex digits.
std::string minted_id() {
    static thread_local std::mt19937_64 random{
        std::random_device{}() ^
        static_cast<std::uint64_t>(std::chrono::steady_clock::now().time_since_epoch().count())};
    static constexpr char hex[] = "0123456789abcdef";
    std::uint64_t bits = random();
    std::string out = "t";
    for (int k = 0; k < 16; ++k, bits >>= 4)
        out += hex[bits & 15];
    return out;
}

} // namespace

Reply error_reply(int status, const std::string& message, const std::string& path) {
    json error = {{"status", status}, {"message", message}};
    if (!path.empty()) error["path"] = path;
    return {status, {{"error", std::move(error)}}};
}

// Prometheus counters: atomics, so that decisions do not wait for one another to count.
struct Service::Metrics {
    static constexpr std::array<double, 12> bounds = {0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005,
                                                      0.01,   0.025,   0.05,   0.1,   0.25,   1.0};
    std::array<std::atomic<std::uint64_t>, bounds.size() + 1> buckets{}; // the last: +Inf
    std::atomic<std::uint64_t> decisions{0}, latency_ns{0};
    std::atomic<std::uint64_t> learn_steps{0}, learn_failures{0};
    std::atomic<bool> learning{false}; // a learning step is running

    std::mutex mutex;                             // guards what follows
    std::map<std::string, std::uint64_t> answers; // by feedback name
    // Answers and negative answers of the last 100 ended interactions, oldest first.
    std::deque<std::pair<std::uint64_t, std::uint64_t>> recent;

    void decided(std::chrono::nanoseconds took) {
        const double seconds = std::chrono::duration<double>(took).count();
        const auto bucket =
            std::lower_bound(bounds.begin(), bounds.end(), seconds) - bounds.begin();
        ++buckets[static_cast<std::size_t>(bucket)];
        ++decisions;
        latency_ns += static_cast<std::uint64_t>(took.count());
    }
};

Service::Service(robot::Robot robot, Options options, bool learns)
    : robot_(std::move(robot))
    , options_(options)
    , metrics_(std::make_unique<Metrics>()) {
    for (const auto& [name, value] : robot_.feedback())
        feedback_names_.push_back(name);
    robot::Diagnostics ignored; // a robot without a durable knowledge base has none to resume
    if (auto open = robot_.resume(ignored))
        for (auto& interaction : *open) {
            auto slot = std::make_shared<Open>();
            const std::string id = interaction.id();
            slot->interaction.emplace(std::move(interaction));
            open_.emplace(id, std::move(slot));
            ++resumed_;
        }
    if (learns && robot_.learns()) learner_ = std::thread([this] { learner_loop(); });
}

Service::~Service() {
    stop();
}

void Service::stop() {
    {
        const std::lock_guard lock(learn_mutex_);
        stopping_ = true;
    }
    learn_wakeup_.notify_all();
    if (learner_.joinable()) learner_.join();
    learn_done_.notify_all();
}

namespace {

// The learner's share of one core at most (Service::learner_loop): measured with the decision
// benchmark (docs/performance.md), 0.25 still cost decisions their p99 at 16 clients.
constexpr double learner_share = 0.1;

double thread_cpu_seconds() {
    timespec t{};
    ::clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
    return static_cast<double>(t.tv_sec) + static_cast<double>(t.tv_nsec) * 1e-9;
}

} // namespace

void Service::learner_loop() {
    // On Linux a thread has a nice value of its own: the lowest priority lets a decision that
    // wakes take the core from a learning step at once, rather than at the end of its slice.
    // Best effort: a system that refuses leaves the learner at the service's priority.
    ::setpriority(PRIO_PROCESS, static_cast<id_t>(::gettid()), 19);
    std::unique_lock lock(learn_mutex_);
    for (;;) {
        learn_wakeup_.wait(lock,
                           [&] { return stopping_ || scheduled_through_ > learned_through_; });
        if (stopping_) return;
        const std::uint64_t through = scheduled_through_;
        lock.unlock();
        robot::Diagnostics d;
        metrics_->learning = true;
        const double cpu_before = thread_cpu_seconds();
        auto learned = robot_.learn(d); // decisions go on meanwhile, with the rules in use
        const double step_cpu = thread_cpu_seconds() - cpu_before;
        metrics_->learning = false;
        lock.lock();
        learned_through_ = through;
        ++metrics_->learn_steps;
        if (learned) {
            last_learned_ = std::move(learned);
            last_learn_error_.clear();
        } else {
            ++metrics_->learn_failures;
            last_learn_error_ = message_of(d);
        }
        learn_done_.notify_all();
        // Traces end faster than steps finish under load, so the learner would run without
        // pause and take a core from decisions: it rests so as to use at most learner_share of
        // one core, however cheap or costly its steps; not while a caller waits for a step.
        const auto rest = std::chrono::duration<double>(step_cpu * (1 / learner_share - 1));
        learn_wakeup_.wait_for(lock, rest, [&] { return stopping_ || waiting_ > 0; });
    }
}

std::shared_ptr<Service::Open> Service::find(const std::string& trace) {
    const std::lock_guard lock(open_mutex_);
    const auto it = open_.find(trace);
    return it == open_.end() ? nullptr : it->second;
}

namespace {

Reply no_such_trace(const std::string& trace) {
    return error_reply(404, "no open trace '" + trace +
                                "' (it has ended, or was never started: POST /v1/traces)");
}

// Runs an operation's body, turning a malformed request into its 400.
template <class Body>
Reply guarded(Body body) {
    try {
        return body();
    } catch (const BadRequest& e) {
        return error_reply(400, e.message, e.path);
    } catch (const std::bad_alloc&) {
        return error_reply(503, "out of memory");
    }
}

} // namespace

Reply Service::start(const json& request) {
    return guarded([&] {
        const json& body = object_body(request);
        only_keys(body, {"user", "trace", "activity", "profile", "context", "at"}, "");
        robot::Start start;
        start.user = string_at(body, "user", "", true);
        start.trace = string_at(body, "trace", "", false);
        start.at = string_at(body, "at", "", false);
        const std::string activity = string_at(body, "activity", "", false);
        start.profile = values_at(body, "profile", "", true, true);
        start.context = values_at(body, "context", "", true);
        if (!activity.empty() && activity != robot_.activity())
            return error_reply(422,
                               "this service decides for activity '" + robot_.activity() +
                                   "', not '" + activity + "'",
                               "activity");
        {
            const std::lock_guard lock(open_mutex_);
            if (open_.size() >= options_.max_open_traces)
                return error_reply(503, "too many open traces (" +
                                            std::to_string(options_.max_open_traces) +
                                            ", --max-open-traces): end some first");
            if (!start.trace.empty() && open_.count(start.trace))
                return error_reply(409, "trace '" + start.trace + "' is already open", "trace");
        }
        if (start.trace.empty()) start.trace = minted_id();
        robot::Diagnostics d;
        auto interaction = robot_.start(start, d);
        if (!interaction) return error_reply(422, message_of(d));
        auto slot = std::make_shared<Open>();
        const std::string id = interaction->id();
        json reply = {{"trace", id},
                      {"activity", robot_.activity()},
                      {"phases", robot_.phases()},
                      {"next_phase", interaction->next_phase()}};
        slot->interaction.emplace(std::move(*interaction));
        const std::lock_guard lock(open_mutex_);
        if (!open_.emplace(id, std::move(slot)).second)
            return error_reply(409, "trace '" + id + "' is already open", "trace");
        return Reply{201, std::move(reply)};
    });
}

Reply Service::show(const std::string& trace) {
    const auto open = find(trace);
    if (!open) return no_such_trace(trace);
    const std::lock_guard lock(open->mutex);
    if (!open->interaction) return no_such_trace(trace);
    const auto& i = *open->interaction;
    const std::string next = i.next_phase();
    return {200,
            {{"trace", trace},
             {"user", i.user()},
             {"obsels", i.obsels()},
             {"context", i.context()},
             {"next_phase", next.empty() ? json(nullptr) : json(next)}}};
}

Reply Service::decide(const std::string& trace, const json& request) {
    const auto began = std::chrono::steady_clock::now();
    Reply reply = guarded([&] {
        const json& body = object_body(request);
        only_keys(body, {"phase", "exclude"}, "");
        robot::Ask ask;
        ask.phase = string_at(body, "phase", "", false);
        if (const auto it = body.find("exclude"); it != body.end()) {
            if (!it->is_array())
                throw BadRequest{std::string("expected an array of action names, found ") +
                                     type_name(*it),
                                 "exclude"};
            ask.exclude.emplace();
            for (std::size_t k = 0; k < it->size(); ++k) {
                if (!(*it)[k].is_string())
                    throw BadRequest{std::string("expected an action name, found ") +
                                         type_name((*it)[k]),
                                     "exclude[" + std::to_string(k) + "]"};
                ask.exclude->push_back((*it)[k].get<std::string>());
            }
        }
        const auto open = find(trace);
        if (!open) return no_such_trace(trace);
        const std::lock_guard lock(open->mutex);
        if (!open->interaction) return no_such_trace(trace);
        robot::Diagnostics d;
        const auto decision = open->interaction->decide(ask, d);
        if (!decision) return error_reply(422, message_of(d));
        json alternatives = json::array();
        for (const auto& o : decision->alternatives)
            alternatives.push_back(option_json(o.action, o.reward, o.value, o.rule));
        json out = option_json(decision->action, decision->reward, decision->value, decision->rule);
        if (decision->action.empty()) out["action"] = nullptr;
        out["trace"] = trace;
        out["phase"] = decision->phase;
        out["probability"] = decision->probability;
        out["ties"] = decision->ties;
        out["alternatives"] = std::move(alternatives);
        return Reply{200, std::move(out)};
    });
    if (reply.status == 200) metrics_->decided(std::chrono::steady_clock::now() - began);
    return reply;
}

Reply Service::record(const std::string& trace, const json& request) {
    return guarded([&] {
        std::vector<robot::Obsel> obsels;
        if (request.is_array())
            for (std::size_t k = 0; k < request.size(); ++k)
                obsels.push_back(obsel_of(request[k], "[" + std::to_string(k) + "]"));
        else
            obsels.push_back(obsel_of(request, ""));
        const auto open = find(trace);
        if (!open) return no_such_trace(trace);
        const std::lock_guard lock(open->mutex);
        if (!open->interaction) return no_such_trace(trace);
        auto& interaction = *open->interaction;
        for (std::size_t k = 0; k < obsels.size(); ++k) {
            const std::string path = request.is_array() ? "[" + std::to_string(k) + "]" : "";
            if (interaction.obsels() >= options_.max_obsels_per_trace) {
                Reply r = error_reply(422,
                                      "the trace has " + std::to_string(interaction.obsels()) +
                                          " obsels, the most one may hold "
                                          "(--max-obsels-per-trace): end it",
                                      path);
                r.body["recorded"] = k;
                return r;
            }
            robot::Diagnostics d;
            if (!interaction.record(obsels[k], d)) {
                Reply r = error_reply(422, message_of(d), path);
                r.body["recorded"] = k; // the ones before it are recorded
                return r;
            }
            if (obsels[k].kind == "user") {
                const std::lock_guard metrics(metrics_->mutex);
                ++metrics_->answers[obsels[k].feedback];
            }
        }
        return Reply{
            200, {{"trace", trace}, {"recorded", obsels.size()}, {"obsels", interaction.obsels()}}};
    });
}

Reply Service::end(const std::string& trace, const json& request) {
    return guarded([&] {
        const json& body = object_body(request);
        only_keys(body, {"wait"}, "");
        bool wait = false;
        if (const auto it = body.find("wait"); it != body.end()) {
            if (!it->is_boolean())
                throw BadRequest{std::string("expected true or false, found ") + type_name(*it),
                                 "wait"};
            wait = it->get<bool>();
        }
        const auto open = find(trace);
        if (!open) return no_such_trace(trace);
        std::unique_lock trace_lock(open->mutex);
        if (!open->interaction) return no_such_trace(trace);
        robot::Diagnostics d;
        const auto ended = open->interaction->end(d);
        if (!ended) return error_reply(422, message_of(d)); // still open: end may be retried
        const auto counts = open->interaction->answers();
        open->interaction.reset();
        trace_lock.unlock();
        {
            const std::lock_guard lock(open_mutex_);
            open_.erase(trace);
        }
        {
            const std::lock_guard lock(metrics_->mutex);
            metrics_->recent.push_back(counts);
            if (metrics_->recent.size() > 100) metrics_->recent.pop_front();
        }
        json out = {{"trace", ended->trace}, {"feedback_rewards", ended->feedback_rewards}};
        if (!learner_.joinable()) {
            out["learning"] = {{"state", "off"}};
            return Reply{200, std::move(out)};
        }
        std::unique_lock lock(learn_mutex_);
        const std::uint64_t number = ++ended_;
        if (number % options_.learn_every == 0) {
            scheduled_through_ = number;
            learn_wakeup_.notify_one();
        }
        if (number > scheduled_through_) {
            out["learning"] = {{"state", "pending"},
                               {"after", options_.learn_every - number % options_.learn_every}};
            return Reply{200, std::move(out)};
        }
        if (!wait) {
            out["learning"] = {{"state", "scheduled"}};
            return Reply{200, std::move(out)};
        }
        ++waiting_;
        learn_wakeup_.notify_one();
        learn_done_.wait(lock, [&] { return stopping_ || learned_through_ >= number; });
        --waiting_;
        if (learned_through_ < number) {
            out["learning"] = {{"state", "scheduled"}}; // stopping: the step may not run
        } else if (!last_learn_error_.empty()) {
            out["learning"] = {{"state", "failed"}, {"message", last_learn_error_}};
        } else {
            out["learning"] = {{"state", "done"}};
            if (last_learned_) out["learning"]["report"] = learned_json(*last_learned_);
        }
        return Reply{200, std::move(out)};
    });
}

Reply Service::settings() {
    const auto& setup = robot_.setup();
    const bool learning = learner_.joinable();
    robot::Diagnostics d;
    const auto traces = robot_.stored_traces(d);
    if (!traces) return error_reply(500, message_of(d));
    return {200,
            {{"activity", robot_.activity()},
             {"phases", robot_.phases()},
             {"algorithm", robot_.algorithm()},
             {"learning", learning},
             {"learn_every", learning ? options_.learn_every : 0},
             {"explore", setup.explore},
             {"seed", setup.seed},
             {"ties", setup.ties == robot::Ties::random ? "random" : "first"},
             {"answer_window", setup.answer_window_seconds},
             {"statements", robot_.statements()},
             {"traces", *traces}}};
}

Reply Service::reload() {
    robot::Diagnostics d;
    if (!robot_.reload(d)) return error_reply(422, message_of(d) + " (the rules in use stay)");
    return {200, {{"reloaded", true}}};
}

std::string Service::metrics() {
    auto& m = *metrics_;
    std::string out;
    auto line = [&](const std::string& text) { out += text + "\n"; };
    line("# HELP rapport_decisions_total Decisions made.");
    line("# TYPE rapport_decisions_total counter");
    line("rapport_decisions_total " + std::to_string(m.decisions.load()));
    line("# HELP rapport_decision_seconds Time to make a decision, from its request body.");
    line("# TYPE rapport_decision_seconds histogram");
    std::uint64_t cumulative = 0;
    for (std::size_t b = 0; b < m.buckets.size(); ++b) {
        cumulative += m.buckets[b].load();
        const std::string le =
            b < Metrics::bounds.size() ? nlohmann::json(Metrics::bounds[b]).dump() : "+Inf";
        line("rapport_decision_seconds_bucket{le=\"" + le + "\"} " + std::to_string(cumulative));
    }
    line("rapport_decision_seconds_sum " +
         json(static_cast<double>(m.latency_ns.load()) * 1e-9).dump());
    line("rapport_decision_seconds_count " + std::to_string(cumulative));
    std::uint64_t answers = 0, negative = 0;
    {
        const std::lock_guard lock(m.mutex);
        line("# HELP rapport_answers_total User answers recorded, by feedback value.");
        line("# TYPE rapport_answers_total counter");
        for (const auto& [name, value] : robot_.feedback()) {
            const auto it = m.answers.find(name);
            line("rapport_answers_total{feedback=\"" + name + "\",value=\"" + json(value).dump() +
                 "\"} " + std::to_string(it == m.answers.end() ? 0 : it->second));
        }
        for (const auto& [a, n] : m.recent) {
            answers += a;
            negative += n;
        }
    }
    line("# HELP rapport_negative_answer_ratio Negative answers among the answers of the last "
         "100 ended traces.");
    line("# TYPE rapport_negative_answer_ratio gauge");
    line("rapport_negative_answer_ratio{activity=\"" + robot_.activity() + "\"} " +
         (answers == 0 ? std::string("0") : json(double(negative) / double(answers)).dump()));
    {
        const std::lock_guard lock(open_mutex_);
        line("# HELP rapport_open_traces Traces started and not ended.");
        line("# TYPE rapport_open_traces gauge");
        line("rapport_open_traces " + std::to_string(open_.size()));
    }
    line("# HELP rapport_learning_steps_total Learning steps run (and failed).");
    line("# TYPE rapport_learning_steps_total counter");
    line("rapport_learning_steps_total " + std::to_string(m.learn_steps.load()));
    line("# HELP rapport_learning_failures_total Learning steps that failed.");
    line("# TYPE rapport_learning_failures_total counter");
    line("rapport_learning_failures_total " + std::to_string(m.learn_failures.load()));
    line("# HELP rapport_learning Whether a learning step is running now.");
    line("# TYPE rapport_learning gauge");
    line(std::string("rapport_learning ") + (m.learning.load() ? "1" : "0"));
    std::uint64_t backlog = 0;
    {
        const std::lock_guard lock(learn_mutex_);
        backlog = ended_ - learned_through_;
    }
    line("# HELP rapport_learning_backlog Ended interactions no learning step has covered yet "
         "(the learner rests between steps, so this grows under sustained load).");
    line("# TYPE rapport_learning_backlog gauge");
    line("rapport_learning_backlog " + std::to_string(backlog));
    robot::Diagnostics d;
    const std::size_t contradictions = robot_.open_contradictions(d);
    if (!robot::has_errors(d)) {
        line("# HELP rapport_open_contradictions Contradictions waiting for an expert.");
        line("# TYPE rapport_open_contradictions gauge");
        line("rapport_open_contradictions " + std::to_string(contradictions));
    }
    return out;
}

} // namespace rapport::service

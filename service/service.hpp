// The decision service behind `rapport serve` (docs/service.md): interactions held open for
// robots that call over HTTP, decisions from the current rules, and learning in a thread of
// its own after every N ended interactions. Independent of HTTP: each operation takes the
// request's JSON body and gives a status and a JSON body, so it is tested without a socket.
#pragma once

#include "rapport/robot.hpp"

#include <nlohmann/json.hpp>

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>

namespace rapport::service {

using nlohmann::json;

struct Options {
    std::size_t learn_every = 1;              // ended interactions per learning step
    std::size_t max_open_traces = 1024;       // more: 503
    std::size_t max_obsels_per_trace = 10000; // more: 422
};

struct Reply {
    int status = 200;
    json body;
};

// The body of an error reply: {"error": {"status", "message", "path"}}; `path` names the
// field of the request body concerned ("profile.age", "[2].kind"), when there is one.
Reply error_reply(int status, const std::string& message, const std::string& path = {});

class Service {
public:
    // With `learns`, learns in a thread of its own (the robot needs a learned rule file).
    Service(robot::Robot robot, Options options, bool learns);
    ~Service(); // stop()
    Service(const Service&) = delete;
    Service& operator=(const Service&) = delete;

    Reply start(const json& body);                            // POST /v1/traces
    Reply show(const std::string& trace);                     // GET /v1/traces/{id}
    Reply decide(const std::string& trace, const json& body); // POST .../decision
    Reply record(const std::string& trace, const json& body); // POST .../obsels
    Reply end(const std::string& trace, const json& body);    // POST .../end
    Reply reload();                                           // POST /v1/reload, SIGHUP
    Reply settings();                                         // GET /v1/settings
    std::string metrics();                                    // GET /metrics (Prometheus text)

    // Finishes the learning step under way and stops the learner thread. Idempotent.
    void stop();

    std::size_t resumed() const { return resumed_; } // interactions given back at start-up

private:
    struct Open {
        std::mutex mutex;
        std::optional<robot::Interaction> interaction; // empty once ended
    };
    std::shared_ptr<Open> find(const std::string& trace);
    void learner_loop();

    robot::Robot robot_;
    Options options_;
    std::vector<std::string> feedback_names_; // for the answers metric

    std::mutex open_mutex_;
    std::unordered_map<std::string, std::shared_ptr<Open>> open_;
    std::size_t resumed_ = 0;

    // Learning: ended interactions are counted; every learn_every of them the learner thread
    // runs one step. A caller that asked to wait is woken when the step that covers its end
    // has run.
    std::mutex learn_mutex_;
    std::condition_variable learn_wakeup_, learn_done_;
    std::uint64_t ended_ = 0, scheduled_through_ = 0, learned_through_ = 0;
    std::size_t waiting_ = 0; // callers waiting for a step: the learner does not rest then
    std::optional<robot::Learned> last_learned_;
    std::string last_learn_error_;
    bool stopping_ = false;
    std::thread learner_;

    // Metrics.
    struct Metrics;
    std::unique_ptr<Metrics> metrics_;
};

} // namespace rapport::service

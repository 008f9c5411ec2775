#include "bench/service_load.hpp"

#include <httplib.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <fcntl.h>
#include <fstream>
#include <mutex>
#include <pthread.h>
#include <regex>
#include <spawn.h>
#include <sstream>
#include <stdexcept>
#include <sys/socket.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>
#include <vector>

extern char** environ;

namespace rapport::bench {

namespace {

using Clock = std::chrono::steady_clock;

// The example domain's phases, and a profile and context for client `k` (clients differ, so
// that decisions are not all for one situation).
const std::vector<std::string> phases = {"room", "length", "genre", "volume", "light", "start"};

std::string start_body(std::size_t k) {
    static const char* ages[] = {"child", "teenage", "adult"};
    static const char* genders[] = {"female", "male"};
    static const char* levels[] = {"low", "medium", "high"};
    static const char* times[] = {"morning", "noon", "afternoon", "evening", "night"};
    const nlohmann::json body = {
        {"user", "client" + std::to_string(k)},
        {"profile", {{"age", ages[k % 3]}, {"gender", genders[k / 3 % 2]}}},
        {"context",
         {{"noise", levels[k / 6 % 3]},
          {"daytime", times[k / 18 % 5]},
          {"brightness", levels[(k + 1) % 3]}}}};
    return body.dump();
}

// The answer to the k-th decision of a trace: 4 refusals (then the same phase again) and 6
// acceptances take the 10 decisions through the 6 phases.
const char* answer_to(std::size_t k) {
    return k % 2 == 1 && k < 9 ? "no" : "yes";
}

struct Sample {
    Clock::time_point end;
    double ms;
};

struct ClientResult {
    std::vector<Sample> samples;         // decisions
    std::vector<Clock::time_point> ends; // traces ended
    std::string error;
};

std::string describe(const httplib::Result& r, const std::string& what) {
    if (!r) return what + ": no answer (" + httplib::to_string(r.error()) + ")";
    return what + ": HTTP " + std::to_string(r->status) + " " + r->body.substr(0, 200);
}

void client_loop(int port, std::size_t k, Load load, const std::atomic<bool>& stop,
                 std::atomic<std::size_t>& connections, ClientResult& out) {
    httplib::Client client("127.0.0.1", port);
    client.set_keep_alive(true);
    client.set_tcp_nodelay(true);
    client.set_read_timeout(30, 0);
    client.set_socket_options([&connections](socket_t) { ++connections; });
    const std::string json = "application/json";
    out.samples.reserve(1u << 16);

    auto start = [&](std::string& path) {
        const auto r = client.Post("/v1/traces", start_body(k), json);
        if (!r || r->status != 201) {
            out.error = describe(r, "POST /v1/traces") + " port " + std::to_string(port) +
                        " after " + std::to_string(out.samples.size());
            return false;
        }
        path = "/v1/traces/" + nlohmann::json::parse(r->body).at("trace").get<std::string>();
        return true;
    };
    std::string trace;
    if (!start(trace)) return;
    // The decide load names each phase in turn; the learning load asks for the next phase.
    std::vector<std::string> bodies;
    if (load == Load::decide)
        for (const auto& p : phases)
            bodies.push_back(nlohmann::json{{"phase", p}}.dump());
    else
        bodies.push_back("{}");
    for (std::size_t n = 0; !stop.load(std::memory_order_relaxed); ++n) {
        const std::string& body = bodies[n % bodies.size()];
        const auto began = Clock::now();
        const auto r = client.Post(trace + "/decision", body, json);
        const auto ended = Clock::now();
        if (!r || r->status != 200) {
            out.error = describe(r, "POST " + trace + "/decision");
            return;
        }
        out.samples.push_back(
            {ended, std::chrono::duration<double, std::milli>(ended - began).count()});
        if (load == Load::decide) continue;
        const auto decision = nlohmann::json::parse(r->body);
        if (!decision.at("action").is_string()) {
            out.error = "POST " + trace + "/decision: no action: " + r->body.substr(0, 200);
            return;
        }
        const std::size_t d = n % 10;
        const nlohmann::json obsels = {{{"kind", "robot"}, {"action", decision["action"]}},
                                       {{"kind", "user"}, {"feedback", answer_to(d)}}};
        const auto o = client.Post(trace + "/obsels", obsels.dump(), json);
        if (!o || o->status != 200) {
            out.error = describe(o, "POST " + trace + "/obsels");
            return;
        }
        if (d != 9) continue;
        const auto e = client.Post(trace + "/end", "{}", json);
        if (!e || e->status != 200) {
            out.error = describe(e, "POST " + trace + "/end");
            return;
        }
        out.ends.push_back(Clock::now());
        if (!start(trace)) return;
    }
}

// The learner's steps so far, from /metrics; -1 when it cannot be read.
double learning_steps(int port, std::string& error) {
    httplib::Client client("127.0.0.1", port);
    const auto r = client.Get("/metrics");
    if (!r || r->status != 200) {
        error = describe(r, "GET /metrics");
        return -1;
    }
    double steps = -1, failures = -1;
    std::istringstream lines(r->body);
    for (std::string line; std::getline(lines, line);) {
        std::istringstream words(line);
        std::string name;
        double value = 0;
        if (!(words >> name >> value)) continue;
        if (name == "rapport_learning_steps_total") steps = value;
        if (name == "rapport_learning_failures_total") failures = value;
    }
    if (failures > 0) error = "the learner failed " + std::to_string(failures) + " times";
    return steps;
}

} // namespace

LoadFigures run_load(int port, std::size_t clients, Load load, double warmup_s, double measure_s) {
    LoadFigures f;
    std::atomic<bool> stop{false};
    std::atomic<std::size_t> connections{0};
    std::vector<ClientResult> results(clients);
    std::vector<std::thread> threads;
    const auto began = Clock::now();
    for (std::size_t k = 0; k < clients; ++k)
        threads.emplace_back([&, k] {
            try {
                client_loop(port, k, load, stop, connections, results[k]);
            } catch (const std::exception& e) { // an answer that is not the JSON expected
                results[k].error = std::string("client ") + std::to_string(k) + ": " + e.what();
            }
        });
    const auto window_begin = began + std::chrono::duration_cast<Clock::duration>(
                                          std::chrono::duration<double>(warmup_s));
    std::this_thread::sleep_until(window_begin);
    const double steps_before = load == Load::learn ? learning_steps(port, f.error) : 0;
    auto window_end = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                         std::chrono::duration<double>(measure_s));
    std::this_thread::sleep_until(window_end);
    double steps_after = load == Load::learn ? learning_steps(port, f.error) : 0;
    // The learner rests between steps (Service::learner_loop): the window goes on, up to five
    // times as long, until a step has finished in it.
    const auto longest = window_end + std::chrono::duration_cast<Clock::duration>(
                                          std::chrono::duration<double>(4 * measure_s));
    while (load == Load::learn && f.error.empty() && steps_after <= steps_before &&
           window_end < longest) {
        window_end += std::chrono::milliseconds(250);
        std::this_thread::sleep_until(window_end);
        steps_after = learning_steps(port, f.error);
    }
    stop = true;
    for (auto& t : threads)
        t.join();

    std::vector<double> ms;
    for (const auto& r : results) {
        if (!r.error.empty() && f.error.empty()) f.error = r.error;
        for (const auto& s : r.samples)
            if (s.end >= window_begin && s.end < window_end) ms.push_back(s.ms);
        for (const auto& e : r.ends)
            f.traces_ended += e >= window_begin && e < window_end;
    }
    f.connections = connections;
    f.learning_steps = steps_after - steps_before;
    f.decisions = ms.size();
    const double window_s = std::chrono::duration<double>(window_end - window_begin).count();
    f.decisions_per_second = static_cast<double>(ms.size()) / window_s;
    if (ms.empty()) {
        if (f.error.empty()) f.error = "no decision was answered in the measured window";
        return f;
    }
    auto percentile = [&](double p) {
        const auto at = static_cast<std::size_t>(p * static_cast<double>(ms.size() - 1));
        std::nth_element(ms.begin(), ms.begin() + static_cast<std::ptrdiff_t>(at), ms.end());
        return ms[at];
    };
    f.p50_ms = percentile(0.50);
    f.p99_ms = percentile(0.99);
    return f;
}

ServerProcess::ServerProcess(const std::vector<std::string>& argv, const std::string& log) {
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&actions, 2, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    std::vector<char*> args;
    for (const auto& a : argv)
        args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    const int failed = posix_spawn(&pid_, args[0], &actions, nullptr, args.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    if (failed != 0) throw std::runtime_error("cannot run " + argv[0]);
    const std::regex listening(R"(listening on http://127\.0\.0\.1:(\d+)/)");
    const auto deadline = Clock::now() + std::chrono::seconds(60);
    while (Clock::now() < deadline) {
        std::ifstream in(log);
        std::stringstream text;
        text << in.rdbuf();
        const std::string s = text.str();
        std::smatch m;
        if (std::regex_search(s, m, listening)) {
            port_ = std::stoi(m[1]);
            return;
        }
        int status = 0;
        if (waitpid(pid_, &status, WNOHANG) == pid_) {
            pid_ = -1;
            throw std::runtime_error(argv[0] + " exited before listening: " + s);
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    stop();
    throw std::runtime_error(argv[0] + " did not listen within 60 s");
}

ServerProcess::~ServerProcess() {
    stop();
}

int ServerProcess::stop() {
    if (pid_ < 0) return status_;
    kill(pid_, SIGTERM);
    const auto deadline = Clock::now() + std::chrono::seconds(30);
    int status = 0;
    for (;;) {
        if (waitpid(pid_, &status, WNOHANG) == pid_) break;
        if (Clock::now() > deadline) {
            kill(pid_, SIGKILL);
            waitpid(pid_, &status, 0);
            pid_ = -1;
            return status_ = -1;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    pid_ = -1;
    return status_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

int trivial_server_child() {
    // SIGTERM is taken by a thread of its own that stops the server, as in `rapport serve`.
    sigset_t signals;
    sigemptyset(&signals);
    sigaddset(&signals, SIGTERM);
    sigaddset(&signals, SIGINT);
    pthread_sigmask(SIG_BLOCK, &signals, nullptr);

    // The settings of service/http.cpp, with as many threads as `rapport serve --threads`.
    httplib::Server server;
    server.new_task_queue = [] { return new httplib::ThreadPool(server_threads); };
    server.set_payload_max_length(1u << 20);
    server.set_keep_alive_max_count(1000000);
    server.set_tcp_nodelay(true);
    int listening = -1; // listened on again with a longer queue, as service/http.cpp does
    server.set_socket_options([&listening](socket_t sock) {
        httplib::default_socket_options(sock);
        listening = sock;
    });
    server.Post("/v1/traces", [](const httplib::Request&, httplib::Response& res) {
        res.status = 201;
        res.set_content(R"({"trace":"t0"})", "application/json");
    });
    server.Post("/v1/traces/([^/]+)/decision", [](const httplib::Request&, httplib::Response& res) {
        res.set_content(R"({"action":"move_living_room","probability":1})", "application/json");
    });
    const int port = server.bind_to_any_port("127.0.0.1");
    if (port < 0 || listening < 0 || ::listen(listening, SOMAXCONN) != 0) {
        std::fprintf(stderr, "trivial server: cannot listen on 127.0.0.1\n");
        return 1;
    }
    std::fprintf(stderr, "trivial server: listening on http://127.0.0.1:%d/\n", port);
    std::fflush(stderr);
    std::atomic<bool> stopping{false};
    std::thread stopper([&] {
        int signal = 0;
        while (sigwait(&signals, &signal) != 0) {}
        stopping = true;
        server.stop();
    });
    server.listen_after_bind();
    if (!stopping) kill(getpid(), SIGTERM); // wakes the stopper (blocked everywhere else)
    stopper.join();
    return 0;
}

} // namespace rapport::bench

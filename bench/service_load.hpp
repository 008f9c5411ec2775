// The decision service under load (issue 20): real HTTP clients over loopback, each on a
// keep-alive connection of its own, against `rapport serve` and against a trivial handler on
// the same library (the bound), both as processes of their own on the same machine.
#pragma once

#include <cstddef>
#include <string>
#include <sys/types.h>
#include <vector>

namespace rapport::bench {

// Threads both servers serve connections with (`rapport serve --threads`): each keep-alive
// client holds one, and the /metrics reader needs one beside the 64 clients.
constexpr int server_threads = 80;

// What one load measured, from the clients' side.
struct LoadFigures {
    double decisions_per_second = 0; // decision requests answered in the measured window
    double p50_ms = 0, p99_ms = 0;   // their latency, every sample of every client
    std::size_t decisions = 0;       // samples in the window
    std::size_t connections = 0;     // TCP connections the clients opened (keep-alive: one each)
    std::size_t traces_ended = 0;    // in the window (the learning load)
    double learning_steps = 0;       // the learner's steps in the window (from /metrics)
    std::string error;               // empty when every request got the answer it expected
};

// A server process on a free loopback port; stopped with SIGTERM when destroyed.
class ServerProcess {
public:
    // Runs `argv` with stderr to `log`, and waits until it prints "listening on
    // http://127.0.0.1:PORT/". Throws std::runtime_error when it does not.
    ServerProcess(const std::vector<std::string>& argv, const std::string& log);
    ~ServerProcess();
    ServerProcess(const ServerProcess&) = delete;
    ServerProcess& operator=(const ServerProcess&) = delete;

    int port() const { return port_; }
    // SIGTERM, then waits (SIGKILL after 30 s); the exit code, or -1 when it did not exit itself.
    int stop();

private:
    pid_t pid_ = -1;
    int port_ = 0;
    int status_ = -1;
};

enum class Load {
    decide, // a loop of decisions on one open trace, cycling through the phases
    // A robot's loop: decide, post the robot obsel and the user's answer, and every 10
    // decisions end the trace (the learner consumes it) and start another.
    learn,
};

// `clients` threads, each with its own httplib::Client (keep-alive), run `load` against the
// server at `port`: `warmup_s` unmeasured, then `measure_s` measured.
LoadFigures run_load(int port, std::size_t clients, Load load, double warmup_s, double measure_s);

// The trivial handler's process (`rapport_bench --trivial-server-child`): cpp-httplib's Server
// configured as `rapport serve` configures it, answering a fixed small JSON.
int trivial_server_child();

} // namespace rapport::bench

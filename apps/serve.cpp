// `rapport serve`: the decision service for robots (docs/service.md) — the robot API
// (robot/include/rapport/robot.hpp) behind HTTP/1.1 with JSON bodies, learning while it runs.
#include "apps/cli.hpp"

#include "engine/explore.hpp"
#include "rules/printable.hpp"
#include "service/http.hpp"

#include <cstdio>
#include <fstream>
#include <sstream>

namespace rapport::cli {

namespace {

struct Options {
    std::string kb, domain, learned, listen = "127.0.0.1:8080", algorithm, token_file, activity;
    std::vector<std::string> rules;
    std::string explore = "greedy";
    std::string ties = "first";
    std::uint64_t seed = 1;
    bool sync = false;
    double answer_window = 0;
    std::size_t learn_every = 1;
    std::size_t max_open_traces = 1024;
    std::size_t max_obsels = 10000;
    std::size_t max_body = 1u << 20;
    std::size_t threads = 64;
};

void print_robot(const robot::Diagnostics& diagnostics) {
    for (const auto& d : diagnostics)
        std::fputs(d.rendered.c_str(), stderr);
}

// The rule file the learner owns: --learned, else the one given that was learned, else the
// only one given.
std::string learned_file(const Options& o, const robot::Diagnostics&) {
    if (!o.learned.empty() || o.learn_every == 0) return o.learned;
    std::vector<std::string> learned;
    for (const auto& r : o.rules) {
        std::ifstream in(r);
        std::string line;
        for (int n = 0; n < 3 && std::getline(in, line); ++n)
            if (line.rfind("learned by ", 0) == 0) learned.push_back(r);
    }
    if (learned.size() == 1) return learned.front();
    if (learned.empty() && o.rules.size() == 1) return o.rules.front();
    throw UsageError(learned.empty()
                         ? "say which rule file the service learns into: --learned FILE (or "
                           "--learn-every 0 to serve without learning)"
                         : "several rule files were learned (" + learned[0] + ", " + learned[1] +
                               "): say which one the service learns into with --learned FILE");
}

int run_serve(const Options& o) {
    // Before any thread starts (the service's learner), so that SIGTERM and SIGHUP reach only
    // the server's signal thread instead of ending the process.
    service::block_signals();
    service::Listen listen;
    if (!service::parse_listen(o.listen, listen.host, listen.port))
        throw UsageError("--listen: expected HOST:PORT ([V6]:PORT for IPv6), found '" + o.listen +
                         "'");
    if (!o.token_file.empty()) {
        std::ifstream in(o.token_file, std::ios::binary);
        if (!in) {
            std::fprintf(stderr, "%s: cannot read the token file\n",
                         printable(o.token_file).c_str());
            return io_error;
        }
        std::stringstream text;
        text << in.rdbuf();
        listen.token = text.str();
        while (!listen.token.empty() &&
               std::isspace(static_cast<unsigned char>(listen.token.back())))
            listen.token.pop_back();
        if (listen.token.size() < 16 ||
            listen.token.find_first_of(" \t\r\n") != std::string::npos) {
            std::fprintf(stderr,
                         "%s: error: the token must be one line of at least 16 characters, "
                         "without spaces\n",
                         printable(o.token_file).c_str());
            return input_error;
        }
    } else if (!service::is_loopback(listen.host)) {
        throw UsageError("listening on " + listen.host +
                         ", which is not a loopback address, needs --token-file FILE (a bearer "
                         "token every request but /healthz must carry)");
    }
    listen.max_body_bytes = o.max_body;
    listen.threads = o.threads;
    listen.log = [](const std::string& text) {
        std::fprintf(stderr, "serve: %s\n", printable(text).c_str());
    };

    robot::Setup setup;
    setup.domain = o.domain;
    robot::Diagnostics diagnostics;
    const std::string learned = learned_file(o, diagnostics);
    for (const auto& r : o.rules)
        if (r != learned) setup.rules.push_back(r);
    setup.knowledge_base = o.kb;
    setup.learned_rules = learned;
    setup.algorithm = o.algorithm;
    setup.learning = robot::Learning::on_demand; // the service's learner thread calls learn()
    setup.activity = o.activity;
    setup.durable = true;
    setup.sync_every_commit = o.sync;
    // In its canonical spelling, the one GET /v1/settings gives and `simulate --via` compares.
    try {
        setup.explore = engine::exploration_name(engine::parse_exploration(o.explore));
    } catch (const std::invalid_argument& e) {
        throw UsageError(std::string("--explore: ") + e.what());
    }
    setup.ties = o.ties == "random" ? robot::Ties::random : robot::Ties::first;
    setup.seed = o.seed;
    setup.answer_window_seconds = o.answer_window;
    auto robot = robot::Robot::load(setup, diagnostics);
    print_robot(diagnostics);
    if (!robot) return input_error;

    service::Options options;
    options.learn_every = o.learn_every == 0 ? 1 : o.learn_every;
    options.max_open_traces = o.max_open_traces;
    options.max_obsels_per_trace = o.max_obsels;
    const bool learns = o.learn_every != 0 && robot->learns();
    service::Service service(std::move(*robot), options, learns);
    if (service.resumed() > 0)
        std::fprintf(stderr, "serve: %zu open trace%s from before the restart, to be continued\n",
                     service.resumed(), service.resumed() == 1 ? "" : "s");
    std::string error;
    const bool ok = service::serve(
        service, listen,
        [&](int port) {
            const bool v6 = listen.host.find(':') != std::string::npos;
            std::fprintf(stderr, "serve: listening on http://%s%s%s:%d/ (%s)\n", v6 ? "[" : "",
                         listen.host.c_str(), v6 ? "]" : "", port,
                         learns ? ("learning into " + printable(learned) + " every " +
                                   std::to_string(options.learn_every) + " ended trace" +
                                   (options.learn_every == 1 ? "" : "s"))
                                      .c_str()
                                : "not learning");
            std::fflush(stderr);
        },
        error);
    if (!ok) {
        std::fprintf(stderr, "serve: error: %s\n", error.c_str());
        return io_error;
    }
    std::fprintf(stderr, "serve: stopped\n");
    return success;
}

} // namespace

void add_serve(CLI::App& app, int& exit_code) {
    auto* cmd = app.add_subcommand(
        "serve", "Serve decisions to robots over HTTP, learning from their interactions");
    auto o = std::make_shared<Options>();
    cmd->add_option("--kb", o->kb, "The knowledge base (created if missing)")->required();
    cmd->add_option("--domain", o->domain, "The domain file")->required();
    cmd->add_option("--rules", o->rules, "Rule files: hand-written ones, and the learned one");
    cmd->add_option("--learned", o->learned,
                    "The rule file the service learns into (created if missing); default: the "
                    "--rules file with a `learned by` line, or the only one");
    cmd->add_option("--listen", o->listen,
                    "HOST:PORT to listen on (port 0: any free one); another host than loopback "
                    "needs --token-file")
        ->capture_default_str();
    cmd->add_option("--token-file", o->token_file,
                    "A file holding the bearer token every request but /healthz must carry");
    cmd->add_option("--algorithm", o->algorithm,
                    "direct, generalised or robust; default: the one the learned file was "
                    "learned with, else robust");
    cmd->add_option("--learn-every", o->learn_every,
                    "Learn after every N ended traces (0: never learn)")
        ->check(whole_number(0, 1000000))
        ->capture_default_str();
    cmd->add_option("--explore", o->explore,
                    "greedy, epsilon:E (explore uniformly with probability E) or thompson")
        ->capture_default_str();
    cmd->add_option("--ties", o->ties,
                    "How a greedy decision breaks ties: first (in declaration order) or random "
                    "(from the seed's draws, as rapport simulate does)")
        ->check(CLI::IsMember({"first", "random"}))
        ->capture_default_str();
    cmd->add_option("--seed", o->seed,
                    "Seeds exploration and random ties (the same draws as rapport simulate "
                    "--seed)")
        ->check(whole_number(0, UINT64_MAX))
        ->capture_default_str();
    cmd->add_option("--answer-window", o->answer_window,
                    "Seconds after which an unanswered action gets the domain's silence value")
        ->check(real_number(0, 1e9, true));
    cmd->add_flag("--sync", o->sync,
                  "Sync every commit to the disk: survives a power cut, not only the process "
                  "being killed (an fsync per obsel, milliseconds)");
    cmd->add_option("--activity", o->activity, "The activity (when the domain has several)");
    cmd->add_option("--max-open-traces", o->max_open_traces,
                    "Open traces at most; more are refused with 503")
        ->check(whole_number(1, 10000000))
        ->capture_default_str();
    cmd->add_option("--max-obsels-per-trace", o->max_obsels, "Obsels one trace may hold")
        ->check(whole_number(1, 10000000))
        ->capture_default_str();
    cmd->add_option("--max-body-bytes", o->max_body, "Larger request bodies get 413")
        ->check(whole_number(1, 1u << 30))
        ->capture_default_str();
    cmd->add_option("--threads", o->threads,
                    "Connections served at once (a keep-alive client holds one)")
        ->check(whole_number(1, 4096))
        ->capture_default_str();
    cmd->footer("Runs until SIGTERM or SIGINT (requests in flight finish, then exit 0); SIGHUP, "
                "like POST /v1/reload, re-reads the rule files. Every obsel is committed to the "
                "knowledge base before it is acknowledged. The API: docs/service.md and "
                "docs/openapi.json.");
    cmd->callback([o, &exit_code] { exit_code = run_serve(*o); });
}

} // namespace rapport::cli

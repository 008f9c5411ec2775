// The HTTP/1.1 face of the service (cpp-httplib): routes, the bearer token, body limits, and a
// clean stop on SIGTERM/SIGINT (requests in flight finish) and a reload on SIGHUP.
#pragma once

#include "service/service.hpp"

#include <functional>
#include <string>

namespace rapport::service {

struct Listen {
    std::string host = "127.0.0.1";
    int port = 8080;   // 0: any free port
    std::string token; // empty: none asked for
    std::size_t max_body_bytes = 1u << 20;
    std::size_t threads = 64; // connections served at once (each keep-alive client holds one)
    std::function<void(const std::string&)> log; // what happened outside a request (SIGHUP)
};

// Is `host` a loopback address (127.0.0.0/8, ::1, localhost)? Anything else needs a token.
bool is_loopback(const std::string& host);

// "HOST:PORT", "[V6]:PORT" or ":PORT" into host and port; false when it is neither.
bool parse_listen(const std::string& text, std::string& host, int& port);

// Blocks SIGTERM, SIGINT and SIGHUP in the calling thread, so that every thread started after
// it inherits the mask and only serve()'s signal thread takes them. Call it before anything
// starts a thread (the Service's learner does); serve() calls it too.
void block_signals();

// Serves until SIGTERM or SIGINT; `ready` is called with the port once it listens. Returns
// false (with `error` set) when it could not listen.
bool serve(Service& service, const Listen& listen, const std::function<void(int)>& ready,
           std::string& error);

} // namespace rapport::service

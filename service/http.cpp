#include "service/http.hpp"

#include <httplib.h>

#include <arpa/inet.h>
#include <csignal>
#include <cstring>
#include <pthread.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <charconv>
#include <thread>

namespace rapport::service {

namespace {

constexpr std::size_t max_body_depth = 16;

// Deeper than the API's bodies ever are: refused before parsing, which recurses.
bool too_deep(const std::string& body) {
    std::size_t depth = 0;
    bool in_string = false, escaped = false;
    for (const char c : body) {
        if (in_string) {
            if (escaped)
                escaped = false;
            else if (c == '\\')
                escaped = true;
            else if (c == '"')
                in_string = false;
        } else if (c == '"') {
            in_string = true;
        } else if (c == '[' || c == '{') {
            if (++depth > max_body_depth) return true;
        } else if ((c == ']' || c == '}') && depth > 0) {
            --depth;
        }
    }
    return false;
}

void send(httplib::Response& res, const Reply& reply) {
    res.status = reply.status;
    res.set_content(reply.body.dump(), "application/json");
}

// The request's body as JSON (an empty body is null); false with the 400 sent.
// A POST's body as JSON (null when empty). cpp-httplib 0.11 reads a request that has neither
// Content-Length nor chunked encoding until the connection closes, the rule of a response;
// a request's body is then empty (RFC 9112, 6.3), so such a request is not read at all.
bool body_of(const httplib::Request& req, const httplib::ContentReader& reader,
             httplib::Response& res, json& out) {
    std::string text;
    if (req.has_header("Content-Length") || req.has_header("Transfer-Encoding")) {
        const bool read = reader([&](const char* data, std::size_t n) {
            text.append(data, n);
            return true;
        });
        if (!read) {
            send(res, res.status == 413
                          ? error_reply(413, "the body is larger than the server takes")
                          : error_reply(400, "the body could not be read (cut short?)"));
            return false;
        }
    }
    if (text.find_first_not_of(" \t\r\n") == std::string::npos) {
        out = nullptr;
        return true;
    }
    if (too_deep(text)) {
        send(res, error_reply(400, "the body nests more than " + std::to_string(max_body_depth) +
                                       " arrays and objects"));
        return false;
    }
    try {
        out = json::parse(text);
        return true;
    } catch (const json::parse_error& e) {
        std::string what = e.what();
        const auto colon = what.find(": ", what.find("column"));
        send(res, error_reply(400, "malformed JSON at byte " + std::to_string(e.byte) +
                                       (colon == std::string::npos ? "" : what.substr(colon))));
        return false;
    }
}

// Compares without stopping at the first difference, so that timing tells nothing.
bool same_secret(const std::string& a, const std::string& b) {
    unsigned char diff = a.size() == b.size() ? 0 : 1;
    for (std::size_t k = 0; k < a.size(); ++k)
        diff |= static_cast<unsigned char>(a[k] ^ (k < b.size() ? b[k] : 0));
    return diff == 0;
}

} // namespace

bool is_loopback(const std::string& host) {
    if (host == "localhost" || host == "::1") return true;
    in_addr v4{};
    return inet_pton(AF_INET, host.c_str(), &v4) == 1 && (ntohl(v4.s_addr) >> 24) == 127;
}

bool parse_listen(const std::string& text, std::string& host, int& port) {
    const auto colon = text.rfind(':');
    if (colon == std::string::npos) return false;
    host = text.substr(0, colon);
    if (host.size() >= 2 && host.front() == '[' && host.back() == ']')
        host = host.substr(1, host.size() - 2);
    else if (host.find(':') != std::string::npos)
        return false; // an IPv6 address needs its brackets
    if (host.empty()) host = "127.0.0.1";
    const std::string digits = text.substr(colon + 1);
    const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), port);
    return ec == std::errc() && end == digits.data() + digits.size() && !digits.empty() &&
           port >= 0 && port <= 65535;
}

namespace {
sigset_t service_signals() {
    sigset_t signals;
    sigemptyset(&signals);
    sigaddset(&signals, SIGTERM);
    sigaddset(&signals, SIGINT);
    sigaddset(&signals, SIGHUP);
    return signals;
}
} // namespace

void block_signals() {
    const sigset_t signals = service_signals();
    pthread_sigmask(SIG_BLOCK, &signals, nullptr);
}

bool serve(Service& service, const Listen& listen, const std::function<void(int)>& ready,
           std::string& error) {
    // Signals are taken by a thread of their own (sigwait), so that stopping and reloading
    // run as ordinary code, not in a handler.
    block_signals();
    const sigset_t signals = service_signals();

    httplib::Server server;
    const std::size_t threads = listen.threads;
    server.new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
    server.set_payload_max_length(listen.max_body_bytes);
    server.set_keep_alive_max_count(1000000);
    server.set_tcp_nodelay(true);
    // cpp-httplib 0.11 listens with a queue of 5 connections (compiled into the library): past
    // that the kernel drops the handshakes of robots connecting at once, which retry a second
    // later or fail. The listening socket is kept here to listen again with a longer queue.
    // Its default options set SO_REUSEPORT, with which a second server binds the same port and
    // takes half the connections; SO_REUSEADDR only lets a restart bind at once.
    int listening = -1;
    server.set_socket_options([&listening](socket_t sock) {
        const int yes = 1;
        setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
        listening = sock;
    });

    const std::string token = listen.token;
    server.set_pre_routing_handler([token](const httplib::Request& req, httplib::Response& res) {
        if (token.empty() || req.path == "/healthz")
            return httplib::Server::HandlerResponse::Unhandled;
        const std::string given = req.get_header_value("Authorization");
        if (given.rfind("Bearer ", 0) == 0 && same_secret(given.substr(7), token))
            return httplib::Server::HandlerResponse::Unhandled;
        res.set_header("WWW-Authenticate", "Bearer");
        send(res, error_reply(401, "a bearer token is needed: Authorization: Bearer TOKEN (the "
                                   "one in the server's --token-file)"));
        return httplib::Server::HandlerResponse::Handled;
    });
    server.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
        if (!res.body.empty()) return;
        if (res.status == 413)
            send(res, error_reply(413, "the body is larger than the server takes"));
        else if (res.status == 404)
            send(res, error_reply(404, "no such resource: " + req.method + " " + req.path +
                                           " (see docs/service.md)"));
        else
            send(res, error_reply(res.status, "the request was refused"));
    });
    server.set_exception_handler(
        [](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
            std::string what = "unknown error";
            try {
                std::rethrow_exception(ep);
            } catch (const std::exception& e) {
                what = e.what();
            } catch (...) {}
            send(res, error_reply(500, "internal error: " + what));
        });

    server.Get("/healthz", [](const httplib::Request&, httplib::Response& res) {
        res.set_content("{\"status\":\"ok\"}", "application/json");
    });
    server.Get("/v1/settings", [&service](const httplib::Request&, httplib::Response& res) {
        send(res, service.settings());
    });
    server.Get("/metrics", [&service](const httplib::Request&, httplib::Response& res) {
        res.set_content(service.metrics(), "text/plain; version=0.0.4");
    });
    // POST handlers read their bodies themselves (see body_of).
    using httplib::ContentReader, httplib::Request, httplib::Response;
    server.Post("/v1/reload",
                [&service](const Request& req, Response& res, const ContentReader& reader) {
                    json body; // none is asked for: read only to be refused if malformed
                    if (body_of(req, reader, res, body)) send(res, service.reload());
                });
    server.Post("/v1/traces",
                [&service](const Request& req, Response& res, const ContentReader& reader) {
                    json body;
                    if (body_of(req, reader, res, body)) send(res, service.start(body));
                });
    const std::string id = "/v1/traces/([^/]+)";
    server.Get(id, [&service](const httplib::Request& req, httplib::Response& res) {
        send(res, service.show(req.matches[1]));
    });
    using Operation = Reply (Service::*)(const std::string&, const json&);
    auto route = [&](const std::string& path, Operation op) {
        server.Post(id + path,
                    [&service, op](const Request& req, Response& res, const ContentReader& reader) {
                        json body;
                        if (body_of(req, reader, res, body))
                            send(res, (service.*op)(req.matches[1], body));
                    });
    };
    route("/decision", &Service::decide);
    route("/obsels", &Service::record);
    route("/end", &Service::end);

    int port = listen.port;
    if (port == 0) {
        port = server.bind_to_any_port(listen.host);
        if (port < 0) {
            error = "cannot listen on " + listen.host + " (any port)";
            return false;
        }
    } else if (!server.bind_to_port(listen.host, port)) {
        error = "cannot listen on " + listen.host + ":" + std::to_string(port) +
                " (in use, or not an address of this machine)";
        return false;
    }
    if (listening < 0 || ::listen(listening, SOMAXCONN) != 0) {
        error = std::string("cannot lengthen the queue of connections: ") +
                (listening < 0 ? "no listening socket" : std::strerror(errno));
        return false;
    }
    ready(port);

    std::atomic<bool> stopping{false};
    std::thread signal_thread([&] {
        for (;;) {
            int signal = 0;
            if (sigwait(&signals, &signal) != 0) continue;
            if (signal == SIGHUP) {
                const Reply r = service.reload();
                if (listen.log)
                    listen.log(r.status == 200 ? "reloaded the rule files (SIGHUP)"
                                               : r.body["error"]["message"].get<std::string>());
                continue;
            }
            stopping = true;
            server.stop(); // SIGTERM, SIGINT, or the wake-up below
            return;
        }
    });
    server.listen_after_bind(); // returns once stopped and the requests in flight are done
    if (!stopping) kill(getpid(), SIGTERM); // wakes the signal thread (blocked everywhere else)
    signal_thread.join();
    service.stop();
    return true;
}

} // namespace rapport::service

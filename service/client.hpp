// `rapport simulate --via URL`: the simulator's robot side played by a running `rapport serve`,
// over HTTP/1.1 with keep-alive, calling the API as a robot would (docs/service.md): a trace
// started with its id and time, a decision per proposal, the obsels as the simulator makes
// them, and an end that waits for the learning step it triggers.
#pragma once

#include "engine/simulator.hpp"
#include "rules/error.hpp"

#include <nlohmann/json.hpp>

#include <memory>
#include <string>

namespace rapport::service {

// Talking to the server failed: it cannot be reached, it answered with an error, or its
// answer is not what the API says. The message names the request.
class ClientError : public IoError {
public:
    using IoError::IoError;
};

// "http://HOST:PORT" (a trailing '/' allowed, [V6] for IPv6) into host and port; false when it
// is anything else (another scheme, a path, no port).
bool parse_http_url(const std::string& url, std::string& host, int& port);

class HttpRobot final : public engine::SimulatedRobot {
public:
    // Throws std::invalid_argument when `url` is not http://HOST:PORT. Connects at the first call.
    HttpRobot(const std::string& url, const Schema& schema);
    ~HttpRobot() override;

    nlohmann::json settings(); // GET /v1/settings

    void begin(const Trace& trace) override;
    std::optional<Decided> decide(std::size_t phase, const Situation& s,
                                  const std::vector<bool>& tried) override;
    void observe(const Obsel& obsel) override;
    void end(const Trace& trace) override;
    RuleBase learned() const override { return {}; } // in the server's rule file

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

} // namespace rapport::service

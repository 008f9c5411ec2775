#include "service/client.hpp"

#include <httplib.h>

#include <charconv>
#include <stdexcept>

namespace rapport::service {

using nlohmann::json;

bool parse_http_url(const std::string& url, std::string& host, int& port) {
    constexpr std::string_view scheme = "http://";
    if (!url.starts_with(scheme)) return false;
    std::string rest = url.substr(scheme.size());
    if (rest.ends_with('/')) rest.pop_back();
    if (rest.find('/') != std::string::npos) return false;
    std::size_t colon;
    if (rest.starts_with('[')) {
        const auto close = rest.find(']');
        if (close == std::string::npos || close + 1 >= rest.size() || rest[close + 1] != ':')
            return false;
        host = rest.substr(1, close - 1);
        colon = close + 1;
    } else {
        colon = rest.rfind(':');
        if (colon == std::string::npos) return false;
        host = rest.substr(0, colon);
    }
    const std::string digits = rest.substr(colon + 1);
    int p = 0;
    const auto [end, error] = std::from_chars(digits.data(), digits.data() + digits.size(), p);
    if (host.empty() || digits.empty() || error != std::errc() ||
        end != digits.data() + digits.size() || p < 1 || p > 65535)
        return false;
    port = p;
    return true;
}

struct HttpRobot::Impl {
    std::string url;
    const Schema& schema;
    httplib::Client client;
    std::string trace;            // the open trace's id
    json pending = json::array(); // obsels not posted yet: sent together before the next call

    Impl(std::string u, const Schema& s, const std::string& host, int port)
        : url(std::move(u))
        , schema(s)
        , client(host, port) {
        client.set_keep_alive(true);
        client.set_tcp_nodelay(true); // else each request waits for a delayed ACK (40 ms)
        client.set_connection_timeout(5);
        // An end waits for its learning step, which grows with the knowledge base.
        client.set_read_timeout(300);
        client.set_write_timeout(60);
    }

    // One request; the reply's body when its status is `expected`, else a ClientError that
    // says what the server said.
    json call(const std::string& path, const json* body, int expected) {
        const auto result =
            body ? client.Post(path, body->dump(), "application/json") : client.Get(path);
        const std::string what = (body ? "POST " : "GET ") + url + path;
        if (!result) {
            const auto error = result.error();
            const std::string how =
                error == httplib::Error::Connection ? "cannot connect"
                : error == httplib::Error::Read     ? "the connection ended before the answer"
                : error == httplib::Error::Write    ? "the connection ended while sending"
                                                    : "failed";
            throw ClientError(what + ": " + how + " (" + httplib::to_string(error) +
                              "; is `rapport serve` running there?)");
        }
        json reply = json::parse(result->body, nullptr, false);
        if (result->status != expected) {
            const bool said = !reply.is_discarded() && reply.contains("error") &&
                              reply["error"].is_object() && reply["error"].contains("message") &&
                              reply["error"]["message"].is_string();
            throw ClientError(what + ": the server answered " + std::to_string(result->status) +
                              (said ? ": " + reply["error"]["message"].get<std::string>() : ""));
        }
        if (reply.is_discarded()) throw ClientError(what + ": the answer is not JSON");
        return reply;
    }

    [[noreturn]] void unexpected(const std::string& path, const std::string& why) const {
        throw ClientError("POST " + url + path + ": " + why);
    }

    std::string trace_path(const char* what) const { return "/v1/traces/" + trace + "/" + what; }

    void flush() {
        if (pending.empty()) return;
        const json body = std::move(pending);
        pending = json::array();
        call(trace_path("obsels"), &body, 200);
    }
};

HttpRobot::HttpRobot(const std::string& url, const Schema& schema) {
    std::string host;
    int port = 0;
    if (!parse_http_url(url, host, port))
        throw std::invalid_argument("expected http://HOST:PORT (the address `rapport serve` "
                                    "prints), found '" +
                                    url + "'");
    std::string base = url;
    if (base.ends_with('/')) base.pop_back();
    impl_ = std::make_unique<Impl>(base, schema, host, port);
}

HttpRobot::~HttpRobot() = default;

json HttpRobot::settings() {
    const json s = impl_->call("/v1/settings", nullptr, 200);
    if (!s.is_object()) throw ClientError("GET " + impl_->url + "/v1/settings: not an object");
    return s;
}

void HttpRobot::begin(const Trace& trace) {
    const Obsel& first = trace.obsels.front();
    json context = json::object(), profile = json::object();
    for (const auto& [name, value] : trace.profile)
        profile[name] = value;
    for (const auto& [name, value] : first.attrs)
        context[name] = value;
    const json body = {{"user", trace.user}, {"trace", trace.id},  {"activity", trace.activity},
                       {"profile", profile}, {"context", context}, {"at", first.at}};
    const json reply = impl_->call("/v1/traces", &body, 201);
    if (!reply.contains("trace") || reply["trace"] != trace.id)
        impl_->unexpected("/v1/traces", "the trace was not started as '" + trace.id + "'");
    impl_->trace = trace.id;
}

std::optional<engine::SimulatedRobot::Decided>
HttpRobot::decide(std::size_t phase, const Situation&, const std::vector<bool>& tried) {
    impl_->flush();
    const Activity& activity = impl_->schema.activity();
    json exclude = json::array();
    for (std::size_t a = 0; a < tried.size(); ++a)
        if (tried[a]) exclude.push_back(activity.actions[a].name);
    const json body = {{"phase", activity.phases[phase].name}, {"exclude", exclude}};
    const std::string path = impl_->trace_path("decision");
    const json reply = impl_->call(path, &body, 200);
    const auto action = reply.find("action");
    const auto probability = reply.find("probability");
    if (action == reply.end() || probability == reply.end() || !probability->is_number())
        impl_->unexpected(path, "the decision has no action or probability");
    if (action->is_null()) return std::nullopt;
    const auto a =
        action->is_string() ? activity.action_index(action->get<std::string>()) : std::nullopt;
    if (!a || activity.actions[*a].phase != phase || tried[*a])
        impl_->unexpected(path, "the server decided " + action->dump() +
                                    ", not an untried action of phase '" +
                                    activity.phases[phase].name + "'");
    return Decided{*a, probability->get<double>()};
}

void HttpRobot::observe(const Obsel& obsel) {
    json o = {{"kind", obsel_kind_name(obsel.kind)}, {"at", obsel.at}};
    switch (obsel.kind) {
    case ObselKind::env: {
        json attrs = json::object();
        for (const auto& [name, value] : obsel.attrs)
            attrs[name] = value;
        o["attrs"] = std::move(attrs);
        break;
    }
    case ObselKind::robot:
        o["action"] = obsel.action;
        break;
    case ObselKind::user:
        o["feedback"] = obsel.feedback;
        break;
    }
    impl_->pending.push_back(std::move(o));
}

void HttpRobot::end(const Trace&) {
    impl_->flush();
    const json body = {{"wait", true}};
    const std::string path = impl_->trace_path("end");
    const json reply = impl_->call(path, &body, 200);
    const auto learning = reply.find("learning");
    const std::string state = learning != reply.end() && learning->is_object() &&
                                      learning->contains("state") &&
                                      (*learning)["state"].is_string()
                                  ? (*learning)["state"].get<std::string>()
                                  : "";
    if (state == "failed")
        impl_->unexpected(path, "the server's learning step failed: " +
                                    learning->value("message", std::string("no reason given")));
    if (state != "done" && state != "pending")
        impl_->unexpected(path, "the trace was ended, but the server's learning is '" + state +
                                    "' (expected done, or pending until --learn-every)");
    impl_->trace.clear();
}

} // namespace rapport::service

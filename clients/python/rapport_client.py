"""A client of `rapport serve` (docs/openapi.json), on the Python standard library only."""

import http.client
import json
import urllib.parse


class RapportError(Exception):
    """An error answer of the service: HTTP status, message, and the body field concerned."""

    def __init__(self, status, message, path=None, body=None):
        super().__init__(f"{status}: {message}" + (f" ({path})" if path else ""))
        self.status, self.message, self.path, self.body = status, message, path, body


class Client:
    """One keep-alive connection to the service, reused for every request."""

    def __init__(self, url="http://127.0.0.1:8080", token=None, timeout=10.0):
        parts = urllib.parse.urlsplit(url)
        if parts.scheme != "http":
            raise ValueError(f"{url}: only http:// URLs are supported")
        self.host, self.port = parts.hostname, parts.port or 80
        self.token, self.timeout = token, timeout
        self.conn = None

    def close(self):
        if self.conn is not None:
            self.conn.close()
            self.conn = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def request(self, method, path, body=None, raw=None, headers=None):
        """Send one request; return (status, parsed JSON or text). Raise RapportError on >= 400."""
        data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
        hdrs = {"Accept": "application/json"}
        if data is not None:
            hdrs["Content-Type"] = "application/json"
        if self.token is not None:
            hdrs["Authorization"] = f"Bearer {self.token}"
        hdrs.update(headers or {})
        for attempt in (0, 1):
            if self.conn is None:
                self.conn = http.client.HTTPConnection(self.host, self.port, timeout=self.timeout)
            try:
                self.conn.request(method, path, body=data, headers=hdrs)
                resp = self.conn.getresponse()
                text = resp.read().decode("utf-8")
                break
            except (http.client.RemoteDisconnected, ConnectionResetError, BrokenPipeError):
                # The server closed the idle keep-alive connection: reconnect once.
                self.close()
                if attempt:
                    raise
        if resp.getheader("Connection", "").lower() == "close":
            self.close()
        ctype = resp.getheader("Content-Type", "")
        value = json.loads(text) if "json" in ctype and text else text
        if resp.status >= 400:
            err = value.get("error", {}) if isinstance(value, dict) else {}
            raise RapportError(resp.status, err.get("message", text), err.get("path"), value)
        return resp.status, value

    def health(self):
        """GET /healthz."""
        return self.request("GET", "/healthz")[1]

    def metrics(self):
        """GET /metrics: Prometheus text."""
        return self.request("GET", "/metrics")[1]

    def reload(self):
        """POST /v1/reload: re-read the rule files."""
        return self.request("POST", "/v1/reload")[1]

    def start(self, user, profile, context, trace=None, activity=None):
        """POST /v1/traces: start an interaction; returns {trace, activity, phases, next_phase}."""
        body = {"user": user, "profile": profile, "context": context}
        if trace is not None:
            body["trace"] = trace
        if activity is not None:
            body["activity"] = activity
        return self.request("POST", "/v1/traces", body)[1]

    def show(self, trace):
        """GET /v1/traces/{id}."""
        return self.request("GET", f"/v1/traces/{_q(trace)}")[1]

    def decide(self, trace, phase=None, exclude=None):
        """POST /v1/traces/{id}/decision."""
        body = {}
        if phase is not None:
            body["phase"] = phase
        if exclude is not None:
            body["exclude"] = list(exclude)
        return self.request("POST", f"/v1/traces/{_q(trace)}/decision", body)[1]

    def record(self, trace, obsels):
        """POST /v1/traces/{id}/obsels: one obsel (a dict) or a list of them, in order."""
        return self.request("POST", f"/v1/traces/{_q(trace)}/obsels", obsels)[1]

    def end(self, trace, wait=False):
        """POST /v1/traces/{id}/end: store the trace; wait=True answers after its learning step."""
        return self.request("POST", f"/v1/traces/{_q(trace)}/end", {"wait": bool(wait)})[1]


def _q(trace):
    return urllib.parse.quote(trace, safe="")

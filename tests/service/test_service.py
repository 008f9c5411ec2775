#!/usr/bin/env python3
"""The HTTP API of a real `rapport serve`, through clients/python/rapport_client.py.

python3 tests/service/test_service.py --rapport build/default/apps/rapport --examples examples
"""

import argparse
import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
import unittest
import http.client

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import (CONTEXT, HOUSE, PROFILE, RapportError, Server, rmtree, run,  # noqa: E402
                    tempdir, validate)

ARGS = None
SPEC = None


def answer_schema(path, method, status):
    resp = SPEC["paths"][path][method]["responses"][str(status)]
    return next(iter(resp["content"].values()))["schema"]


class Base(unittest.TestCase):
    extra = ["--max-body-bytes", "8192"]

    @classmethod
    def setUpClass(cls):
        cls.dir = tempdir()
        cls.server = Server(ARGS.rapport, ARGS.examples, cls.dir, cls.extra).start()
        cls.c = cls.server.client()

    @classmethod
    def tearDownClass(cls):
        cls.c.close()
        cls.server.stop(signal.SIGKILL)
        rmtree(cls.dir)

    def conforms(self, value, path, method, status):
        errors = validate(value, answer_schema(path, method, status), SPEC)
        self.assertEqual(errors, [], f"{method} {path} {status}: {value}")

    def error(self, status, fn, *a, path=None, spec=None):
        with self.assertRaises(RapportError) as cm:
            fn(*a)
        e = cm.exception
        self.assertEqual(e.status, status, e)
        self.assertEqual(e.body["error"]["status"], status)
        if path is not None:
            self.assertEqual(e.path, path, e)
        if spec:
            self.conforms(e.body, spec[0], spec[1], status)
        return e


class Validator(unittest.TestCase):
    def test_rejects_wrong_answers(self):
        decision = {"$ref": "#/components/schemas/Decision"}
        good = {"trace": "t", "phase": "room", "action": None, "probability": 1, "ties": [],
                "reward": 0, "value": 0.5, "rule": "r", "alternatives": [
                    {"action": "a", "reward": 0, "value": 0, "rule": "r"}]}
        self.assertEqual(validate(good, decision, SPEC), [])
        for bad in ({**good, "probability": 1.5}, {**good, "action": 3},
                    {k: v for k, v in good.items() if k != "rule"},
                    {**good, "alternatives": [{"action": "a"}]}, {**good, "ties": "x"}):
            self.assertNotEqual(validate(bad, decision, SPEC), [], bad)
        obsel = {"$ref": "#/components/schemas/Obsel"}
        self.assertNotEqual(validate({"kind": "robot", "x": 1}, obsel, SPEC), [])
        self.assertNotEqual(validate({"kind": "bot"}, obsel, SPEC), [])
        self.assertNotEqual(validate({"kind": "user", "answers": -1}, obsel, SPEC), [])
        self.assertNotEqual(validate({"status": "bad"}, answer_schema("/healthz", "get", 200),
                                     SPEC), [])
        body = SPEC["paths"]["/v1/traces/{id}/obsels"]["post"]["requestBody"]
        one_of = body["content"]["application/json"]["schema"]
        self.assertEqual(validate([{"kind": "env"}], one_of, SPEC), [])
        self.assertNotEqual(validate(7, one_of, SPEC), [])
        self.assertNotEqual(validate({"x": 1}, {"$ref": "#/components/nothing"}, SPEC), [])

    def test_spec_refs_resolve(self):
        """Every $ref of docs/openapi.json names something that exists."""
        bad = []

        def walk(node):
            if isinstance(node, dict):
                if "$ref" in node:
                    target = SPEC
                    for part in node["$ref"][2:].split("/"):
                        target = target.get(part) if isinstance(target, dict) else None
                    if target is None:
                        bad.append(node["$ref"])
                for v in node.values():
                    walk(v)
            elif isinstance(node, list):
                for v in node:
                    walk(v)
        walk(SPEC)
        self.assertEqual(bad, [])


class Endpoints(Base):
    def test_health_metrics_reload(self):
        self.conforms(self.c.health(), "/healthz", "get", 200)
        m = self.c.metrics()
        self.assertIsInstance(m, str)
        for name in ("rapport_decisions_total", "rapport_open_traces",
                     "rapport_learning_steps_total"):
            self.assertIn(name, m)
        self.conforms(self.c.reload(), "/v1/reload", "post", 200)

    def test_settings(self):
        s = self.c.request("GET", "/v1/settings")[1]
        self.conforms(s, "/v1/settings", "get", 200)
        self.assertEqual({k: s[k] for k in ("activity", "algorithm", "learning", "learn_every",
                                            "explore", "seed", "ties", "answer_window")},
                         {"activity": "video_projection", "algorithm": "generalised",
                          "learning": True, "learn_every": 1, "explore": "greedy", "seed": 1,
                          "ties": "first", "answer_window": 0})
        self.assertEqual(s["phases"][0], "room")

    def test_start_at(self):
        body = {"user": "eve", "profile": PROFILE, "context": CONTEXT, "trace": "at-1"}
        e = self.error(422, self.c.request, "POST", "/v1/traces", dict(body, at="yesterday"))
        self.assertIn("at: not an ISO 8601 time", e.body["error"]["message"])
        self.c.request("POST", "/v1/traces", dict(body, at="2024-01-01T00:00:00Z"))
        self.c.end("at-1", wait=True)
        out = run([ARGS.rapport, "kb", "export", "--kb", self.server.kb])
        stored = [json.loads(x) for x in out.stdout.splitlines() if '"trace":"at-1"' in x]
        self.assertEqual(stored[0]["obsels"][0]["at"], "2024-01-01T00:00:00Z")

    def test_one_interaction(self):
        s = self.c.start("ann", PROFILE, CONTEXT)
        self.conforms(s, "/v1/traces", "post", 201)
        t = s["trace"]
        self.assertEqual(s["next_phase"], "room")
        d = self.c.decide(t)
        self.conforms(d, "/v1/traces/{id}/decision", "post", 200)
        r = self.c.record(t, {"kind": "robot", "action": d["action"]})
        self.conforms(r, "/v1/traces/{id}/obsels", "post", 200)
        r = self.c.record(t, [{"kind": "user", "feedback": "no"},
                              {"kind": "env", "attrs": {"noise": "high"}}])
        self.conforms(r, "/v1/traces/{id}/obsels", "post", 200)
        self.assertEqual(r["recorded"], 2)
        d2 = self.c.decide(t)
        self.assertEqual(d2["phase"], "room")
        self.assertNotEqual(d2["action"], d["action"], "a refused action is excluded")
        d3 = self.c.decide(t, phase="genre", exclude=["propose_drama"])
        self.conforms(d3, "/v1/traces/{id}/decision", "post", 200)
        self.assertNotEqual(d3["action"], "propose_drama")
        sh = self.c.show(t)
        self.conforms(sh, "/v1/traces/{id}", "get", 200)
        self.assertEqual(sh["obsels"], r["obsels"])
        self.assertEqual(sh["context"]["noise"], "high")
        e = self.c.end(t, wait=True)
        self.conforms(e, "/v1/traces/{id}/end", "post", 200)
        self.assertEqual(e["learning"]["state"], "done")
        self.assertEqual(gauge(self.c.metrics(), "rapport_learning_backlog"), 0)
        self.error(404, self.c.show, t, spec=("/v1/traces/{id}", "get"))

    def test_400(self):
        t = self.c.start("bea", PROFILE, CONTEXT)["trace"]
        obs = ("/v1/traces/{id}/obsels", "post")
        self.error(400, self.c.record, t, {"kind": "robot", "action": 1}, path="action", spec=obs)
        e = self.error(400, self.c.start, "u", {"age": 3, "gender": "male"}, CONTEXT,
                       spec=("/v1/traces", "post"))
        self.assertEqual(e.path, "profile.age")
        with self.assertRaises(RapportError) as cm:
            self.c.request("POST", f"/v1/traces/{t}/decision", {"exclude": "x"})
        self.assertEqual((cm.exception.status, cm.exception.path), (400, "exclude"))
        with self.assertRaises(RapportError) as cm:
            self.c.request("POST", f"/v1/traces/{t}/end", {"wait": "yes"})
        self.assertEqual((cm.exception.status, cm.exception.path), (400, "wait"))
        with self.assertRaises(RapportError) as cm:
            self.c.request("POST", "/v1/traces", raw=b'{"user": "u",')
        self.assertEqual(cm.exception.status, 400)
        self.conforms(cm.exception.body, "/v1/traces", "post", 400)
        deep = {"kind": "env", "attrs": {}}
        for _ in range(20):
            deep = [deep]
        with self.assertRaises(RapportError) as cm:
            self.c.request("POST", f"/v1/traces/{t}/obsels", deep)
        self.assertEqual(cm.exception.status, 400)
        self.assertRegex(cm.exception.message, "deep|nest")
        with self.assertRaises(RapportError) as cm:
            self.c.request("POST", f"/v1/traces/{t}/obsels", {"kind": "env", "extra": 1})
        self.assertEqual(cm.exception.status, 400)
        self.c.end(t)

    def test_unknown_profile_value(self):
        # As in a trace file, null is the same as a value left out: stored unknown, decided for.
        s = self.c.start("ivy", {"age": "adult", "gender": None}, CONTEXT)
        self.conforms(s, "/v1/traces", "post", 201)
        d = self.c.decide(s["trace"])
        self.conforms(d, "/v1/traces/{id}/decision", "post", 200)
        self.assertIsNotNone(d["action"])
        self.c.end(s["trace"], wait=True)
        out = run([ARGS.rapport, "kb", "export", "--kb", self.server.kb])
        stored = [json.loads(x) for x in out.stdout.splitlines() if '"user":"ivy"' in x]
        self.assertEqual(stored[0]["profile"], {"age": "adult"})
        e = self.error(400, self.c.start, "u", {"age": None, "gender": 1}, CONTEXT,
                       spec=("/v1/traces", "post"))
        self.assertEqual(e.path, "profile.gender")

    def test_404_413_422(self):
        self.error(404, self.c.show, "no-such-trace")
        self.error(404, self.c.decide, "no-such-trace", spec=("/v1/traces/{id}/decision", "post"))
        self.error(404, self.c.request, "GET", "/v1/nothing")
        t = self.c.start("cid", PROFILE, CONTEXT)["trace"]
        self.error(413, self.c.record, t, [{"kind": "env", "attrs": {"noise": "low"}}] * 400,
                   spec=("/v1/traces/{id}/obsels", "post"))
        self.assertEqual(self.c.show(t)["obsels"], 1, "a refused body records nothing")
        self.error(422, self.c.record, t, {"kind": "robot", "action": "dance"},
                   spec=("/v1/traces/{id}/obsels", "post"))
        self.error(422, self.c.decide, t, "dessert", spec=("/v1/traces/{id}/decision", "post"))
        self.error(422, self.c.decide, t, None, ["dance"])
        self.error(422, self.c.start, "u", {"age": "elder", "gender": "male"}, CONTEXT,
                   spec=("/v1/traces", "post"))
        self.error(422, self.c.record, t, {"kind": "env", "attrs": {"noise": "deafening"}})
        e = self.error(422, self.c.record, t, [{"kind": "robot", "action": "move_kitchen"},
                                               {"kind": "user", "feedback": "maybe"}])
        self.assertEqual(e.body.get("recorded"), 1)
        self.c.end(t)


class NoBody(Base):
    def test_reload_without_content_length(self):
        conn = http.client.HTTPConnection("127.0.0.1", self.server.port, timeout=10)
        try:
            conn.putrequest("POST", "/v1/reload")
            conn.endheaders()
            resp = conn.getresponse()
            self.assertEqual((resp.status, json.loads(resp.read())), (200, {"reloaded": True}))
        finally:
            conn.close()


class Limits(unittest.TestCase):
    def test_503_401(self):
        d = tempdir()
        token = "s3cret-token-0123456789"
        with open(os.path.join(d, "token"), "w") as f:
            f.write(token + "\n")
        s = Server(ARGS.rapport, ARGS.examples, d,
                   ["--max-open-traces", "2", "--token-file", os.path.join(d, "token")])
        try:
            s.start()
            anon = s.client()
            self.assertEqual(anon.health(), {"status": "ok"})
            for fn in (anon.metrics, lambda: anon.start("u", PROFILE, CONTEXT)):
                with self.assertRaises(RapportError) as cm:
                    fn()
                self.assertEqual(cm.exception.status, 401)
            wrong = s.client(token="wrong-token-0123456789")
            with self.assertRaises(RapportError) as cm:
                wrong.reload()
            self.assertEqual(cm.exception.status, 401)
            c = s.client(token=token)
            a = c.start("u1", PROFILE, CONTEXT)["trace"]
            c.start("u2", PROFILE, CONTEXT)
            with self.assertRaises(RapportError) as cm:
                c.start("u3", PROFILE, CONTEXT)
            self.assertEqual(cm.exception.status, 503)
            c.end(a)
            c.start("u3", PROFILE, CONTEXT)
            for x in (anon, wrong, c):
                x.close()
        finally:
            s.stop(signal.SIGKILL)
            rmtree(d)

    def test_non_loopback_needs_token(self):
        d = tempdir()
        try:
            s = Server(ARGS.rapport, ARGS.examples, d)
            args = s.args()
            args[args.index("127.0.0.1:0")] = "0.0.0.0:0"
            r = run(args, timeout=20)
            self.assertEqual(r.returncode, 2, r.stderr)
            self.assertIn("token", r.stderr)
        finally:
            rmtree(d)

    def test_port_in_use(self):
        """A second server on the port of a running one is refused, instead of sharing the
        port (SO_REUSEPORT) and taking half the robots to its own knowledge base."""
        first, second = tempdir(), tempdir()
        s = Server(ARGS.rapport, ARGS.examples, first).start()
        try:
            args = Server(ARGS.rapport, ARGS.examples, second).args()
            args[args.index("127.0.0.1:0")] = f"127.0.0.1:{s.port}"
            r = run(args, timeout=20)
            self.assertNotEqual(r.returncode, 0, r.stderr)
            self.assertIn("in use", r.stderr)
        finally:
            s.stop(signal.SIGKILL)
            rmtree(first)
            rmtree(second)


class Storage(Base):
    def test_kb_equals_ingest(self):
        posted = [{"kind": "robot", "at": "2026-01-02T10:00:00Z", "subject": "emox",
                   "action": "move_kitchen"},
                  {"kind": "user", "at": "2026-01-02T10:00:03Z", "feedback": "no"},
                  {"kind": "env", "attrs": {"brightness": "high", "noise": "low"}},
                  {"kind": "robot", "action": "move_children_bedroom"},
                  {"kind": "user", "feedback": "yes", "subject": "dan"}]
        s = self.c.start("dan", PROFILE, CONTEXT, trace="kb-equal-1")
        self.c.record(s["trace"], posted)
        self.c.end(s["trace"], wait=True)
        out = run([ARGS.rapport, "kb", "export", "--kb", self.server.kb])
        self.assertEqual(out.returncode, 0, out.stderr)
        lines = [json.loads(x) for x in out.stdout.splitlines()]
        stored = [x for x in lines if x["trace"] == "kb-equal-1"]
        self.assertEqual(len(stored), 1)
        # The start's context is the first env obsel; its `at` is the server's clock.
        first = {"kind": "env", "attrs": dict(CONTEXT)}
        if "at" in stored[0]["obsels"][0]:
            first["at"] = stored[0]["obsels"][0]["at"]
        # An obsel posted without `at` gets the server's clock too: take that from the export.
        obsels = [first] + [dict(o) for o in posted]
        for mine, theirs in zip(obsels, stored[0]["obsels"]):
            if "at" not in mine and "at" in theirs:
                mine["at"] = theirs["at"]
        line = {"trace": "kb-equal-1", "user": "dan", "activity": "video_projection",
                "profile": PROFILE, "obsels": obsels}
        d = tempdir()
        try:
            path = os.path.join(d, "t.jsonl")
            with open(path, "w") as f:
                f.write(json.dumps(line) + "\n")
            kb = os.path.join(d, "fresh.db")
            r = run([ARGS.rapport, "ingest", "--kb", kb, "--domain", self.server.domain, path])
            self.assertEqual(r.returncode, 0, r.stderr)
            fresh = run([ARGS.rapport, "kb", "export", "--kb", kb]).stdout.strip()
            exported = [x for x in out.stdout.splitlines() if '"trace":"kb-equal-1"' in x][0]
            self.assertEqual(exported, fresh)
        finally:
            rmtree(d)

    def test_learned_file_rewritten(self):
        with open(self.server.learned) as f:
            before = f.read()
        t = self.c.start("eve", PROFILE, CONTEXT)["trace"]
        self.c.record(t, [{"kind": "robot", "action": "propose_film"},
                          {"kind": "user", "feedback": "no"}])
        e = self.c.end(t, wait=True)
        self.assertEqual(e["learning"]["state"], "done", e)
        with open(self.server.learned) as f:
            after = f.read()
        self.assertNotEqual(before, after)
        self.assertIn("propose_film", after)
        r = run([ARGS.rapport, "check", "--domain", self.server.domain, self.server.learned])
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)


class Reload(Base):
    def room(self):
        t = self.c.start("fay", PROFILE, CONTEXT)["trace"]
        a = self.c.decide(t)["action"]
        self.c.end(t)
        return a

    def write_house(self, text):
        with open(self.server.house + ".tmp", "w") as f:
            f.write(text)
        os.replace(self.server.house + ".tmp", self.server.house)

    def test_reload(self):
        self.write_house(HOUSE + "reward move_master_bedroom => 1\n")
        self.c.reload()
        self.assertEqual(self.room(), "move_master_bedroom")
        self.write_house(HOUSE + "reward no_such_action => 1\n")
        with self.assertRaises(RapportError) as cm:
            self.c.reload()
        self.assertEqual(cm.exception.status, 422)
        self.assertEqual(self.room(), "move_master_bedroom", "a broken file keeps the rules")


class PerUser(Base):
    room = Reload.room
    write_house = Reload.write_house

    def test_user_rules(self):
        self.write_house(HOUSE + "reward move_master_bedroom => 1\n"
                         "reward move_kitchen for user gus => 1\n"
                         "forbid move_master_bedroom for user gus\n")
        self.c.reload()
        self.assertEqual(self.room(), "move_master_bedroom", "fay: the group's rules")
        t = self.c.start("gus", PROFILE, CONTEXT)["trace"]
        d = self.c.decide(t)
        self.conforms(d, "/v1/traces/{id}/decision", "post", 200)
        self.assertEqual(d["action"], "move_kitchen", "gus: his own rules")
        self.assertEqual(d["rule"], "reward move_kitchen for user gus => +1")
        self.assertNotIn("move_master_bedroom", [a["action"] for a in d["alternatives"]])
        self.c.end(t)
        self.assertEqual(self.room(), "move_master_bedroom", "fay still gets the group's")


class Sighup(Reload):
    def test_sighup(self):
        self.write_house(HOUSE + "reward move_children_bedroom => 1\n")
        self.server.proc.send_signal(signal.SIGHUP)
        deadline = time.time() + 10
        while self.room() != "move_children_bedroom" and time.time() < deadline:
            time.sleep(0.05)
        self.assertEqual(self.room(), "move_children_bedroom")


class Shutdown(unittest.TestCase):
    def test_sigterm_in_flight(self):
        d = tempdir()
        s = Server(ARGS.rapport, ARGS.examples, d).start()
        results, failures = [], []

        def worker(i):
            c = s.client(timeout=20)
            try:
                t = c.start(f"w{i}", PROFILE, CONTEXT)["trace"]
                c.record(t, [{"kind": "robot", "action": "move_kitchen"},
                             {"kind": "user", "feedback": "no"}])
                ready.wait()
                results.append(c.end(t, wait=True))  # in flight while SIGTERM arrives
            except (http.client.IncompleteRead, http.client.BadStatusLine) as e:
                failures.append(repr(e))  # an answer cut short
            except (ConnectionError, RapportError) as e:
                failures.append(repr(e))
            finally:
                c.close()
        ready = threading.Event()
        threads = [threading.Thread(target=worker, args=(i,)) for i in range(4)]
        try:
            for th in threads:
                th.start()
            time.sleep(0.5)
            ready.set()
            time.sleep(0.05)
            code = s.stop(signal.SIGTERM)
            for th in threads:
                th.join(30)
            self.assertEqual(code, 0, s.stderr())
            self.assertEqual(failures, [])
            self.assertEqual(len(results), 4)
            out = run([ARGS.rapport, "kb", "export", "--kb", s.kb]).stdout
            self.assertEqual(len(out.splitlines()), 4)
        finally:
            s.stop(signal.SIGKILL)
            rmtree(d)


class Backlog(Base):
    def test_connections_queue_while_the_server_is_busy(self):
        """Robots that connect at once are queued by the kernel until the server accepts them:
        with the server stopped, 64 connections still complete their handshakes (cpp-httplib
        0.11 listens with a queue of 5, past which the kernel drops the handshake), and each is
        then answered."""
        pid, port = self.server.proc.pid, self.server.port
        socks = []
        os.kill(pid, signal.SIGSTOP)
        try:
            for _ in range(64):
                socks.append(socket.create_connection(("127.0.0.1", port), timeout=2))
        finally:
            os.kill(pid, signal.SIGCONT)
        try:
            for s in socks:
                s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
            for s in socks:
                s.settimeout(20)
                answer = b""
                while chunk := s.recv(4096):
                    answer += chunk
                self.assertTrue(answer.startswith(b"HTTP/1.1 200"), answer[:80])
        finally:
            for s in socks:
                s.close()


class ExampleRobot(Base):
    def test_runs_to_completion(self):
        robot = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "clients",
                             "python", "example_robot.py")
        r = run([sys.executable, robot, "--url", self.server.url, "--wait"], timeout=60)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("start: start_projecting -> yes", r.stdout)
        self.assertIn("learning done", r.stdout)


def gauge(metrics, name):
    """The value of an unlabelled metric in a Prometheus text page."""
    for line in metrics.splitlines():
        if line.startswith(name + " "):
            return float(line.split()[1])
    raise AssertionError(f"no metric {name} in:\n{metrics}")


class LearningInBackground(unittest.TestCase):
    def test_decisions_flow_while_learning(self):
        """A long learning step (a backlog of simulated traces) does not hold decisions up."""
        d = tempdir()
        server = Server(ARGS.rapport, ARGS.examples, d)
        try:
            video = os.path.join(ARGS.examples, "video_projection")
            r = run([ARGS.rapport, "simulate", "--domain", server.domain, "--users",
                     os.path.join(video, "users.rules"), "--algorithm", "generalised",
                     "--traces", "3000", "--kb", server.kb])
            self.assertEqual(r.returncode, 0, r.stderr)
            server.start()
            with server.client() as c:
                deciding = c.start("ann", PROFILE, CONTEXT)["trace"]
                ending = c.start("bob", PROFILE, CONTEXT)["trace"]
                self.assertEqual(c.end(ending)["learning"]["state"], "scheduled")
                # Decide until the step (the whole backlog) is done; some decisions must have
                # been answered while it ran, seen by the gauge read after each of them.
                during, deadline = 0, time.time() + 60
                while time.time() < deadline:
                    self.assertIsNotNone(c.decide(deciding)["action"])
                    m = c.metrics()
                    if gauge(m, "rapport_learning") == 1:
                        during += 1
                    elif gauge(m, "rapport_learning_steps_total") >= 1:
                        break
                self.assertGreaterEqual(gauge(m, "rapport_learning_steps_total"), 1)
                self.assertEqual(gauge(m, "rapport_learning_failures_total"), 0)
                self.assertGreater(during, 0, "no decision was answered during the learning step")
        finally:
            server.stop(signal.SIGKILL)
            rmtree(d)


class Integrity(Base):
    def test_kb_integrity(self):
        t = self.c.start("gil", PROFILE, CONTEXT)["trace"]
        self.c.end(t)
        db = sqlite3.connect(f"file:{self.server.kb}?mode=ro", uri=True)
        self.assertEqual(db.execute("PRAGMA integrity_check").fetchone()[0], "ok")
        db.close()


def main():
    global ARGS, SPEC
    ap = argparse.ArgumentParser()
    ap.add_argument("--rapport", required=True)
    ap.add_argument("--examples", required=True)
    ap.add_argument("--openapi", default=os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                       "..", "..", "docs", "openapi.json"))
    ARGS, rest = ap.parse_known_args()
    ARGS.rapport = os.path.abspath(ARGS.rapport)
    ARGS.examples = os.path.abspath(ARGS.examples)
    with open(ARGS.openapi) as f:
        SPEC = json.load(f)
    unittest.main(argv=[sys.argv[0]] + rest, verbosity=2)


if __name__ == "__main__":
    main()

"""`rapport simulate --via`: a real `rapport serve` driven over HTTP writes the same CSV, byte for
byte, as the in-process simulation with the same seed and options, and its knowledge base then
exports exactly as `simulate --kb` writes one. Mismatched settings, a wrong URL, an unreachable
server and a server that dies mid-run are refused with a clear message and exit code."""

import argparse
import filecmp
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request

ap = argparse.ArgumentParser()
ap.add_argument("--rapport", required=True)
ap.add_argument("--examples", required=True)
args = ap.parse_args()
DOMAIN = os.path.join(args.examples, "video_projection", "video.domain")
USERS = os.path.join(args.examples, "video_projection", "users.rules")
failures = []


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what)
    if not ok:
        failures.append(what)


def run(argv, timeout=120):
    return subprocess.run([args.rapport] + argv, capture_output=True, text=True, timeout=timeout)


class Serve:
    """`rapport serve` on a free port, with a new knowledge base and learned rule file."""

    def __init__(self, workdir, flags):
        os.makedirs(workdir)
        self.dir = workdir
        self.kb = os.path.join(workdir, "served.db")
        self.errpath = os.path.join(workdir, "serve.err")
        self.err = open(self.errpath, "w")
        self.proc = subprocess.Popen(
            [args.rapport, "serve", "--kb", self.kb, "--domain", DOMAIN, "--learned",
             os.path.join(workdir, "learned.rules"), "--listen", "127.0.0.1:0"] + flags,
            stdout=subprocess.DEVNULL, stderr=self.err)
        deadline = time.time() + 15
        while time.time() < deadline:
            with open(self.errpath) as f:
                m = re.search(r"serve: listening on (http://[^/ ]+)/ \(", f.read())
            if m:
                self.url = m.group(1)
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.02)
        self.stop()
        raise RuntimeError("serve did not listen: " + open(self.errpath).read())

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.err.close()
        return self.proc.returncode


def export(kb):
    r = run(["kb", "export", "--kb", kb])
    assert r.returncode == 0, r.stderr
    return r.stdout


def same_run(tmp, name, serve_flags, sim_flags, traces):
    """One configuration: in process with --kb, then via a fresh server; CSVs and KBs equal."""
    work = os.path.join(tmp, name)
    server = Serve(work, serve_flags)
    try:
        common = ["simulate", "--domain", DOMAIN, "--users", USERS, "--traces",
                  str(traces)] + sim_flags
        local_csv, via_csv = os.path.join(work, "local.csv"), os.path.join(work, "via.csv")
        local_kb = os.path.join(work, "local.db")
        started = time.time()
        local = run(common + ["--csv", local_csv, "--kb", local_kb])
        local_s = time.time() - started
        check(local.returncode == 0, f"{name}: in process exits 0 ({local.stderr.strip()})")
        started = time.time()
        via = run(common + ["--csv", via_csv, "--via", server.url + "/"])
        via_s = time.time() - started
        check(via.returncode == 0, f"{name}: --via exits 0 ({via.stderr.strip()})")
        print(f"     {name}: in process {local_s:.2f} s, via HTTP {via_s:.2f} s")
        check(os.path.getsize(local_csv) > 100, f"{name}: the CSV has rows")
        same = subprocess.run(["cmp", local_csv, via_csv]).returncode == 0
        check(same, f"{name}: cmp of the two CSVs")
        if not same:
            print(open(local_csv).read(), open(via_csv).read())
        # The block lines of the printed table too (the report after them says where it learned).
        table = lambda out: out.split("\n\n")[1] if "\n\n" in out else out
        check(table(local.stdout) == table(via.stdout), f"{name}: the printed tables are equal")
    finally:
        code = server.stop()
    check(code == 0, f"{name}: serve stops on SIGTERM with exit 0")
    a, b = export(local_kb), export(server.kb)
    check(a.count("\n") == traces and a == b,
          f"{name}: `kb export` of the server's knowledge base equals simulate --kb's")
    if a != b:
        for x, y in zip(a.splitlines(), b.splitlines()):
            if x != y:
                print("     local: " + x[:300] + "\n     via:   " + y[:300])
                break


def refused(tmp):
    work = os.path.join(tmp, "refusals")
    server = Serve(work, ["--algorithm", "generalised", "--ties", "random", "--seed", "3"])
    try:
        common = ["simulate", "--domain", DOMAIN, "--users", USERS, "--traces", "10", "--block",
                  "5"]
        r = run(common + ["--algorithm", "generalised", "--seed", "4", "--via", server.url])
        check(r.returncode == 2 and "--seed is 3" in r.stderr and "--seed is 4" in r.stderr,
              "a different seed is refused, naming both (exit 2): " + r.stderr.strip())
        r = run(common + ["--algorithm", "robust", "--seed", "3", "--replan-every", "2",
                          "--explore", "epsilon:0.1", "--via", server.url])
        check(r.returncode == 2 and "learns with generalised" in r.stderr and "robust" in r.stderr
              and "every 1 traces" in r.stderr and "re-plans every 2" in r.stderr
              and "epsilon:0.1" in r.stderr,
              "algorithm, learn-every and explore differences are all named (exit 2)")
        r = run(common + ["--algorithm", "oracle", "--seed", "3", "--via", server.url])
        check(r.returncode == 2 and "oracle" in r.stderr, "--algorithm oracle is refused (exit 2)")
        r = run(common + ["--seed", "3", "--via", server.url])
        check(r.returncode == 2 and "(the default)" in r.stderr,
              "the default --algorithm all is refused (exit 2)")
        for extra in (["--kb", os.path.join(work, "x.db")], ["--rules-out", work],
                      ["--seeds", "2"], ["--learn-dynamics"]):
            r = run(common + ["--algorithm", "generalised", "--seed", "3", "--via", server.url]
                    + extra)
            check(r.returncode == 2 and "cannot go with --via" in r.stderr,
                  f"{extra[0]} with --via is refused (exit 2)")
        r = run(common + ["--algorithm", "generalised", "--seed", "3", "--via",
                          "https://" + server.url[len("http://"):]])
        check(r.returncode == 2 and "http://HOST:PORT" in r.stderr,
              "an https URL is refused (exit 2): " + r.stderr.strip())
        # Nothing was started by the refusals: the server still holds no trace.
        r = run(common + ["--algorithm", "generalised", "--seed", "3", "--via", server.url,
                          "--csv", os.path.join(work, "ok.csv")])
        check(r.returncode == 0, "matching settings run (exit 0): " + r.stderr.strip())
        r = run(common + ["--algorithm", "generalised", "--seed", "3", "--via", server.url])
        check(r.returncode == 2 and "holds 10 traces" in r.stderr,
              "a server whose knowledge base holds traces is refused (exit 2)")
    finally:
        server.stop()
    r = run(["simulate", "--domain", DOMAIN, "--users", USERS, "--algorithm", "generalised",
             "--via", server.url])
    check(r.returncode == 3 and "is `rapport serve` running there?" in r.stderr,
          "an unreachable server: exit 3 with a message: " + r.stderr.strip())
    # A server that dies mid-run.
    server = Serve(os.path.join(tmp, "dies"), ["--algorithm", "direct", "--ties", "random"])
    sim = subprocess.Popen([args.rapport, "simulate", "--domain", DOMAIN, "--users", USERS,
                            "--algorithm", "direct", "--traces", "100000", "--via", server.url],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    # Killed once the run is under way (a trace stored), however slow the build (sanitizers).
    deadline = time.time() + 60
    while time.time() < deadline and sim.poll() is None:
        try:
            with urllib.request.urlopen(server.url + "/v1/settings", timeout=5) as answer:
                if json.load(answer)["traces"] > 0:
                    break
        except OSError:
            pass
        time.sleep(0.05)
    server.proc.kill()
    server.proc.wait()
    server.err.close()
    try:
        _, err = sim.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        sim.kill()
        _, err = sim.communicate()
    check(sim.returncode == 3 and "rapport: error: POST http://" in err,
          "a server killed mid-run: exit 3 with a message: " + err.strip()[-300:])


# In memory when the machine has it: each learning step syncs its rule file, and a disk shared
# with builds would make the test's time the disk's.
shm = "/dev/shm" if os.access("/dev/shm", os.W_OK) else None
tmp = tempfile.mkdtemp(prefix="rapport-via-", dir=shm)
try:
    same_run(tmp, "generalised-greedy",
             ["--algorithm", "generalised", "--ties", "random", "--seed", "7"],
             ["--algorithm", "generalised", "--seed", "7", "--block", "40", "--noise", "0.05"],
             120)
    same_run(tmp, "robust-thompson",
             ["--algorithm", "robust", "--ties", "random", "--seed", "11", "--explore",
              "thompson", "--learn-every", "3"],
             ["--algorithm", "robust", "--seed", "11", "--block", "30", "--explore", "thompson",
              "--replan-every", "3"],
             60)
    same_run(tmp, "direct-epsilon",
             ["--algorithm", "direct", "--ties", "random", "--seed", "5", "--explore",
              "epsilon:0.2", "--learn-every", "4"],
             ["--algorithm", "direct", "--seed", "5", "--block", "50", "--explore", "epsilon:0.2",
              "--replan-every", "4"],
             100)
    refused(tmp)
finally:
    shutil.rmtree(tmp, ignore_errors=True)
print(f"{len(failures)} failure(s)")
sys.exit(1 if failures else 0)

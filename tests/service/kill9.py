#!/usr/bin/env python3
"""kill -9 of `rapport serve` under load: what was acknowledged survives, the KB stays sound.

python3 tests/service/kill9.py --rapport build/default/apps/rapport --examples examples [--runs N]
"""

import argparse
import json
import os
import random
import signal
import sqlite3
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import CONTEXT, PROFILE, RapportError, Server, rmtree, run, tempdir  # noqa: E402

ACTIONS = ["move_kitchen", "propose_film", "set_volume_low", "start_projecting"]


def drive(server, worker, run_no, seed, stop, acked, ended, lock):
    """Start traces, record obsels, end some, until stop; note what was acknowledged."""
    rng = random.Random(seed)
    c = server.client(timeout=5)
    n = 0
    try:
        while not stop.is_set():
            trace = f"r{run_no}-w{worker}-{n}"
            n += 1
            c.start(f"u{worker}", PROFILE, CONTEXT, trace=trace)
            with lock:
                acked[trace] = 1  # the start's context obsel
            for _ in range(rng.randint(1, 4)):
                batch = [{"kind": "robot", "action": rng.choice(ACTIONS)},
                         {"kind": "user", "feedback": rng.choice(["yes", "no"])}]
                r = c.record(trace, batch if rng.random() < 0.5 else batch[0])
                with lock:
                    acked[trace] = r["obsels"]
                if stop.is_set():
                    return
            if rng.random() < 0.5:
                c.end(trace, wait=rng.random() < 0.2)
                with lock:
                    ended.add(trace)
    except (OSError, RapportError, Exception):
        return  # the server was killed
    finally:
        c.close()


def one_run(args, run_no, rng, failures):
    d = tempdir()
    try:
        s = Server(args.rapport, args.examples, d, ["--learn-every", "3"]).start()
        acked, ended, lock, stop = {}, set(), threading.Lock(), threading.Event()
        threads = [threading.Thread(target=drive, args=(s, i, run_no, rng.random(), stop, acked,
                                                        ended, lock)) for i in range(4)]
        for t in threads:
            t.start()
        time.sleep(rng.uniform(0.05, 0.6))
        with lock:  # what counts as acknowledged is fixed at the kill
            os.kill(s.proc.pid, signal.SIGKILL)
            acked, ended = dict(acked), set(ended)
        s.proc.wait()
        stop.set()
        for t in threads:
            t.join(10)

        def fail(msg):
            failures.append(f"run {run_no}: {msg}")

        db = sqlite3.connect(f"file:{s.kb}?mode=ro", uri=True)
        check = db.execute("PRAGMA integrity_check").fetchone()[0]
        db.close()
        if check != "ok":
            fail(f"integrity_check: {check}")
        for f in (s.house, s.learned):
            r = run([args.rapport, "check", "--domain", s.domain, f])
            if r.returncode != 0:
                fail(f"rapport check {os.path.basename(f)}: {r.stdout}{r.stderr}")
        s.start()
        try:
            out = run([args.rapport, "kb", "export", "--kb", s.kb])
            stored = {json.loads(x)["trace"] for x in out.stdout.splitlines()}
            for t in sorted(ended - stored):
                fail(f"ended trace {t} (acknowledged) is not in kb export")
            c = s.client(timeout=10)
            resumed = 0
            for t, count in sorted(acked.items()):
                if t in ended or t in stored:
                    continue
                try:
                    shown = c.show(t)
                    if shown["obsels"] < count:
                        fail(f"{t}: {shown['obsels']} obsels after restart, {count} acknowledged")
                    c.record(t, {"kind": "robot", "action": "start_projecting"})
                    c.end(t)
                    resumed += 1
                except RapportError as e:
                    fail(f"{t} ({count} obsels acknowledged) after restart: {e}")
            c.close()
        finally:
            s.stop(signal.SIGKILL)
        return len(acked), len(ended), resumed
    finally:
        rmtree(d)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rapport", required=True)
    ap.add_argument("--examples", required=True)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--seed", type=int, default=20)
    args = ap.parse_args()
    args.rapport, args.examples = os.path.abspath(args.rapport), os.path.abspath(args.examples)
    rng = random.Random(args.seed)
    failures = []
    for run_no in range(args.runs):
        before = len(failures)
        traces, ends, resumed = one_run(args, run_no, rng, failures)
        print(f"run {run_no}: {traces} traces acknowledged, {ends} ended, {resumed} resumed, "
              f"{len(failures) - before} failures", flush=True)
    for f in failures[:50]:
        print("FAIL", f)
    print(f"{len(failures)} failures in {args.runs} runs")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())

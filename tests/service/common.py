"""Shared by the service tests: start and stop a real `rapport serve`, a JSON-Schema subset."""

import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "clients", "python"))
from rapport_client import Client, RapportError  # noqa: E402,F401

HOUSE = "rules for video_projection\n"
LEARNED = "rules for video_projection\nlearned by generalised\n"
PROFILE = {"age": "child", "gender": "female"}
CONTEXT = {"noise": "low", "daytime": "evening", "brightness": "low"}


class Server:
    """A `rapport serve` on a free loopback port, in a directory of its own."""

    def __init__(self, rapport, examples, workdir, extra=(), house=HOUSE, kb="kb.db"):
        self.rapport, self.dir = rapport, workdir
        self.domain = os.path.join(examples, "video_projection", "video.domain")
        self.kb = os.path.join(workdir, kb)
        self.house = os.path.join(workdir, "house.rules")
        self.learned = os.path.join(workdir, "learned.rules")
        if not os.path.exists(self.house):
            with open(self.house, "w") as f:
                f.write(house)
        if not os.path.exists(self.learned):
            with open(self.learned, "w") as f:
                f.write(LEARNED)
        self.extra = list(extra)
        self.proc = None

    def args(self):
        return [self.rapport, "serve", "--kb", self.kb, "--domain", self.domain, "--rules",
                self.house, self.learned, "--listen", "127.0.0.1:0"] + self.extra

    def start(self, timeout=15):
        self.errpath = os.path.join(self.dir, "serve.err")
        self.err = open(self.errpath, "w")
        self.proc = subprocess.Popen(self.args(), stderr=self.err, stdout=subprocess.DEVNULL)
        deadline = time.time() + timeout
        while time.time() < deadline:
            with open(self.errpath) as f:
                m = re.search(r"serve: listening on http://127\.0\.0\.1:(\d+)/", f.read())
            if m:
                self.port = int(m.group(1))
                self.url = f"http://127.0.0.1:{self.port}"
                return self
            if self.proc.poll() is not None:
                raise RuntimeError(f"serve exited {self.proc.returncode}: {self.stderr()}")
            time.sleep(0.02)
        raise RuntimeError("serve did not listen: " + self.stderr())

    def stderr(self):
        with open(self.errpath) as f:
            return f.read()

    def client(self, **kw):
        return Client(self.url, **kw)

    def stop(self, sig=signal.SIGTERM, timeout=20):
        """Send sig; return the exit code (kill -9 when it does not exit in time)."""
        if self.proc is None or self.proc.poll() is not None:
            if self.proc is not None:
                self.err.close()
            return None if self.proc is None else self.proc.returncode
        self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            return "timeout"
        finally:
            self.err.close()


def run(args, **kw):
    return subprocess.run(args, capture_output=True, text=True, **kw)


def tempdir():
    return tempfile.mkdtemp(prefix="rapport-service-")


def rmtree(d):
    shutil.rmtree(d, ignore_errors=True)


# --- A JSON-Schema validator for the subset docs/openapi.json uses ---

TYPES = {
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
    "string": lambda v: isinstance(v, str),
    "boolean": lambda v: isinstance(v, bool),
    "null": lambda v: v is None,
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
}


def validate(value, schema, root, where="$"):
    """Return a list of mismatches of value against schema (refs resolved in root)."""
    errors = []
    if "$ref" in schema:
        ref = schema["$ref"]
        if not ref.startswith("#/"):
            return [f"{where}: unsupported $ref {ref}"]
        target = root
        for part in ref[2:].split("/"):
            if part not in target:
                return [f"{where}: dangling $ref {ref}"]
            target = target[part]
        errors += validate(value, target, root, where)
    if "type" in schema:
        types = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
        if not any(TYPES[t](value) for t in types):
            return errors + [f"{where}: expected {'/'.join(types)}, found {value!r}"]
    if "const" in schema and value != schema["const"]:
        errors.append(f"{where}: expected {schema['const']!r}, found {value!r}")
    if "enum" in schema and value not in schema["enum"]:
        errors.append(f"{where}: {value!r} not in {schema['enum']}")
    if TYPES["number"](value):
        if "minimum" in schema and value < schema["minimum"]:
            errors.append(f"{where}: {value} < {schema['minimum']}")
        if "maximum" in schema and value > schema["maximum"]:
            errors.append(f"{where}: {value} > {schema['maximum']}")
    if "oneOf" in schema:
        matching = [s for s in schema["oneOf"] if not validate(value, s, root, where)]
        if len(matching) != 1:
            errors.append(f"{where}: matches {len(matching)} of oneOf, not 1")
    if isinstance(value, dict):
        for key in schema.get("required", []):
            if key not in value:
                errors.append(f"{where}: missing {key}")
        props = schema.get("properties", {})
        extra = schema.get("additionalProperties", True)
        for key, v in value.items():
            if key in props:
                errors += validate(v, props[key], root, f"{where}.{key}")
            elif extra is False:
                errors.append(f"{where}: unexpected {key}")
            elif isinstance(extra, dict):
                errors += validate(v, extra, root, f"{where}.{key}")
    if isinstance(value, list) and "items" in schema:
        for i, v in enumerate(value):
            errors += validate(v, schema["items"], root, f"{where}[{i}]")
    return errors

"""Helpers of the host-tool tests: run `stilldeck` as a user does (its own
process, a clean environment), start `stilldeck-emu serve`, and the JSON
schemas of docs/host-tool.md."""
import json
import os
import random
import re
import subprocess
import sys
import tempfile
import time

PY = sys.executable
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DOC = os.path.join(ROOT, "docs", "host-tool.md")
HOME = tempfile.mkdtemp(prefix="stilldeck-test-home-")     # no ~/.canrc, no ~/.config/stilldeck.ini


def clean_env(home, **extra):
    """The environment with no python-can or stilldeck configuration of the
    developer's leaking in: CAN_* and STILLDECK_* removed, HOME set."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("CAN_", "STILLDECK_"))}
    env["HOME"] = str(home)
    env.update({k: str(v) for k, v in extra.items()})
    return env


def sd(*args, port=None, timeout=180, check=None, env=None, cwd=None, schema=None):
    """Run stilldeck; ``port``: -i udp_multicast --port PORT in front. With
    ``schema`` (a docs/host-tool.md schema name) every stdout line is
    validated against it (an error object against the error schema)."""
    cmd = [PY, "-m", "stilldeck.cli"]
    if port is not None:
        cmd += ["-i", "udp_multicast", "--port", str(port)]
        if "--timeout" not in args:
            cmd += ["--timeout", "2"]    # the emulator runs in real time on a shared, loaded machine
    p = subprocess.run(cmd + [str(a) for a in args], capture_output=True, text=True, timeout=timeout,
                       cwd=cwd or ROOT, env=env if env is not None else clean_env(HOME))
    if check is not None:
        assert p.returncode == check, (args, p.returncode, p.stdout, p.stderr)
    if schema is not None:
        for line in p.stdout.splitlines():
            # a failed command prints an error object, or (compensate) its summary
            # with the error in it (docs/host-tool.md)
            is_error = p.returncode != 0 and "interrupted" not in line and set(json.loads(line)) == {"error"}
            validate(line, "error" if is_error else schema)
    return p


_SCHEMAS = None


def schemas() -> dict:
    """name -> schema, from the ```json blocks after <!-- schema: NAME --> in docs/host-tool.md."""
    global _SCHEMAS
    if _SCHEMAS is None:
        with open(DOC, encoding="utf-8") as f:
            text = f.read()
        found = re.findall(r"<!-- schema: ([a-z-]+) -->\s*```json\n(.*?)\n```", text, re.S)
        _SCHEMAS = {name: json.loads(body) for name, body in found}
    return _SCHEMAS


def validate(line_or_obj, name):
    import jsonschema
    obj = json.loads(line_or_obj) if isinstance(line_or_obj, str) else line_or_obj
    schema = schemas()[name]
    jsonschema.Draft202012Validator(schema).validate(obj)
    return obj


def free_port(lo=44000, span=4000):
    return lo + random.randrange(span)


class Served:
    """stilldeck-emu serve over udp_multicast on a port of its own, ready
    when node ``nodes[0]`` answers an SDO (not after a fixed sleep: the
    machine may be loaded). ``duration`` is a backstop only: stop() ends it."""

    def __init__(self, nodes="1", scenario="irregular", duration=1800, home=HOME, extra=(), plant="ideal"):
        # plant: the host tool's tests drive legs that need no homing (ideal plant, pinned);
        # plant=None serves the default (non-ideal) plant; "--plant" in extra wins
        self.port = free_port()
        self.home = home
        if plant and "--plant" not in extra:
            extra = ("--plant", plant, *extra)
        self.proc = subprocess.Popen(
            [PY, "-m", "stilldeck_emu.cli", "serve", "-i", "udp_multicast", "--port", str(self.port),
             "--nodes", nodes, "--duration", str(duration), "--quiet", "--scenario", scenario, *extra],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        first = nodes.split(",")[0].split("-")[0]
        deadline = time.monotonic() + 60
        while True:
            if self.proc.poll() is not None:
                raise RuntimeError("serve died: " + self.proc.stderr.read())
            if sd("--timeout", "0.3", "sdo", "read", first, "0x1000", port=self.port,
                  env=clean_env(home)).returncode == 0:
                break
            if time.monotonic() > deadline:
                self.proc.kill()
                raise RuntimeError("serve did not answer within 60 s")
            time.sleep(0.2)

    def stop(self):
        self.proc.terminate()
        out, err = self.proc.communicate(timeout=30)
        return self.proc.returncode, out, err

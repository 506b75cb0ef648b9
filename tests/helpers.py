"""Small helpers shared by the tests."""

from __future__ import annotations

import asyncio
import json
import signal
import socket
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
ASD_FIXTURE = ROOT / "tests" / "data" / "light_asd_reference.npz"
ASD_CASES = ("rand25", "rand50", "rand13", "real25", "real50")   # the fixture's cases

# How long a test waits for something that must happen, at the most. Waiting returns as soon
# as it holds, so this costs nothing when things work; it is generous because the tests run
# on machines several times slower than a developer's, and shared (a fixed sleep that is
# long enough here is too short there).
PATIENCE_S = 120.0

T = TypeVar("T")


def free_port() -> int:
    """A TCP port on loopback that nothing listens on (now)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _poll(pred: Callable[[], T], timeout: float, what: str):
    """Yield until `pred()` is truthy, then return its value; AssertionError after `timeout` s."""
    deadline = time.monotonic() + timeout
    while not (v := pred()):
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} did not hold within {timeout:g} s")
        yield
    return v


def wait_until(pred: Callable[[], T], timeout: float = PATIENCE_S, step: float = 0.05,
               what: str = "the condition") -> T:
    """Poll `pred()` until it is truthy and return its value; AssertionError after `timeout` s."""
    polls = _poll(pred, timeout, what)
    try:
        while True:
            next(polls)
            time.sleep(step)
    except StopIteration as done:
        return done.value


async def until(pred: Callable[[], T], timeout: float = PATIENCE_S, step: float = 0.01,
                what: str = "the condition") -> T:
    """`wait_until` inside an event loop (sleeping on the loop, so it keeps running)."""
    polls = _poll(pred, timeout, what)
    try:
        while True:
            next(polls)
            await asyncio.sleep(step)
    except StopIteration as done:
        return done.value


def healthy(h: dict) -> bool:
    """The daemon is ok, or degraded only because this machine scores slower than the interval
    asks ("the CPU cannot keep up": a real-time run on a loaded machine); nothing else wrong."""
    return all(r.startswith("scoring: ") and r.endswith("the CPU cannot keep up") for r in h.get("reasons", []))


def wait_health(sock: Path | str, proc: subprocess.Popen, pred: Callable[[dict], object],
                timeout: float = PATIENCE_S, step: float = 0.1) -> dict:
    """Query the daemon's health socket until `pred(reply)` holds and return that reply; the
    daemon must stay up meanwhile. AssertionError (with the last reply) after `timeout` s."""
    from gazed.health.client import NoAnswer, query

    last: dict = {}

    def answered():
        nonlocal last
        assert proc.poll() is None, "the daemon exited early"
        try:
            last = query(str(sock), timeout_s=2.0)
        except NoAnswer:
            return None
        return last if pred(last) else None

    try:
        return wait_until(answered, timeout=timeout, step=step, what="the health reply")
    except AssertionError as err:
        if "exited early" in str(err):
            raise
        raise AssertionError(f"health never matched within {timeout:g} s: {last}") from None


def write_toml(path: Path, sections: dict[str, dict]) -> Path:
    """Write `{section: {key: value}}` as a TOML file (values as JSON literals,
    which TOML reads alike for strings, numbers, booleans and lists)."""
    lines = []
    for sec, kv in sections.items():
        lines.append(f"[{sec}]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in kv.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def raw_request(path, payload: bytes, shut: bool = True) -> dict:
    """Send raw bytes to a health socket and read its JSON reply (the tests of
    malformed and oversized requests; `shut=False` keeps the write side open)."""
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(30)
    s.connect(str(path))
    try:
        s.sendall(payload)
        if shut:
            s.shutdown(socket.SHUT_WR)
    except OSError:
        pass
    data = b""
    while True:
        try:
            b = s.recv(65536)
        except ConnectionResetError:
            break
        if not b:
            break
        data += b
    s.close()
    return json.loads(data)


def sigterm(proc: subprocess.Popen, timeout: float = PATIENCE_S, sig: int = signal.SIGTERM) -> tuple[int, float]:
    """SIGTERM (or `sig`) a daemon and wait: (exit status, seconds it took; the tests say how
    long it may take, `timeout` only ends a hang)."""
    t0 = time.monotonic()
    proc.send_signal(sig)
    rc = proc.wait(timeout=timeout)
    return rc, time.monotonic() - t0


# ---- the operator console (tests/test_web_*.py) -------------------------------------------------

def start_gazed(args: list[str], tmp: Path) -> subprocess.Popen:
    """`python -m gazed ARGS` in `tmp`, its stdout/stderr into tmp/stdout.txt and tmp/stderr.txt."""
    import os
    import sys

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    for k in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID", "GAZED_CONFIG"):
        env.pop(k, None)
    return subprocess.Popen([sys.executable, "-m", "gazed", *args], cwd=tmp, env=env,
                            stdout=open(tmp / "stdout.txt", "w"), stderr=open(tmp / "stderr.txt", "w"))


def console_address(tmp: Path, proc: subprocess.Popen) -> tuple[str, str]:
    """(the page's URL, the token) from the console's one line on stderr, once it is printed."""
    import re

    def found():
        assert proc.poll() is None, f"gazed exited early: {(tmp / 'stderr.txt').read_text()[-2000:]}"
        return re.search(r"console: (http://\S+/)#token=(\S+)", (tmp / "stderr.txt").read_text())

    m = wait_until(found, what="the console's address on stderr")
    return m.group(1), m.group(2)


def http(method: str, url: str, body: bytes | None = None, headers: dict | None = None) -> tuple[int, dict]:
    """One real HTTP request: (status, the JSON reply, {} if it is not JSON)."""
    import urllib.error
    import urllib.request

    req = urllib.request.Request(url, data=body, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            status, data = r.status, r.read()
    except urllib.error.HTTPError as err:
        status, data = err.code, err.read()
    try:
        return status, json.loads(data)
    except ValueError:
        return status, {}


def read_jsonl(path: Path) -> list[dict]:
    """A --record file's complete lines."""
    lines = path.read_text().splitlines() if path.exists() else []
    out = []
    for line in lines:
        try:
            out.append(json.loads(line))
        except ValueError:
            pass                   # a line being written
    return out


# ---- simulated time (gazed sim) ------------------------------------------------------------------
# The cost profiles the behaviour tests charge the scorer's work at (`gazed bench asd --write-cost`):
# a run on a profile decides the same on every machine, at any load (tests/data/cost/README.md).
COSTS = ROOT / "tests" / "data" / "cost"
SLOW_CPU = COSTS / "epyc_zen3.json"
#: the suite's shared `[asd] embedding_cache` (conftest makes one folder per run for all its workers):
#: runs over pictures another test already scored (a static camera's scene under another policy,
#: a clip's frames with other audio) read the visual encoder's results; exact, and the decisions
#: are the cost profile's either way
EMBEDDINGS_ENV = "GAZED_TEST_EMBEDDING_CACHE"


def shared_embeddings() -> str:
    """The suite's embedding cache folder ("" outside a pytest run that made one)."""
    import os

    return os.environ.get(EMBEDDINGS_ENV, "")


def cached(model):
    """`model` (an AsdModel) reading and filling the suite's embedding cache."""
    if shared_embeddings():
        model.use_cache(shared_embeddings())
    return model


def simulate(tmp: Path, *, room: Path | str | None = None, source: Path | str | None = None,
             sections: dict[str, dict] | None = None, cost: Path | None = SLOW_CPU, duration: float | None = None,
             at=(), name: str = "sim") -> list[dict]:
    """The whole daemon on simulated time, in this process (`gazed.sim.simulate`): its record's lines.
    `sections`: config sections over the defaults; `at`: (instant, fn(daemon)) to do during the run."""
    from gazed.config import load_config
    from gazed.sim import CostProfile, seeded
    from gazed.sim import simulate as run

    sections = dict(sections or {})
    # one onnxruntime thread: the suite runs three files on two cores, and two spinning intra-op
    # threads a file only contend (12 % slower, measured); the decisions are the profile's either way
    sections["asd"] = {"threads": 1, "embedding_cache": shared_embeddings(), **sections.get("asd", {})}
    cfg_path = write_toml(tmp / f"{name}.toml", sections)
    config = load_config(cfg_path)
    config = seeded(config)
    rec = tmp / f"{name}.jsonl"
    res = run(config, room=None if room is None else str(room), source=None if source is None else str(source),
              profile=None if cost is None else CostProfile.load(cost), record=str(rec), duration=duration, at=at)
    assert res.code == 0, res.summary
    return read_jsonl(rec)

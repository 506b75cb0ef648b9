"""Small helpers shared by the tests."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
ASD_FIXTURE = ROOT / "tests" / "data" / "light_asd_reference.npz"
ASD_CASES = ("rand25", "rand50", "rand13", "real25", "real50")   # the fixture's cases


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
    s.settimeout(5)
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


def sigterm(proc: subprocess.Popen, timeout: float = 10.0, sig: int = signal.SIGTERM) -> tuple[int, float]:
    """SIGTERM (or `sig`) a daemon and wait: (exit status, seconds it took)."""
    t0 = time.monotonic()
    proc.send_signal(sig)
    rc = proc.wait(timeout=timeout)
    return rc, time.monotonic() - t0

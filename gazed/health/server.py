"""A Unix socket that answers one JSON request with the daemon's health.

Created owner-only (0600, under a umask so there is no window where it is
wider). A request is one line, at most `MAX_REQUEST` bytes, read with a
timeout; anything else gets an error reply and the connection is closed, so
a bad client can never hold or disturb the daemon. Every connection is its
own task and the report is built from plain counters, never awaiting the
robot or the scorer.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import socket
import stat
from pathlib import Path
from typing import Any, Callable

from gazed.errors import GazedError

log = logging.getLogger("gazed.health")

MAX_REQUEST = 1024
MAX_SOCKET_PATH = 108          # sizeof(sockaddr_un.sun_path) on Linux, the NUL included
READ_TIMEOUT_S = 2.0


SYSTEM_DIR = Path("/run/gazed")


def resolve_socket(configured: str, create: bool = False) -> Path:
    """The socket path for `[health] socket` ("auto" or a path; see config.py).

    With `create` (the daemon), a per-user /tmp fallback directory is made 0700
    and refused if someone else owns it or can write to it.
    """
    if configured != "auto":
        return Path(configured)
    if SYSTEM_DIR.is_dir():
        return SYSTEM_DIR / "health.sock"
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    if xdg and Path(xdg).is_dir():
        return Path(xdg) / "gazed.sock"
    d = Path("/tmp") / f"gazed-{os.getuid()}"
    if create:
        with contextlib.suppress(FileExistsError):
            d.mkdir(mode=0o700)
        st = d.lstat()
        if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o077:
            raise GazedError(f"health socket: {d} is not a private directory of this user")
    return d / "health.sock"


def check_socket_path(path: str | os.PathLike) -> Path:
    """Fail early, with one line, when the socket cannot be created there."""
    p = Path(path)
    if len(os.fsencode(p)) >= MAX_SOCKET_PATH:
        raise GazedError(f"health socket {p}: path too long for a Unix socket "
                         f"({len(os.fsencode(p))} bytes, at most {MAX_SOCKET_PATH - 1})")
    if not p.parent.is_dir():
        raise GazedError(f"health socket {p}: directory {p.parent} does not exist")
    if not os.access(p.parent, os.W_OK | os.X_OK):
        raise GazedError(f"health socket {p}: directory {p.parent} is not writable")
    if p.exists() or p.is_symlink():
        if not stat.S_ISSOCK(p.lstat().st_mode):
            raise GazedError(f"health socket {p}: exists and is not a socket")
        if _answers(p):
            raise GazedError(f"health socket {p}: another gazed is running")
    return p


def _answers(p: Path) -> bool:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(0.5)
    try:
        s.connect(str(p))
        return True
    except OSError:
        return False
    finally:
        s.close()


class HealthServer:
    """Serves `report()` (a JSON-able dict) on a Unix socket."""

    def __init__(self, path: str | os.PathLike, report: Callable[[], dict[str, Any]]) -> None:
        self.path = Path(path)
        self.report = report
        self._server: asyncio.base_events.Server | None = None
        self.requests = 0
        self.bad_requests = 0
        self._clients: set[asyncio.Task] = set()      # connections being served

    async def start(self) -> None:
        p = check_socket_path(self.path)
        with contextlib.suppress(FileNotFoundError):
            p.unlink()              # a stale socket of a daemon that died
        old = os.umask(0o177)
        try:
            self._server = await asyncio.start_unix_server(self._handle, path=str(p), limit=MAX_REQUEST * 2)
        except OSError as err:
            raise GazedError(f"health socket {p}: cannot be created ({err.strerror or err})") from None
        finally:
            os.umask(old)
        os.chmod(p, 0o600)

    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        if task is not None:
            self._clients.add(task)
        try:
            reply = await self._answer(reader)
            writer.write((json.dumps(reply) + "\n").encode())
            await asyncio.wait_for(writer.drain(), READ_TIMEOUT_S)
        except asyncio.CancelledError:
            pass                      # the daemon is stopping (close()): drop the client quietly
        except Exception as err:  # a client that vanished: its problem, not ours
            log.debug("health client: %s", err)
        finally:
            writer.close()
            self._clients.discard(task)

    async def _answer(self, reader: asyncio.StreamReader) -> dict[str, Any]:
        self.requests += 1
        try:
            line = await asyncio.wait_for(reader.readuntil(b"\n"), READ_TIMEOUT_S)
        except asyncio.LimitOverrunError:
            return self._bad(f"request too long (at most {MAX_REQUEST} bytes)")
        except asyncio.IncompleteReadError as err:
            line = err.partial          # no newline before EOF: take what came
        except (asyncio.TimeoutError, TimeoutError):
            return self._bad("no request within 2 s")
        if len(line) > MAX_REQUEST:
            return self._bad(f"request too long (at most {MAX_REQUEST} bytes)")
        try:
            req = json.loads(line.decode("utf-8")) if line.strip() else {}
        except (UnicodeDecodeError, json.JSONDecodeError):
            return self._bad('malformed request: expected one JSON object such as {"get": "health"}')
        if not isinstance(req, dict) or req.get("get", "health") != "health":
            return self._bad('unknown request: only {"get": "health"} is served')
        return self.report()

    def _bad(self, why: str) -> dict[str, Any]:
        self.bad_requests += 1
        return {"error": why}

    async def close(self) -> None:
        """Stop listening, drop the clients still connected, remove the socket."""
        if self._server is not None:
            self._server.close()
            clients = list(self._clients)
            for t in clients:
                t.cancel()
            if clients:
                await asyncio.wait(clients, timeout=0.5)
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self._server.wait_closed(), 0.5)
            self._server = None
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()

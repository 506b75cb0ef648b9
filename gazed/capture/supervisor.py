"""Keep a live device running: when a camera or microphone goes away mid-run, report it,
reopen it with back-off, and carry on when it is back.

A daemon that runs for hours must outlive an unplugged USB camera or a
PortAudio hiccup: the source's state says `failed` with the reason meanwhile
(health turns `degraded` on it), the rest of the daemon keeps running (the
head holds, nothing is decided on the old frames: see the daemon's staleness
check), and the source is reopened every `retry_min_s`, doubling up to
`retry_max_s`. A replayed file is not supervised: its failure is the input's
end, and the daemon's to report.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import Callable
from typing import TypeVar

from gazed.capture.base import Sink, Source
from gazed.errors import GazedError

log = logging.getLogger("gazed")

T = TypeVar("T")


async def in_daemon_thread(fn: Callable[[], T]) -> T:
    """`fn()` on a daemon thread of its own, awaited from the loop.

    Not `asyncio.to_thread`: a USB camera that hangs in its open would keep a
    default-executor thread busy, and `asyncio.run` waits for those threads at
    exit, so SIGTERM could not end the daemon within its 2 s. A daemon thread is
    simply left behind when the process exits.
    """
    loop = asyncio.get_running_loop()
    fut: asyncio.Future[T] = loop.create_future()

    def settle(ok: bool, value) -> None:
        if not fut.done():
            (fut.set_result if ok else fut.set_exception)(value)

    def work() -> None:
        try:
            outcome = (True, fn())
        except BaseException as err:   # handed to the awaiting task, raised there
            outcome = (False, err)
        try:
            loop.call_soon_threadsafe(settle, *outcome)
        except RuntimeError:           # the loop has closed meanwhile: nobody waits any more
            pass

    threading.Thread(target=work, name="gazed-open", daemon=True).start()
    return await fut


async def supervise(source: Source, sink: Sink, stop: asyncio.Event, *,
                    retry_min_s: float = 0.5, retry_max_s: float = 10.0) -> None:
    """Run `source` into `sink` until `stop` is set, reopening it whenever it fails."""
    while not stop.is_set():
        try:
            await source.run(sink)
        except GazedError as err:
            if not source.live:
                raise
            source.stats.state, source.stats.error = "failed", str(err)
            log.warning("%s lost: %s; reopening it (every %.1f s up to %.0f s)",
                        source.kind, err, retry_min_s, retry_max_s)
        else:
            return                              # stopped on request (or a file's end)
        delay = retry_min_s
        while not stop.is_set():
            try:
                await asyncio.wait_for(stop.wait(), timeout=delay)
                return
            except asyncio.TimeoutError:
                pass
            try:
                await in_daemon_thread(source.open)      # opening a device may block
            except GazedError as err:
                source.stats.error = str(err)
                delay = min(2.0 * delay, retry_max_s)
                continue
            source.rearm()
            source.stats.reopens += 1
            source.stats.error = ""
            log.info("%s is back (reopened %d time(s))", source.kind, source.stats.reopens)
            break

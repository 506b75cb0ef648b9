"""`ALAudioDevice` on the fake Nao: the four head microphones, rendered from a world
(`gazed.fakenao.stage`) at the head's measured pose.

NAOqi's remote-module protocol: a client registers a service with `processRemote`, sets its
format (`setClientPreferences(name, rate, channels, deinterleaved)`: all four channels at 48 kHz,
or one at 16 kHz) and `subscribe(name)`s; buffers of 170 ms are pushed to it on the robot's
clock. `taps` gives the rendered buffers to the fake's own ALSoundLocalization.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any

import numpy as np

from gazed import naoqi_api as qiutil
from gazed.capture.decimate import Decimator
from gazed.fakenao.motion import FakeMotion
from gazed.fakenao.stage import Stage, int_arg
from gazed.naoqi_api import (
    ALL_CHANNELS_RATE,
    ALLCHANNELS,
    BUFFER_SAMPLES_48K,
    CHANNEL_ORDER,
    FRONTCHANNEL,
    LEFTCHANNEL,
    NAO_MIC_NAMES,
    ONE_CHANNEL_RATE,
    REARCHANNEL,
    RIGHTCHANNEL,
    import_qi,
)

qi = import_qi()

AUDIO_PENDING = 4              # processRemote calls in flight per client before buffers are dropped
AUDIO_FAILURES = 3             # consecutive failed processRemote calls: the client is gone, unsubscribed
SERVICE_TIMEOUT_MS = 2000      # finding a subscriber's service on the session


class _AudioClient:
    """One ALAudioDevice subscriber: its preferences, its proxy, the calls in flight."""

    def __init__(self, name: str, proxy: Any, rate: int, channels: int, deinterleaved: bool) -> None:
        self.name, self.proxy = name, proxy
        self.rate, self.channels, self.deinterleaved = rate, channels, deinterleaved
        self.first: int | None = None             # the 48 kHz index of its first buffer's first sample
        self.decimate = Decimator(ALL_CHANNELS_RATE // rate)
        self.pending: deque = deque()
        self.sent = self.dropped = self.failed = self.failures = 0
        self.last_error = ""

    def payload(self, block: np.ndarray, start: int) -> tuple[int, int, int, bytes]:
        """(channels, samples a channel, 48 kHz index of the first sample, interleaved int16 bytes)
        of this client's format for the robot-order block (4, n) that starts at `start`."""
        if self.first is None:
            self.first = start
        if self.channels == ALLCHANNELS:
            pcm = block.astype(np.int16)
            first = start
        else:
            # one channel of the V5/V6 head's four: the mean of the pair on that side (this fake's
            # reading of LEFT/RIGHT/FRONT/REAR for a head whose microphones are at its corners)
            side = {LEFTCHANNEL: "left", RIGHTCHANNEL: "right", FRONTCHANNEL: "front", REARCHANNEL: "rear"}
            rows = [i for i, n in enumerate(CHANNEL_ORDER) if side[self.channels] in n]
            first, y = self.decimate(block[rows].astype(np.float64).mean(axis=0))
            first = self.first + first
            pcm = np.clip(np.rint(y), -32768, 32767).astype(np.int16)[None, :]
        data = pcm.tobytes() if self.deinterleaved else np.ascontiguousarray(pcm.T).tobytes()
        return pcm.shape[0], pcm.shape[1], first, data


@qi.multiThreaded()
class FakeAudio:
    """`ALAudioDevice`'s microphones, rendered from a world at the head's measured pose.

    The world's sound runs on its own sample clock from the stage's start: 170 ms buffers of
    8192 samples a channel at 48 kHz, each pushed when its last sample is due, with the head's
    pose at its start and at its end, to every subscriber's `processRemote(nbOfChannels,
    nbOfSamplesByChannel, [seconds, microseconds] of the first sample, interleaved int16)`, in
    its preferences' format. Calls are asynchronous; a client that does not keep up loses
    buffers (counted), one whose calls fail three times in a row is unsubscribed."""

    def __init__(self, stage: Stage, motion: FakeMotion, session: Any) -> None:
        self._stage, self._motion, self._session = stage, motion, session
        self._lock = threading.Lock()
        self._prefs: dict[str, tuple[int, int, bool]] = {}
        self._clients: dict[str, _AudioClient] = {}
        self._next = 0                      # the next block's first 48 kHz sample
        self._running = True
        self.blocks = 0
        self.render_s = 0.0
        # in-process consumers of every rendered buffer (ALSoundLocalization): called with the
        # (4, n) float block in NAO_MIC_NAMES order, its first sample, the pose at its start and end
        self.taps: list[Any] = []
        self._wake = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="fake-nao-microphones", daemon=True)
        self._thread.start()
        stage.on_start(self._wake.set)

    @qi.nobind
    def shutdown(self) -> None:
        self._running = False
        self._wake.set()
        self._thread.join(timeout=1.0)

    def setClientPreferences(self, name, sampleRate, channels, deinterleaved) -> None:
        """The format `name`'s buffers come in: all four channels at 48 kHz (channels 0), or one
        (1 left, 2 right, 3 front, 4 rear) at 16 kHz; interleaved (0) or not (1)."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"ALAudioDevice: the name must be a non-empty string, got {name!r}")
        rate, flag, deint = int_arg(sampleRate, "sampleRate"), int_arg(channels, "channels"), int_arg(deinterleaved, "deinterleaved")
        if flag not in (ALLCHANNELS, LEFTCHANNEL, RIGHTCHANNEL, FRONTCHANNEL, REARCHANNEL):
            raise ValueError(f"ALAudioDevice: channels {flag} is not 0 (all), 1 (left), 2 (right), 3 (front) or 4 (rear)")
        if deint not in (0, 1):
            raise ValueError(f"ALAudioDevice: deinterleaved must be 0 or 1, got {deint}")
        want = ALL_CHANNELS_RATE if flag == ALLCHANNELS else ONE_CHANNEL_RATE
        if rate != want:
            raise ValueError(f"ALAudioDevice: {'all four channels come' if flag == ALLCHANNELS else 'one channel comes'} "
                             f"at {want} Hz, not {rate}")
        with self._lock:
            self._prefs[name] = (rate, flag, bool(deint))
            client = self._clients.get(name)
            if client is not None:
                self._clients[name] = _AudioClient(name, client.proxy, rate, flag, bool(deint))

    def subscribe(self, name) -> None:
        """Start pushing buffers to the service called `name` (registered by the client beforehand)."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"ALAudioDevice: the name must be a non-empty string, got {name!r}")
        try:
            proxy = qiutil.service(self._session, name, timeout_ms=SERVICE_TIMEOUT_MS)
        except RuntimeError:
            raise RuntimeError(f"ALAudioDevice: no module called {name!r}: register a service with processRemote "
                               "under that name before subscribing") from None
        with self._lock:
            if name in self._clients:
                raise RuntimeError(f"ALAudioDevice: {name!r} is subscribed already")
            rate, flag, deint = self._prefs.get(name, (ALL_CHANNELS_RATE, ALLCHANNELS, False))
            self._clients[name] = _AudioClient(name, proxy, rate, flag, deint)
        self._stage.start()

    def unsubscribe(self, name) -> None:
        with self._lock:
            if self._clients.pop(name, None) is None:
                raise ValueError(f"ALAudioDevice: {name!r} is not subscribed")

    @qi.nobind
    def _loop(self) -> None:
        stage, n = self._stage, BUFFER_SAMPLES_48K
        while self._running and stage.t0_mono is None:
            self._wake.wait(0.5)
            self._wake.clear()
        pose0 = self._motion.measured_now()
        while self._running:
            due = stage.t0_mono + (self._next + n) / ALL_CHANNELS_RATE   # type: ignore[operator]
            if self._wake.wait(max(0.0, due - time.monotonic())):
                self._wake.clear()
                continue
            pose1 = self._motion.measured_now()
            start, self._next = self._next, self._next + n
            with self._lock:
                clients = list(self._clients.values())
            taps = list(self.taps)
            if not clients and not taps:
                pose0 = pose1
                continue
            c0 = time.thread_time()
            named = stage.world.mics(start, n, pose0, pose1)             # (4, n) in NAO_MIC_NAMES order
            block = np.clip(np.rint(named[self._order()]), -32768, 32767)
            self.render_s += time.thread_time() - c0
            for tap in taps:
                tap(np.clip(named, -32768, 32767), start, pose0, pose1)
            pose0 = pose1
            self.blocks += 1
            for client in clients:
                self._push(client, block, start)

    @qi.nobind
    def _order(self) -> list[int]:
        return [NAO_MIC_NAMES.index(name) for name in CHANNEL_ORDER]

    @qi.nobind
    def _push(self, client: _AudioClient, block: np.ndarray, start: int) -> None:
        while client.pending and client.pending[0].isFinished():
            fut = client.pending.popleft()
            if fut.hasError():
                client.failed += 1
                client.failures += 1
                client.last_error = str(fut.error()).splitlines()[0]
            else:
                client.failures = 0
        if client.failures >= AUDIO_FAILURES:
            with self._lock:
                if self._clients.get(client.name) is client:
                    del self._clients[client.name]
            return
        channels, samples, first, data = client.payload(block, start)
        if len(client.pending) >= AUDIO_PENDING:
            client.dropped += 1
            return
        usec = int(round(self._stage.clock.from_monotonic(self._stage.t0_mono + first / ALL_CHANNELS_RATE) * 1e6))
        try:
            client.pending.append(qiutil.start(client.proxy, "processRemote", channels, samples,
                                               [usec // 1_000_000, usec % 1_000_000], data))
            client.sent += 1
        except RuntimeError as err:
            client.failed += 1
            client.failures += 1
            client.last_error = str(err).splitlines()[0]

    @qi.nobind
    def stats(self) -> dict:
        with self._lock:
            return {"blocks": self.blocks, "render_ms_per_block": round(1e3 * self.render_s / max(1, self.blocks), 3),
                    "subscribers": {c.name: {"rate": c.rate, "channels": c.channels, "deinterleaved": c.deinterleaved,
                                             "sent": c.sent, "dropped": c.dropped, "failed": c.failed,
                                             "last_error": c.last_error} for c in self._clients.values()}}

"""The Nao's four microphones over qi, on the robot's qi session (`[audio] backend = "naoqi"`;
docs/robot.md, "The Nao's camera and microphones").

`NaoqiMicrophone`: registers a service with `processRemote` on the same session,
`setClientPreferences(name, 48000, ALLCHANNELS, 0)` and `subscribe(name)`; each 170 ms
buffer (4 x 8192 samples, interleaved int16) becomes the daemon's mono input (the mean of
the four, low-passed and decimated to `[audio] rate`) on one contiguous time line, and the
four channels go to `channel_listeners` (`(t, samples (4, n) int16, 48000)`, in
`gazed.naoqi_api.NAO_MIC_NAMES` order: front left, front right, rear left, rear right).
The robot's stamps become the daemon's time through `RobotClock`, shared with the camera.
Waiting for the robot and reopening: `naoqi_link`.
"""

from __future__ import annotations

import asyncio
import logging
import os
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from gazed import naoqi_api as qiutil
from gazed.aio import in_daemon_thread, post
from gazed.capture.base import Sink, Source
from gazed.capture.decimate import Decimator
from gazed.capture.naoqi_link import TIMINGS_KEEP, RobotLink, percentiles_ms
from gazed.capture.robot_clock import RobotClock, stamp_seconds
from gazed.errors import DeviceError
from gazed.frames import AudioChunk
from gazed.naoqi_api import NAO_MIC_NAMES, QiHost, first_line

qi = qiutil.import_qi()
log = logging.getLogger("gazed")

AUDIO_WATCHDOG_S = 2.0      # no buffer for this long (plus a call timeout) = the microphones are lost
AUDIO_GAP_TOL_S = 0.002     # robot stamps further than this from contiguous = samples were lost
REANCHOR_S = 0.02           # the clock estimate moved the block this far: shift the sound's time line
# Which sample of a buffer processRemote's timeStamp is the time of: NAOqi's documentation does not
# say; the fake Nao stamps the first. If a real robot stamps the last, its pictures would come out
# ~170 ms early here (the camera's latency in the status and stop line would read ~170 ms): "last".
AUDIO_STAMP = "first"


class _AudioClient:
    """The service ALAudioDevice calls: `processRemote` with a typed signature, so that the pixels
    of a buffer arrive as bytes whoever sends them (python qi turns bytes in a dynamic value into
    text). `deliver`: the microphone's handler of a buffer."""

    def __init__(self, deliver: Callable[[int, int, Any, Any], None]) -> None:
        self._deliver = deliver

    @qi.bind(qi.Void, (qi.Int32, qi.Int32, qi.Dynamic, qi.Buffer))
    def processRemote(self, nbOfChannels, nbOfSamplesByChannel, timeStamp, inputBuffer) -> None:  # noqa: N802,N803
        self._deliver(nbOfChannels, nbOfSamplesByChannel, timeStamp, inputBuffer)


class NaoqiMicrophone(Source):
    """The robot's four microphones through ALAudioDevice (see the module docstring)."""

    kind = "microphone"
    live = True
    rate_in = qiutil.ALL_CHANNELS_RATE

    def __init__(self, robot: QiHost, *, rate: int = 16000, clock: RobotClock | None = None,
                 name: str | None = None) -> None:
        super().__init__()
        if self.rate_in % int(rate):
            raise DeviceError(f"robot microphones: {rate} Hz does not divide their {self.rate_in} Hz")
        self.robot = robot
        self.link = RobotLink(robot, "robot microphones")
        self.rate = int(rate)
        self.clock = clock or RobotClock()
        self.name = name or f"GazedMicrophone{os.getpid()}"
        self.channel_names = NAO_MIC_NAMES
        self.channel_listeners: list[Callable[[float, np.ndarray, int], None]] = []
        self._to_named = [qiutil.CHANNEL_ORDER.index(n) for n in NAO_MIC_NAMES]
        self._decimate = Decimator(self.rate_in // self.rate)
        self._stopping = threading.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._sink: Sink | None = None
        self._client = _AudioClient(self._on_buffer)
        self.timings: deque[tuple[float, float, int]] = deque(maxlen=TIMINGS_KEEP)   # (stamp, arrival, samples)
        self.robot_gaps = 0
        self.reanchors = 0               # the clock estimate moved: the time line followed it (a step)
        self.bad_buffers = 0
        self._reset_line()

    def _reset_line(self) -> None:
        self._next_stamp: float | None = None
        self._anchor_t: float | None = None      # local time of stream sample 0 (since the last gap)
        self._samples = 0                        # 48 kHz samples since then
        self._last_arrival: float | None = None
        self._decimate.reset()

    def open(self) -> None:
        self.link.open()

    def rearm(self) -> None:
        self.link.rearm()
        self._stopping.clear()

    def stop(self) -> None:
        self.link.halt()
        self._stopping.set()

    async def run(self, sink: Sink) -> None:
        self._loop, self._sink = asyncio.get_running_loop(), sink
        session = await self.link.wait_session(self, self._stopping)
        if session is None:
            self.stats.state, self.stats.error = "ended", ""
            return
        self.clock.bind(session)
        self._reset_line()
        self.timings.clear()
        timeout = self.robot.call_timeout_s
        subscribed: list[Any] = []
        try:
            try:
                await in_daemon_thread(self._subscribe, session, subscribed, name="gazed-qi-audio",
                                       timeout=4 * timeout)
            except TimeoutError:
                raise DeviceError("robot microphones: subscribing timed out") from None
            self.stats.state, self.stats.error = "running", ""
            since = time.monotonic()
            while not self._stopping.is_set():
                await asyncio.sleep(0.1)
                if self.link.session() is not session:
                    raise DeviceError(f"robot microphones: the connection to {self.robot.url} dropped")
                last = self._last_arrival or since
                if time.monotonic() - last > AUDIO_WATCHDOG_S + timeout:
                    raise DeviceError(f"robot microphones: no sound for {time.monotonic() - last:.1f} s")
        except DeviceError as err:
            self.stats.state, self.stats.error = "failed", str(err)
            raise
        finally:
            self._stopping.set()
            self._summary()          # first: the unsubscribe below may be cut short by the shutdown
            if subscribed:
                try:
                    await in_daemon_thread(self._unsubscribe, session, subscribed, name="gazed-qi-audio",
                                           timeout=1.0)
                except (TimeoutError, RuntimeError):
                    pass
        self.stats.state = "ended"

    def _subscribe(self, session: Any, subscribed: list[Any]) -> None:
        """(thread) Register the client service, set its preferences, subscribe."""
        ms = int(self.robot.call_timeout_s * 1000)
        try:
            audio = qiutil.service(session, "ALAudioDevice", timeout_ms=ms)
        except RuntimeError as err:
            raise DeviceError(f"robot microphones: {self.robot.url} has no ALAudioDevice ({first_line(err)})") from None
        try:
            sid = session.registerService(self.name, self._client)
            subscribed.append(sid)
            qiutil.call(audio, "setClientPreferences", self.name, self.rate_in, qiutil.ALLCHANNELS, 0, timeout_ms=ms)
            qiutil.call(audio, "subscribe", self.name, timeout_ms=ms)
            subscribed.append(audio)
        except RuntimeError as err:
            raise DeviceError(f"robot microphones: subscribing to ALAudioDevice failed: {first_line(err)}") from None

    def _unsubscribe(self, session: Any, subscribed: list[Any]) -> None:
        if len(subscribed) > 1:
            try:
                qiutil.call(subscribed[1], "unsubscribe", self.name, timeout_ms=500)
            except RuntimeError:
                pass
        try:
            session.unregisterService(subscribed[0])
        except RuntimeError:
            pass

    # ---- qi's thread (one buffer at a time: the client object is single-threaded)
    def _on_buffer(self, channels: int, n: int, stamp_pair: Any, data: Any, arrival: float | None = None) -> None:
        arrival = time.monotonic() if arrival is None else arrival
        if self._stopping.is_set() or self._loop is None:
            return
        try:
            stamp = stamp_seconds(stamp_pair[0], stamp_pair[1])
            pcm = np.frombuffer(data, "<i2")
            channels, n = int(channels), int(n)
        except (TypeError, ValueError, IndexError):
            self.bad_buffers += 1
            return
        if channels != len(self._to_named) or pcm.size != channels * n or n <= 0:
            self.bad_buffers += 1
            return
        self._last_arrival = arrival
        block = pcm.reshape(n, channels).T[self._to_named]           # (4, n) front-left, front-right, ...
        duration = n / self.rate_in
        if AUDIO_STAMP == "last":
            stamp -= duration                                       # the first sample's time, from here on
        self.clock.observe(stamp, arrival, after=duration)
        local = self.clock.to_local(stamp)
        if self._next_stamp is not None and abs(stamp - self._next_stamp) > AUDIO_GAP_TOL_S:
            self.robot_gaps += 1                                    # samples lost (or repeated) on the way
            self._anchor_t, self._samples = None, 0
            self._decimate.reset()
        self._next_stamp = stamp + duration
        if self._anchor_t is None:
            self._anchor_t = local
        else:
            drift = local - (self._anchor_t + self._samples / self.rate_in)
            if abs(drift) > REANCHOR_S:                             # the clock estimate moved: follow it
                self._anchor_t += drift
                self.reanchors += 1
        t_block = self._anchor_t + self._samples / self.rate_in
        self._samples += n
        self.timings.append((stamp, arrival, n))
        for tell in self.channel_listeners:
            tell(t_block, block.copy(), self.rate_in)
        first, mono = self._decimate(block.mean(axis=0))
        if len(mono):
            chunk = AudioChunk(self._anchor_t + first / self.rate_in,
                               np.clip(np.rint(mono), -32768, 32767).astype(np.int16), self.rate)
            self.stats.audio_chunks += 1
            if not post(self._loop, self._sink.push_audio, chunk):   # type: ignore[union-attr]
                self._stopping.set()

    # ---- numbers
    def latency_s(self) -> list[float]:
        """Arrival minus the converted time of each buffer's last sample."""
        off = self.clock.offset
        return [] if off is None else [a - (s + off + n / self.rate_in) for s, a, n in self.timings]

    def status(self) -> dict[str, Any]:
        out = super().status()
        out.update({"robot_gaps": self.robot_gaps, "reanchors": self.reanchors, "bad_buffers": self.bad_buffers,
                    "latency_ms": percentiles_ms(self.latency_s())})
        return out

    def _summary(self) -> None:
        if self.timings:
            log.info("robot microphones: %d buffers, %d gaps on the robot's clock", len(self.timings), self.robot_gaps)

"""`ALSoundLocalization` on the fake Nao, computed from its microphones.

NAOqi's ALSoundLocalization (an ALExtractor) runs while someone has subscribed to it
(`subscribe(name)` / `unsubscribe(name)`). On every 170 ms buffer of the four head
microphones in which ALSoundDetection's algorithm detects a sound (its own
`setParameter("Sensitivity", 0..1)`, default 0.9), it computes the direction from
the time differences of arrival between the microphone pairs and raises the ALMemory
event `ALSoundLocalization/SoundLocated`:

    [[seconds, microseconds],
     [azimuth, elevation, confidence, energy],     # radians, relative to the head
     [x, y, z, wx, wy, wz] head in FRAME_TORSO,
     [x, y, z, wx, wy, wz] head in FRAME_ROBOT]

and, once per buffer, `ALSoundLocalization/SoundsLocated` with the list of them.
`energy` is given only with `setParameter("EnergyComputation", True)` (0 otherwise).
Clients take the events with `ALMemory.subscriber(key).signal.connect(cb)`
(`gazed.fakenao.memory`).

Here the buffers are the ones `FakeAudio` (`gazed.fakenao.audio`) renders from the world at
the head's measured pose (`FakeAudio.taps`), and the direction comes from
`gazed.hearing.tdoa`, never from the room's truth.
"""

from __future__ import annotations

import logging
import queue
import threading
from typing import Any

import numpy as np

from gazed.fakenao.audio import FakeAudio
from gazed.fakenao.memory import FakeMemory
from gazed.fakenao.stage import RobotClock, Stage
from gazed.hearing.tdoa import SoundDetector, locate
from gazed.naoqi_api import ALL_CHANNELS_RATE, NAO_MIC_NAMES, NAO_MICS, import_qi

qi = import_qi()
log = logging.getLogger("gazed.fakenao")

SOUND_LOCATED = "ALSoundLocalization/SoundLocated"
SOUNDS_LOCATED = "ALSoundLocalization/SoundsLocated"
NECK_Z_M = 0.1265             # the head joint above the torso origin (Nao's documented links)
TORSO_Z_M = 0.3331            # FRAME_ROBOT's origin (between the feet) to the torso, standing
QUEUE_BLOCKS = 8


@qi.multiThreaded()
class FakeSoundLocalization:
    """`ALSoundLocalization` over the fake's microphones (see the module doc)."""

    def __init__(self, memory: FakeMemory, audio: FakeAudio, clock: RobotClock, stage: Stage) -> None:
        self._memory, self._audio, self._clock, self._stage = memory, audio, clock, stage
        self._mics = np.asarray(NAO_MICS)
        self._names = NAO_MIC_NAMES
        self._lock = threading.Lock()
        self._subscribers: list[str] = []
        self._params: dict[str, Any] = {"Sensitivity": 0.9, "EnergyComputation": False}
        self._detector = SoundDetector(0.9)
        self._queue: queue.Queue = queue.Queue(QUEUE_BLOCKS)
        self._running = True
        self.blocks = self.located = self.dropped = 0
        self._thread = threading.Thread(target=self._loop, name="fake-nao-localization", daemon=True)
        self._thread.start()

    # ---- NAOqi's API ---------------------------------------------------------------------------
    def subscribe(self, name) -> None:
        if not isinstance(name, str) or not name:
            raise ValueError(f"ALSoundLocalization: the name must be a non-empty string, got {name!r}")
        with self._lock:
            if name not in self._subscribers:
                self._subscribers.append(name)
            first = len(self._subscribers) == 1
        if first:
            self._audio.taps.append(self._tap)
            self._stage.start()

    def unsubscribe(self, name) -> None:
        with self._lock:
            if name not in self._subscribers:
                raise RuntimeError(f"ALSoundLocalization: {name!r} is not subscribed")
            self._subscribers.remove(name)
            last = not self._subscribers
        if last and self._tap in self._audio.taps:
            self._audio.taps.remove(self._tap)

    def getSubscribersInfo(self) -> list:
        with self._lock:
            return [[n, 170, 0.0] for n in self._subscribers]      # name, period (ms), precision

    def setParameter(self, parameter, value) -> None:
        if parameter == "Sensitivity":
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
                raise ValueError(f"ALSoundLocalization: Sensitivity must be in [0, 1], got {value!r}")
            self._params[parameter] = float(value)
            self._detector.sensitivity = float(value)
        elif parameter == "EnergyComputation":
            if not isinstance(value, bool):
                raise ValueError(f"ALSoundLocalization: EnergyComputation must be a boolean, got {value!r}")
            self._params[parameter] = value
        else:
            raise ValueError(f"ALSoundLocalization: unknown parameter {parameter!r} "
                             "(Sensitivity, EnergyComputation)")

    def getParameter(self, parameter) -> Any:
        if parameter not in self._params:
            raise ValueError(f"ALSoundLocalization: unknown parameter {parameter!r}")
        return self._params[parameter]

    # ---- the microphones' side -------------------------------------------------------------------
    @qi.nobind
    def _tap(self, named: np.ndarray, start: int, pose0: tuple[float, float], pose1: tuple[float, float]) -> None:
        """(the microphones' thread) A rendered buffer, in NAO_MIC_NAMES order: queued, not computed."""
        try:
            self._queue.put_nowait((named, start, pose0, pose1))
        except queue.Full:
            self.dropped += 1

    @qi.nobind
    def _loop(self) -> None:
        while self._running:
            try:
                named, start, pose0, pose1 = self._queue.get(timeout=0.5)
            except queue.Empty:
                continue
            try:
                self.blocks += 1
                level = 20.0 * np.log10(max(float(np.sqrt(np.mean(np.square(named, dtype=np.float64)))), 1e-9) / 32768.0)
                if not self._detector(level):
                    continue
                found = locate(named, self._mics, ALL_CHANNELS_RATE)
                mid = self._stage.t0_mono + (start + named.shape[1] / 2) / ALL_CHANNELS_RATE
                usec = int(round(self._clock.from_monotonic(mid) * 1e6))
                yaw = np.radians(0.5 * (pose0[0] + pose1[0]))
                pitch = np.radians(0.5 * (pose0[1] + pose1[1]))
                head = [0.0, 0.0, NECK_Z_M, 0.0, float(pitch), float(yaw)]
                energy = found.energy if self._params["EnergyComputation"] else 0.0
                value = [[usec // 1_000_000, usec % 1_000_000],
                         [found.azimuth, found.elevation, found.confidence, energy],
                         head, [0.0, 0.0, NECK_Z_M + TORSO_Z_M, 0.0, float(pitch), float(yaw)]]
                self.located += 1
                self._memory.raise_event(SOUND_LOCATED, value)
                self._memory.raise_event(SOUNDS_LOCATED, [value])
            except Exception as err:  # a bad buffer must not end the service
                log.warning("sound localisation failed: %s", err)

    @qi.nobind
    def shutdown(self) -> None:
        self._running = False
        self._thread.join(timeout=1.0)

    @qi.nobind
    def stats(self) -> dict:
        with self._lock:
            subs = list(self._subscribers)
        return {"subscribers": subs, "blocks": self.blocks, "located": self.located, "dropped": self.dropped,
                "parameters": dict(self._params)}

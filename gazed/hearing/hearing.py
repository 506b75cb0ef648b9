"""The daemon's ears: voice activity on the mono input, a direction source, their health.

`Hearing` lives on the event loop. The daemon hands it every mono audio
block as it arrives (`hear`: the VAD, 0.1 ms per 0.5 s) and starts the
direction source, whose results come back to the loop (`start(loop, on)`).
What it knows now is `voice()` (speaking or not, since when) and the newest
direction; `status()` is the health reply's `hearing` block and `reasons()`
what degrades the daemon:

- a misconfigured array: the input's channels are not the array's
  microphones ("the array has 4 microphones but the input gives 2 channels");
- a direction source that stops: sound keeps arriving but no microphone
  channels have for `stall_s`;
- `[hearing] doa = "array"` with an input that gives no channels at all.

With a mono microphone and `doa = "auto"` there is simply no direction (not a
fault): the policy then finds speakers out of view from the map of people.
"""

from __future__ import annotations

import asyncio
import time
from typing import TYPE_CHECKING, Any, Callable

from gazed.aio import post
from gazed.hearing.direction import ArrayDirections, Direction, DirectionSource
from gazed.hearing.vad import RATES, VoiceActivity, VoiceState, WebRtcVad
from gazed.naoqi_api import NAO_MICS
from gazed.world.sound import stereo_pair

if TYPE_CHECKING:
    from gazed.config import HearingConfig
    from gazed.frames import AudioChunk


def array_positions(cfg: HearingConfig) -> tuple[tuple[float, float, float], ...]:
    """`[hearing] mics` as positions (head frame, metres), in the input's channel order."""
    if cfg.mics == "nao":
        return NAO_MICS
    if cfg.mics == "stereo":
        return stereo_pair(cfg.spacing_m)
    return tuple((float(x), float(y), float(z)) for x, y, z in cfg.mics)


def array_from_config(cfg: HearingConfig) -> ArrayDirections:
    """The microphone-array direction source `[hearing]` describes."""
    return ArrayDirections(array_positions(cfg), algorithm=cfg.algorithm, nfft=cfg.nfft, freq_range=tuple(cfg.freq_range),
                           grid_deg=cfg.grid_deg, window_s=cfg.window_s, every_s=cfg.every_s,
                           frame="head" if cfg.array_mount == "head" else "robot")


class Hearing:
    def __init__(self, cfg: HearingConfig, rate: int, directions: DirectionSource | None = None, *,
                 has_channels: bool = False, clock: Callable[[], float] = time.monotonic) -> None:
        self.cfg = cfg
        self.clock = clock
        self.directions = directions
        self.has_channels = has_channels
        self.vad: VoiceActivity | None = None
        self.vad_state = "off"
        if cfg.vad == "webrtc":
            if rate in RATES:
                self.vad = VoiceActivity(WebRtcVad(rate, cfg.vad_mode), cfg.onset_s, cfg.hangover_s)
                self.vad_state = "on"
            else:
                self.vad_state = f"off: the WebRTC VAD takes {', '.join(map(str, RATES))} Hz, the input is {rate} Hz"
        self.vad_s = 0.0                    # CPU spent in the VAD
        self.audio_s = 0.0                  # audio it has heard
        self.last_audio: float | None = None     # clock() at the newest mono block
        self.voiced_at: float | None = None      # clock() when the voice now heard began (None: silence)
        self.direction: Direction | None = None  # the newest, in the robot frame (set by the daemon)
        self.directions_in = 0
        self.started_at: float | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    @classmethod
    def from_config(cls, cfg: HearingConfig, rate: int, directions: DirectionSource | None = None,
                    has_channels: bool = False) -> Hearing:
        return cls(cfg, rate, directions, has_channels=has_channels)

    # ---- the loop's side -------------------------------------------------------------------
    def start(self, loop: asyncio.AbstractEventLoop, on_direction: Callable[[Direction], None]) -> None:
        self._loop = loop
        self.started_at = self.clock()
        if self.directions is not None:
            def deliver(d: Direction) -> None:
                post(loop, on_direction, d)

            self.directions.start(deliver)

    def stop(self) -> None:
        if self.directions is not None:
            self.directions.stop()

    def hear(self, chunk: AudioChunk) -> bool:
        """A mono block as it arrives; True when speech began or ended in it."""
        self.last_audio = self.clock()
        if self.vad is None:
            return False
        c0 = time.thread_time()
        changed = self.vad.feed(chunk.t, chunk.samples)
        self.vad_s += time.thread_time() - c0
        self.audio_s += len(chunk.samples) / chunk.rate
        if changed:
            self.voiced_at = self.last_audio if self.vad.state().speaking else None
        return changed

    def voice(self) -> VoiceState | None:
        """Speaking or not, since when (the input's clock); None without a VAD."""
        return None if self.vad is None else self.vad.state()

    def heard(self, d: Direction) -> None:
        self.direction = d
        self.directions_in += 1

    # ---- health --------------------------------------------------------------------------------
    @property
    def doa_state(self) -> str:
        if self.cfg.doa == "off":
            return "off"
        if self.directions is None:
            return "none: the input is one microphone" if self.cfg.doa == "auto" else "failed"
        problem = self.directions.problem()
        if problem:
            return "failed"
        if self._stalled():
            return "stopped"
        # (0.0 is a time: a simulated clock starts there)
        return "waiting" if self.directions.last_input is None else "running"

    def _stalled(self) -> bool:
        now = self.clock()
        if self.directions is None:
            return False
        if self.directions.event_driven:
            # events come only with sound: stopped = a voice heard this long and no event meanwhile
            if self.voiced_at is None:
                return False
            last = max(self.voiced_at, self.directions.last_input or 0.0)
            return now - last > self.cfg.stall_s
        last = self.directions.last_input
        if last is None or self.last_audio is None:
            return False
        return now - last > self.cfg.stall_s and now - self.last_audio < self.cfg.stall_s

    def reasons(self) -> list[str]:
        out = []
        if self.cfg.doa == "array" and self.directions is None:
            out.append('hearing: [hearing] doa = "array" but the input gives no microphone channels')
        if self.directions is not None:
            problem = self.directions.problem()
            if problem:
                out.append(problem if problem.startswith("hearing:") else f"hearing: {problem}")
            elif self._stalled() and self.directions.event_driven:
                out.append(f"hearing: the direction source stopped: no {self.directions.kind} event while a "
                           f"voice has been heard for {self.cfg.stall_s:g} s")
            elif self._stalled():
                last = self.directions.last_input or 0.0
                out.append(f"hearing: the direction source stopped: no microphone channels for "
                           f"{self.clock() - last:.1f} s while sound arrives")
            elif (not self.directions.event_driven
                  and self.directions.last_input is None and self.last_audio is not None
                  and self.started_at is not None and self.clock() - self.started_at > self.cfg.stall_s
                  and self.audio_s > self.cfg.stall_s):
                out.append(f"hearing: the direction source has given no microphone channels in "
                           f"{self.clock() - self.started_at:.0f} s")
        return out

    def status(self, now_t: float | None = None) -> dict[str, Any]:
        """The health reply's `hearing` block (`now_t`: the record's time now, for ages)."""
        vad: dict[str, Any] = {"state": self.vad_state}
        v = self.voice()
        if v is not None:
            vad.update(speaking=v.speaking, prob=round(v.prob, 2))
            if self.audio_s > 0:
                vad["ms_per_s"] = round(1000.0 * self.vad_s / self.audio_s, 3)
        doa: dict[str, Any] = {"state": self.doa_state}
        if self.directions is not None:
            doa.update(self.directions.status())
            problem = self.directions.problem()
            if problem:
                doa["error"] = problem
        if self.direction is not None:
            d = self.direction
            doa["last"] = {"azimuth": round(d.azimuth, 1), "confidence": round(d.confidence, 2),
                           **({"s_ago": round(max(0.0, now_t - d.t), 2)} if now_t is not None else {})}
        return {"vad": vad, "doa": doa, "reasons": self.reasons()}

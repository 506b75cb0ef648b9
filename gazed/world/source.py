"""A capture source that plays a world through the head: camera frames and microphone sound.

To the daemon it is a replayed file (`live = False`: its own clock, it can
end): frames at the room camera's rate, each rendered from the head's latest
measured pose (`set_pose`, the daemon's pose listener, relative to the start
pose), and the microphones' mono mix in blocks of `block_ms` once a block
"has been recorded". The world's clock starts at 0 when the first frame is
produced (the clips are decoded on the source's thread first), and every
frame and block is stamped on it, so the `--record` file's `t` is the room
file's time. Frames that would be later than 3 periods are dropped and
counted, as a camera would; sound is never dropped. At the room's
`duration_s` the source ends (unless looping).

`channel_listeners` (callables `(t, samples (M, n) int16, rate)`, on the
source's thread) get the separate microphone channels of every block.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator

import numpy as np

from gazed.capture.base import PacedSource
from gazed.frames import AudioChunk, VideoFrame
from gazed.world import sound
from gazed.world.world import World

LATE_FRAMES = 3.0


class WorldSource(PacedSource):
    kind = "world"
    live = False

    def __init__(self, world: World, block_ms: float = 20.0) -> None:
        super().__init__()
        self.world = world
        self.rate = world.rate
        self.block = max(1, int(round(self.rate * block_ms / 1000.0)))
        self.fps = world.camera.fps
        self.channel_listeners: list[Callable[[float, np.ndarray, int], None]] = []
        self.pose = (0.0, 0.0)          # the head's latest measured pose (yaw, pitch), deg
        self.passes = 0
        self.render_s = 0.0          # thread CPU time spent rendering frames and sound
        self.ended_at: float | None = None

    # ---- the daemon's side -------------------------------------------------------------
    def open(self) -> None:
        self.world.check()

    def set_pose(self, yaw_deg: float, pitch_deg: float) -> None:
        """The head's measured pose relative to its pose at start (the daemon's pose listener,
        on the loop's thread; the source's thread reads `pose`: one tuple, swapped whole)."""
        self.pose = (float(yaw_deg), float(pitch_deg))

    @property
    def duration(self) -> float:
        return self.world.duration_s

    def status(self) -> dict:
        out = super().status()
        out["render_ms_per_s"] = round(1000.0 * self.render_s / max(1e-9, self.now()), 2) if self.started else 0.0
        if self.world.loop:
            out["passes"] = self.passes
        return out

    # ---- the time line (a thread in real time, the loop on simulated time) -----------------------
    def _steps(self) -> Iterator[float]:
        self.world.load()
        end = math.inf if self.world.loop else self.world.duration_s
        n_frames = math.inf if self.world.loop else max(1, math.ceil(end * self.fps - 1e-9))
        n_samples = math.inf if self.world.loop else self.world.period_samples
        period = 1.0 / self.fps
        frame_i, sent = 0, 0
        last_pose = self.pose
        self._start_clock()
        try:
            while not self._stopping.is_set():
                t_frame = frame_i * period if frame_i < n_frames else math.inf
                t_block = (sent + min(self.block, n_samples - sent)) / self.rate if sent < n_samples else math.inf
                if t_frame == math.inf and t_block == math.inf:
                    return
                if t_block <= t_frame:
                    yield t_block
                    n = int(min(self.block, n_samples - sent))
                    pose = self.pose
                    c0 = time.thread_time()
                    channels = self.world.mics(sent, n, last_pose, pose)
                    self.render_s += time.thread_time() - c0
                    last_pose = pose
                    t0 = sent / self.rate
                    if self.channel_listeners:
                        pcm = sound.to_int16(channels)
                        for tell in self.channel_listeners:
                            tell(t0, pcm, self.rate)
                    self.emit_audio(AudioChunk(t0, sound.mono(channels), self.rate))
                    sent += n
                    if self.world.loop:
                        self.passes = int(sent // self.world.period_samples)
                else:
                    yield t_frame
                    if self.now() - t_frame > LATE_FRAMES * period:
                        self.stats.frames_dropped += 1
                    else:
                        c0 = time.thread_time()
                        image = self.world.frame(t_frame, self.pose)
                        self.render_s += time.thread_time() - c0
                        self.emit_frame(VideoFrame(t_frame, image, frame_i))
                    frame_i += 1
        finally:
            self._stopping.set()
            self.ended_at = self.now()

"""The voices at the robot's microphones (pure): propagation delays and fractional delays.

Each person is far away compared with the array (a plane wave from their
direction; the room file gives directions, not distances), so a voice
reaches a microphone at position p (head frame, metres, turning with the
head) `tau = -(R_head p) . u / c` seconds after it reaches the head joint,
u the unit vector towards the person, c the speed of sound. Delays are
fractions of a sample (the Nao's array is ~6 cm across and 21 cm above the
joint: at 16 kHz a few samples), so each is applied with a windowed-sinc
interpolator (Kaiser, beta 8, +-24 taps; the tests find the delays within
0.05 sample and the waveform within 1 % of an exact delay), all voices and
microphones of a block in one FFT product. The head moves between two audio
blocks: each block is computed with the delays of the pose at its start and
at its end and cross-faded, so a moving array shifts its delays smoothly;
the filters of the last few poses are kept, so a still head computes none.
No reverberation: a room-acoustics library (pyroomacoustics, not a
dependency today) would be the way to add it (docs/world.md).

Frames: robot axes here (x forward, y left, z up), as Aldebaran documents
the microphones; `gazed.world.geometry` works in camera axes (x right,
y down, z forward). `robot_direction` and `geometry.direction` are the same
direction in the two (tests check it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from gazed.naoqi_api import NAO_MICS

# A stereo USB microphone or webcam on the head: two capsules across it, left first (a webcam's
# are typically 4-12 cm apart), at the height of the Nao's own.
STEREO_SPACING_M = 0.1
STEREO_HEIGHT_M = NAO_MICS[0][2]
SPEED_OF_SOUND = 343.0           # m/s, air at 20 C
HALF_TAPS = 24                   # the interpolator's reach either side of the delay (samples)
KAISER_BETA = 8.0
CACHED_POSES = 4                 # filter spectra kept (a block needs the pose at its start and at its end)

Segment = Callable[[int, int], "np.ndarray | None"]   # samples [a, b) of a voice (None: silent there)


def stereo_pair(spacing_m: float = STEREO_SPACING_M) -> tuple[tuple[float, float, float], ...]:
    """Two capsules `spacing_m` apart across the head (y: left, then right), head frame, metres."""
    half = spacing_m / 2.0
    return ((0.0, half, STEREO_HEIGHT_M), (0.0, -half, STEREO_HEIGHT_M))


def head_rotation_robot(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """Head -> robot frame: the yaw about z, then the pitch (+ = down) about the turned y."""
    a, b = math.radians(yaw_deg), math.radians(pitch_deg)
    rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[math.cos(b), 0.0, math.sin(b)], [0.0, 1.0, 0.0], [-math.sin(b), 0.0, math.cos(b)]])
    return rz @ ry


def robot_direction(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """The unit vector towards (yaw, pitch) in the robot frame."""
    return head_rotation_robot(yaw_deg, pitch_deg)[:, 0]


def delays_s(mics: np.ndarray, pose: tuple[float, float], directions: np.ndarray,
             speed: float = SPEED_OF_SOUND) -> np.ndarray:
    """(P, M) arrival of a plane wave from each direction (P, 3) at each microphone (M, 3),
    seconds after it passes the head joint, for the head at `pose`."""
    positions = np.asarray(mics, float) @ head_rotation_robot(*pose).T       # (M, 3) robot frame
    return -(np.asarray(directions, float).reshape(-1, 3) @ positions.T) / speed


TABLE_STEP = 1.0 / 512          # the interpolator is tabulated at this step and read linearly (error ~1e-5)
_TABLES: dict[tuple[int, float], np.ndarray] = {}


def _table(half: int, beta: float) -> np.ndarray:
    """sinc(x) * Kaiser(x / half) at x = -half, -half + TABLE_STEP, ..., half (0 at both ends;
    np.i0 is too slow to call per block)."""
    key = (half, beta)
    if key not in _TABLES:
        x = np.linspace(-half, half, int(round(2 * half / TABLE_STEP)) + 1)
        r = np.clip(1.0 - (x / half) ** 2, 0.0, None)
        _TABLES[key] = np.sinc(x) * np.i0(beta * np.sqrt(r)) / np.i0(beta)
    return _TABLES[key]


def delay_kernels(delays: np.ndarray, span: int, half: int = HALF_TAPS, beta: float = KAISER_BETA) -> np.ndarray:
    """(..., 2 span + 1) FIR filters: x convolved with the filter of `delay` (samples,
    |delay| <= span - half) is x(n - delay - span), i.e. x delayed by `delay` once the
    filter's own `span` samples are taken off."""
    values = _table(half, beta)
    x = np.arange(2 * span + 1, dtype=float) - span - np.asarray(delays, float)[..., None]
    # The table is uniform: read it linearly by index (np.interp's search is far slower).
    pos = np.clip((x + half) / TABLE_STEP, 0.0, len(values) - 1.0)
    i = np.minimum(pos.astype(np.intp), len(values) - 2)
    frac = pos - i
    return values[i] * (1.0 - frac) + values[i + 1] * frac


def _fft_size(n: int) -> int:
    """The smallest 2^a 3^b 5^c >= n (pocketfft's fast lengths)."""
    best = 1 << max(0, (n - 1).bit_length())
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            m = p35
            while m < n:
                m *= 2
            best = min(best, m)
            p35 *= 3
        p5 *= 5
    return best


class MicArray:
    """Microphones at fixed head-frame positions: the voices as each one hears them."""

    def __init__(self, mics: Sequence[Sequence[float]] = NAO_MICS, rate: int = 16000,
                 speed: float = SPEED_OF_SOUND, half: int = HALF_TAPS) -> None:
        self.mics = np.asarray(mics, float).reshape(-1, 3)
        self.rate = int(rate)
        self.speed = float(speed)
        self.half = int(half)
        reach = float(np.max(np.linalg.norm(self.mics, axis=1))) / self.speed * self.rate
        self.span = int(math.ceil(reach)) + 1 + self.half              # samples of context either side
        self._cache: dict[tuple, np.ndarray] = {}                      # the filters' spectra, newest last

    @property
    def channels(self) -> int:
        return len(self.mics)

    def delays(self, pose: tuple[float, float], directions: np.ndarray) -> np.ndarray:
        """(P, M) delays in samples."""
        return delays_s(self.mics, pose, directions, self.speed) * self.rate

    def _spectra(self, pose: tuple[float, float], dirs: np.ndarray, size: int) -> np.ndarray:
        """(P, M, size // 2 + 1): the delay filters' spectra for these directions at `pose`."""
        key = (pose, size, dirs.tobytes())
        got = self._cache.pop(key, None)
        if got is None:
            got = np.fft.rfft(delay_kernels(self.delays(pose, dirs), self.span, self.half), size)
        self._cache[key] = got
        while len(self._cache) > CACHED_POSES:
            self._cache.pop(next(iter(self._cache)))
        return got

    def render(self, start: int, n: int, voices: Sequence[tuple[np.ndarray, Segment]],
               pose0: tuple[float, float], pose1: tuple[float, float] | None = None) -> np.ndarray:
        """(M, n) float32: samples [start, start + n) at each microphone, the head moving from
        `pose0` (at `start`) to `pose1` (at the block's end) meanwhile. `voices`: (direction in
        the robot frame, the voice's samples on the world's sample clock)."""
        m = self.channels
        pose1 = pose0 if pose1 is None else pose1
        k = 2 * self.span + 1
        active = [(d, xs) for d, segment in voices
                  if n > 0 and (xs := segment(start - self.span, start + n + self.span)) is not None]
        if not active:
            return np.zeros((m, max(0, n)), np.float32)
        dirs = np.stack([np.asarray(d, float).reshape(3) for d, _ in active])
        # Every voice's filters in one FFT product, summed over the voices (no BLAS: its threads
        # stall small products on a busy machine). The filters' spectra are kept for the last
        # poses: a still head reuses them, a moving one computes one pose's a block.
        xs = np.stack([np.asarray(x, np.float64) for _, x in active])                          # (P, n + 2 span)
        size = _fft_size(xs.shape[1] + k - 1)
        spectra = self._spectra(pose0, dirs, size)
        moving = pose1 != pose0
        if moving:
            spectra = np.concatenate([spectra, self._spectra(pose1, dirs, size)], axis=1)
        y = np.fft.irfft(np.einsum("pf,pcf->cf", np.fft.rfft(xs, size), spectra), size)[:, k - 1:k - 1 + n]
        if moving:
            ramp = np.arange(1, n + 1, dtype=np.float64) / n
            y = y[:m] + (y[m:] - y[:m]) * ramp
        return y.astype(np.float32)


def mono(channels: np.ndarray) -> np.ndarray:
    """The mono input: the mean of the microphones, int16."""
    return np.clip(np.rint(np.mean(channels, axis=0)), -32768, 32767).astype(np.int16)


def to_int16(channels: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(channels), -32768, 32767).astype(np.int16)


def noise(rng: np.random.Generator, shape: tuple[int, int], dbfs: float) -> np.ndarray:
    """White noise whose RMS is `dbfs` relative to int16 full scale (32768), float samples."""
    return rng.standard_normal(shape) * (32768.0 * 10.0 ** (dbfs / 20.0))

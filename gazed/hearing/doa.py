"""Direction of arrival from a microphone array (pure core): `DoaEstimator.estimate(channels)`.

pyroomacoustics' estimators (`pyroomacoustics.doa`: NormMUSIC by default,
MUSIC or SRP-PHAT) on the STFT of the array's channels, over a circle of
candidate azimuths in the array's plane. The array is given in the head
frame (metres, x forward, y left, z up; the Nao's four head microphones by
default, `gazed.naoqi_api.NAO_MICS`): they lie in one horizontal plane, so
the estimate is an azimuth in the head's frame (+ = left), from -180 to 180,
and the robot-frame direction is that plus the head's yaw at the block's time
(`to_robot`; the head's pitch tilts the plane, which moves a source near the
horizon by well under a degree at the Nao's pitches).

A pair of microphones (a stereo USB microphone or webcam across the head),
or any array on one line, cannot tell a source from its mirror image across
that line: its estimate is folded to the side of the array facing forward
(for a pair across the head, -90..90 deg: the side the voice comes from; a
voice from behind reads as its mirror in front).

`confidence` (0..1) is how much the estimator's spatial spectrum stands out
at its peak: 1 - median / peak of its pseudo-spectrum over the circle (a
single voice in the clear: ~0.9; noise alone or two voices at once: lower).

Only `pyroomacoustics.doa` is imported (`_doa_module`): the package's
`__init__` brings the whole room simulator, scipy.signal and more (+70 MB of
resident memory in the daemon; the `doa` part alone +27 MB, measured).
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import sys
import types
from dataclasses import dataclass
from typing import Sequence

import numpy as np

ALGORITHMS = ("NormMUSIC", "MUSIC", "SRP")
SPEED_OF_SOUND = 343.0


class ArrayMismatch(ValueError):
    """The input's channels do not match the configured array (count, or a channel that is dead)."""


def _doa_module():
    """`pyroomacoustics.doa` without running `pyroomacoustics/__init__` (see the module doc).

    The package is given a bare module object for the time of the import (its
    subpackage `doa` imports only from itself, numpy and scipy); the stand-in is
    removed again, so a later `import pyroomacoustics` runs the real `__init__`,
    which then finds `pyroomacoustics.doa` already imported. Falls back to the
    ordinary import if the package is laid out otherwise."""
    if "pyroomacoustics.doa" in sys.modules:
        return sys.modules["pyroomacoustics.doa"]
    if "pyroomacoustics" in sys.modules:
        return importlib.import_module("pyroomacoustics.doa")
    spec = importlib.util.find_spec("pyroomacoustics")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("pyroomacoustics is not installed")
    stand_in = types.ModuleType("pyroomacoustics")
    stand_in.__path__ = list(spec.submodule_search_locations)   # type: ignore[attr-defined]
    sys.modules["pyroomacoustics"] = stand_in
    try:
        return importlib.import_module("pyroomacoustics.doa")
    except ImportError:
        for name in [m for m in sys.modules if m == "pyroomacoustics" or m.startswith("pyroomacoustics.")]:
            del sys.modules[name]
        return importlib.import_module("pyroomacoustics.doa")
    finally:
        if sys.modules.get("pyroomacoustics") is stand_in:
            del sys.modules["pyroomacoustics"]


@dataclass(frozen=True, slots=True)
class Estimate:
    """One direction of arrival: the azimuth in the head frame (deg, + = left), how clear it is."""

    azimuth: float
    confidence: float
    level_dbfs: float          # the block's RMS over the channels (int16 full scale)


def wrap_deg(a: float) -> float:
    """An angle in (-180, 180]."""
    return -((-a + 180.0) % 360.0 - 180.0)


def to_robot(azimuth_head: float, head: tuple[float, float]) -> float:
    """A head-frame azimuth as a robot-frame yaw for the head at `head` (yaw, pitch)."""
    return wrap_deg(azimuth_head + head[0])


def level_dbfs(channels: np.ndarray) -> float:
    x = np.asarray(channels, dtype=np.float64)
    rms = math.sqrt(float(np.mean(np.square(x)))) if x.size else 0.0
    return 20.0 * math.log10(rms / 32768.0) if rms > 0 else -200.0


def line_axis_deg(xy: np.ndarray, tolerance_m: float = 1e-3) -> float | None:
    """The direction (deg) of the line the microphones lie on, or None when they span a plane."""
    centred = xy - xy.mean(axis=0)
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    if len(sv) > 1 and sv[1] / math.sqrt(len(xy)) > tolerance_m:
        return None
    return math.degrees(math.atan2(float(vt[0, 1]), float(vt[0, 0])))


def fold_forward(azimuth: float, axis_deg: float) -> float:
    """Of `azimuth` and its mirror across a line array's axis, the one nearer straight ahead."""
    mirror = wrap_deg(2.0 * axis_deg - azimuth)
    return mirror if abs(mirror) < abs(azimuth) else azimuth


class DoaEstimator:
    """A planar array's azimuth of the loudest source in a block of its channels.

    `mics` (M, 3) in the head frame; `rate` of the channels; `nfft` at 16 kHz
    (scaled with the rate, so a frame stays 16 ms); `freq_range` (Hz) the band
    used (below ~300 Hz the Nao's 7 cm array cannot tell directions apart,
    above ~2.5 kHz its spacing aliases; voices have most of their energy in
    between); `grid_deg` the spacing of the candidate azimuths."""

    def __init__(self, mics: Sequence[Sequence[float]], rate: int, *, algorithm: str = "NormMUSIC",
                 nfft: int = 256, freq_range: tuple[float, float] = (300.0, 3500.0), grid_deg: float = 2.0,
                 speed: float = SPEED_OF_SOUND) -> None:
        if algorithm not in ALGORITHMS:
            raise ValueError(f"DOA algorithm {algorithm!r}: one of {', '.join(ALGORITHMS)}")
        pos = np.asarray(mics, dtype=np.float64).reshape(-1, 3)
        if len(pos) < 2:
            raise ValueError("a direction of arrival needs two microphones or more")
        self.mics = pos
        self.rate = int(rate)
        self.nfft = max(64, 1 << int(round(math.log2(nfft * self.rate / 16000.0))))
        self.freq_range = (float(freq_range[0]), float(min(freq_range[1], self.rate / 2 - 1)))
        self.algorithm = algorithm
        pdoa = _doa_module()
        n_grid = max(8, int(round(360.0 / grid_deg)))
        self._doa = pdoa.algorithms[algorithm](pos[:, :2].T, self.rate, self.nfft, c=speed, num_src=1,
                                               n_grid=n_grid)
        self._window = np.hanning(self.nfft)
        self.axis_deg = line_axis_deg(pos[:, :2])    # a line array's direction (None: a planar one)

    @property
    def channels(self) -> int:
        return len(self.mics)

    @property
    def min_samples(self) -> int:
        """The shortest block worth an estimate (three STFT frames)."""
        return 2 * self.nfft

    def stft(self, channels: np.ndarray) -> np.ndarray:
        """(M, nfft // 2 + 1, frames): Hann-windowed, half overlapping."""
        hop = self.nfft // 2
        n = (channels.shape[1] - self.nfft) // hop + 1
        idx = np.arange(self.nfft)[None, :] + hop * np.arange(n)[:, None]          # (frames, nfft)
        frames = channels[:, idx] * self._window                                    # (M, frames, nfft)
        return np.fft.rfft(frames, axis=2).transpose(0, 2, 1)

    def estimate(self, channels: np.ndarray) -> Estimate | None:
        """The azimuth (head frame) of the loudest source in `channels` (M, n), int16 scale;
        None for a block too short or digitally silent. `ArrayMismatch` when the block has
        another number of channels than the array has microphones."""
        x = np.asarray(channels, dtype=np.float64)
        if x.ndim != 2 or x.shape[0] != self.channels:
            got = x.shape[0] if x.ndim == 2 else 1
            raise ArrayMismatch(f"the array has {self.channels} microphones but the input gives {got} "
                                f"channel{'s' if got != 1 else ''}")
        if x.shape[1] < self.min_samples:
            return None
        level = level_dbfs(x)
        if level <= -200.0:
            return None
        self._doa.locate_sources(self.stft(x), freq_range=list(self.freq_range))
        values = np.asarray(self._doa.grid.values, dtype=np.float64)
        peak = float(values.max()) if values.size else 0.0
        confidence = 0.0 if peak <= 0 else float(np.clip(1.0 - float(np.median(values)) / peak, 0.0, 1.0))
        azimuth = wrap_deg(math.degrees(float(self._doa.azimuth_recon[0])))
        if self.axis_deg is not None:
            azimuth = fold_forward(azimuth, self.axis_deg)
        return Estimate(azimuth, confidence, level)

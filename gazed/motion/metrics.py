"""Human-likeness measures of one head movement, and comparisons of sets.

Pure numpy functions on (yaw, pitch) position arrays in degrees sampled at
`fps` (any start pose; a robot's encoder log works as well as a generated
trajectory). Used by `gazed eval motion` against the human data, and meant for
`gazed eval naturalness` on robot-executed trajectories.

- amplitude: straight-line distance start -> end (deg);
- peak speed (deg/s) against amplitude: the human "main sequence";
- duration: time between the first and the last sample whose angular speed is
  at least `frac` (10 %) of the peak;
- end-time synchrony: each axis's settling time (the first time after which it
  stays within `frac` of its own amplitude, at least `tol_deg`, of its final
  value); `pitch_end - yaw_end`: in the shipped human data a median of
  +0.17 s (IQR +0.03 to +0.37 s: the pitch ends a little after the yaw), and
  negative when the pitch finishes first (the Nao's default controller, paper fig. 5);
- smoothness: spectral arc length (SPARC, Balasubramanian et al. 2015) of the
  speed profile, and log dimensionless jerk (LDLJ); closer to 0 = smoother;
- velocity-profile shape: the speed profile over the movement window,
  normalised in time and by its peak; time-to-peak fraction and peak/mean
  speed ratio over that window (1 for constant speed, ~1.52 for a
  minimum-jerk movement; 1.875 over the whole of a minimum-jerk movement).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def _pos(yaw, pitch) -> np.ndarray:
    y = np.asarray(yaw, dtype=np.float64).ravel()
    p = np.asarray(pitch, dtype=np.float64).ravel()
    if y.shape != p.shape:
        raise ValueError("yaw and pitch must have the same length")
    return np.stack([y, p], axis=1)


def speed(yaw, pitch, fps: float) -> np.ndarray:
    """Angular speed in deg/s between samples, (n - 1,)."""
    return np.linalg.norm(np.diff(_pos(yaw, pitch), axis=0), axis=1) * fps


def amplitude(yaw, pitch) -> float:
    """Distance from the first to the last sample (deg)."""
    x = _pos(yaw, pitch)
    return float(np.linalg.norm(x[-1] - x[0])) if len(x) else 0.0


def peak_speed(yaw, pitch, fps: float) -> float:
    v = speed(yaw, pitch, fps)
    return float(v.max()) if len(v) else 0.0


def movement_window(yaw, pitch, fps: float, frac: float = 0.1) -> tuple[int, int]:
    """(first, last) speed-sample indices with speed >= frac * peak; (0, -1) if still."""
    v = speed(yaw, pitch, fps)
    if len(v) == 0 or v.max() <= 0:
        return 0, -1
    idx = np.flatnonzero(v >= frac * v.max())
    return int(idx[0]), int(idx[-1])


def duration(yaw, pitch, fps: float, frac: float = 0.1) -> float:
    """Movement duration in seconds (speed above frac * peak)."""
    a, b = movement_window(yaw, pitch, fps, frac)
    return max(b - a + 1, 0) / fps


def axis_end_time(values, fps: float, frac: float = 0.05, tol_deg: float = 0.25) -> float:
    """Seconds until one axis settles: the first sample after which it stays within
    max(frac * |its amplitude|, tol_deg) of its final value."""
    x = np.asarray(values, dtype=np.float64).ravel()
    if len(x) == 0:
        return float("nan")
    tol = max(frac * abs(x[-1] - x[0]), tol_deg)
    outside = np.flatnonzero(np.abs(x - x[-1]) > tol)
    return (int(outside[-1]) + 1) / fps if len(outside) else 0.0


def end_time_asynchrony(yaw, pitch, fps: float, frac: float = 0.05, min_axis_deg: float = 5.0) -> float:
    """pitch end time - yaw end time (s); NaN when either axis moves less than
    `min_axis_deg` (then its end time means nothing)."""
    x = _pos(yaw, pitch)
    amp = np.abs(x[-1] - x[0])
    if np.any(amp < min_axis_deg):
        return float("nan")
    return axis_end_time(x[:, 1], fps, frac) - axis_end_time(x[:, 0], fps, frac)


def sparc(speed_profile, fps: float, pad_level: int = 4, fc: float = 10.0, amp_th: float = 0.05) -> float:
    """Spectral arc length of a speed profile (Balasubramanian 2015); <= 0, closer to 0 = smoother."""
    v = np.asarray(speed_profile, dtype=np.float64).ravel()
    if len(v) < 2 or v.max() <= 0:
        return float("nan")
    nfft = int(2 ** (np.ceil(np.log2(len(v))) + pad_level))
    f = np.arange(0, fps, fps / nfft)
    mag = np.abs(np.fft.fft(v, nfft))
    mag = mag / mag.max()
    sel = f <= fc
    f, mag = f[sel], mag[sel]
    above = np.flatnonzero(mag >= amp_th)
    f, mag = f[above[0]: above[-1] + 1], mag[above[0]: above[-1] + 1]
    if len(f) < 2:
        return 0.0
    df = np.diff(f) / (f[-1] - f[0])
    dm = np.diff(mag)
    return float(-np.sum(np.sqrt(df ** 2 + dm ** 2)))


def ldlj(speed_profile, fps: float) -> float:
    """Log dimensionless jerk of a speed profile: -ln(T^3 / v_peak^2 * int |v''|^2 dt)."""
    v = np.asarray(speed_profile, dtype=np.float64).ravel()
    if len(v) < 4 or v.max() <= 0:
        return float("nan")
    dt = 1.0 / fps
    jerk = np.diff(v, 2) / dt ** 2
    T = len(v) * dt
    dj = T ** 3 / v.max() ** 2 * np.sum(jerk ** 2) * dt
    return float(-np.log(dj)) if dj > 0 else float("nan")


def _window_speed(yaw, pitch, fps: float, frac: float = 0.1, margin: int = 2) -> np.ndarray:
    v = speed(yaw, pitch, fps)
    a, b = movement_window(yaw, pitch, fps, frac)
    if b < a:
        return v[:0]
    return v[max(a - margin, 0): b + margin + 1]


def smoothness(yaw, pitch, fps: float) -> float:
    """SPARC of the speed profile over the movement window."""
    return sparc(_window_speed(yaw, pitch, fps), fps)


def velocity_profile(yaw, pitch, fps: float, n: int = 50, frac: float = 0.1) -> np.ndarray:
    """Speed over the movement window resampled to n points, divided by its peak."""
    v = _window_speed(yaw, pitch, fps, frac, margin=0)
    if len(v) == 0 or v.max() <= 0:
        return np.full(n, np.nan)
    t = np.linspace(0, 1, len(v)) if len(v) > 1 else np.zeros(1)
    return np.interp(np.linspace(0, 1, n), t, v) / v.max()


def time_to_peak_fraction(yaw, pitch, fps: float, frac: float = 0.1) -> float:
    """Where in the movement window the peak speed falls (0 = start, 1 = end)."""
    v = _window_speed(yaw, pitch, fps, frac, margin=0)
    if len(v) < 2:
        return float("nan")
    return float(np.argmax(v) / (len(v) - 1))


def peak_to_mean(yaw, pitch, fps: float, frac: float = 0.1) -> float:
    """Peak speed / mean speed over the movement window (minimum jerk: ~1.52)."""
    v = _window_speed(yaw, pitch, fps, frac, margin=0)
    if len(v) == 0 or v.mean() <= 0:
        return float("nan")
    return float(v.max() / v.mean())


FEATURES = ("amplitude_deg", "peak_speed_dps", "duration_s", "end_asynchrony_s",
            "sparc", "ldlj", "time_to_peak", "peak_to_mean")


def features(yaw, pitch, fps: float) -> dict[str, float]:
    """Every scalar measure of one movement."""
    w = _window_speed(yaw, pitch, fps)
    return {
        "amplitude_deg": amplitude(yaw, pitch),
        "peak_speed_dps": peak_speed(yaw, pitch, fps),
        "duration_s": duration(yaw, pitch, fps),
        "end_asynchrony_s": end_time_asynchrony(yaw, pitch, fps),
        "sparc": sparc(w, fps),
        "ldlj": ldlj(w, fps),
        "time_to_peak": time_to_peak_fraction(yaw, pitch, fps),
        "peak_to_mean": peak_to_mean(yaw, pitch, fps),
    }


def feature_table(movements: Sequence[tuple[np.ndarray, np.ndarray]], fps: float) -> dict[str, np.ndarray]:
    """features() of many (yaw, pitch) movements, as one array per feature."""
    rows = [features(y, p, fps) for y, p in movements]
    return {k: np.array([r[k] for r in rows]) for k in FEATURES}


def main_sequence_fit(amplitudes, peaks) -> tuple[float, float]:
    """Least-squares line peak = slope * amplitude + intercept (deg/s per deg, deg/s)."""
    a = np.asarray(amplitudes, dtype=np.float64)
    v = np.asarray(peaks, dtype=np.float64)
    ok = np.isfinite(a) & np.isfinite(v)
    if ok.sum() < 2:
        return float("nan"), float("nan")
    slope, icpt = np.polyfit(a[ok], v[ok], 1)
    return float(slope), float(icpt)


def ks_statistic(a, b) -> float:
    """Two-sample Kolmogorov-Smirnov distance (0 = same distribution, 1 = disjoint); NaNs ignored."""
    x = np.sort(np.asarray(a, dtype=np.float64)[np.isfinite(a)])
    y = np.sort(np.asarray(b, dtype=np.float64)[np.isfinite(b)])
    if len(x) == 0 or len(y) == 0:
        return float("nan")
    grid = np.concatenate([x, y])
    cx = np.searchsorted(x, grid, side="right") / len(x)
    cy = np.searchsorted(y, grid, side="right") / len(y)
    return float(np.max(np.abs(cx - cy)))


def compare_sets(table: dict[str, np.ndarray], human: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """For each feature: median of both sets and their KS distance; plus the
    main-sequence slope of both and the median relative deviation of the
    set's peak speeds from the human main-sequence line."""
    out: dict[str, dict[str, float]] = {}
    for k in FEATURES:
        out[k] = {"median": _nanmedian(table[k]), "human_median": _nanmedian(human[k]),
                  "ks": ks_statistic(table[k], human[k])}
    hs, hi = main_sequence_fit(human["amplitude_deg"], human["peak_speed_dps"])
    s, _ = main_sequence_fit(table["amplitude_deg"], table["peak_speed_dps"])
    pred = hs * table["amplitude_deg"] + hi
    with np.errstate(divide="ignore", invalid="ignore"):
        dev = np.abs(table["peak_speed_dps"] - pred) / pred
    out["main_sequence"] = {"slope": s, "human_slope": hs, "human_intercept": hi,
                            "median_rel_deviation": _nanmedian(dev[pred > 0])}
    return out


def _nanmedian(x) -> float:
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if len(x) else float("nan")


# --- set distances (added for `gazed eval naturalness`) ---------------------------
def wasserstein_1d(a, b) -> float:
    """Earth mover's (Wasserstein-1) distance between two samples, in the
    measure's own unit (e.g. seconds, deg/s); NaNs ignored."""
    x = np.sort(np.asarray(a, dtype=np.float64)[np.isfinite(a)])
    y = np.sort(np.asarray(b, dtype=np.float64)[np.isfinite(b)])
    if len(x) == 0 or len(y) == 0:
        return float("nan")
    grid = np.sort(np.concatenate([x, y]))
    cx = np.searchsorted(x, grid[:-1], side="right") / len(x)
    cy = np.searchsorted(y, grid[:-1], side="right") / len(y)
    return float(np.sum(np.abs(cx - cy) * np.diff(grid)))


def energy_distance(x, y) -> float:
    """Energy distance (Szekely & Rizzo) between two sets of feature vectors,
    (n, d) and (m, d): sqrt(2 E|X-Y| - E|X-X'| - E|Y-Y'|), Euclidean norms (the
    convention of scipy.stats.energy_distance, here for d >= 1).
    0 iff the distributions are equal; multivariate, so it also sees how the
    features go together (e.g. peak speed with amplitude). Rows with a NaN are
    dropped."""
    a = np.asarray(x, dtype=np.float64)
    b = np.asarray(y, dtype=np.float64)
    a = a[np.all(np.isfinite(a), axis=1)]
    b = b[np.all(np.isfinite(b), axis=1)]
    if len(a) == 0 or len(b) == 0:
        return float("nan")

    def mean_dist(u, v):
        return float(np.mean(np.linalg.norm(u[:, None, :] - v[None, :, :], axis=-1)))

    return float(np.sqrt(max(2.0 * mean_dist(a, b) - mean_dist(a, a) - mean_dist(b, b), 0.0)))

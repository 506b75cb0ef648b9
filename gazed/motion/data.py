"""Head-motion datasets: loading, the sign convention, padding.

A dataset file is an `.npz` (read with `allow_pickle=False`) with

- `deltas_deg` (M, 2): per-frame change of (yaw, pitch) in degrees, all
  trajectories concatenated; trajectory i is `deltas_deg[offsets[i]:offsets[i+1]]`
  and its end point (relative to its start pose) is the sum of its deltas;
- `offsets` (N + 1,) int: start index of each trajectory, then M;
- `fps` (): the frame rate (30);
- optional `convention` (): `"recording"` (the default when absent: the signs of
  the paper's GoPro recording, as in the shipped data) or `"robot"`.

Everything in gazed past `load_dataset` uses the robot convention (HeadYaw
positive = left, HeadPitch positive = down). The recording's convention is
read off the paper: its figure puts (yaw, pitch) = (-60, 20) at the top-left
(yaw negative = left, pitch positive = up) and the grid on the table gives the
large negative pitches. So both signs flip, here and nowhere else:
`RECORDING_TO_ROBOT`.

Short recordings: 7 of the shipped 174 trajectories are 2-3 frames long and are
not movements. `movements(trajs, min_frames)` drops them; training uses
`[train] min_frames` (5). Figures of "the human data" show all of them.
"""

from __future__ import annotations

import hashlib
import os
import zipfile
from pathlib import Path

import numpy as np

from gazed import paper
from gazed.errors import GazedError
from gazed.paths import ASSETS_DIR

#: multiply a recording-convention (yaw, pitch) by this to get the robot's
RECORDING_TO_ROBOT = np.array([-1.0, -1.0])

CONVENTIONS = ("recording", "robot")

#: the human data shipped with gazed
DEFAULT_DATASET = ASSETS_DIR / "head_motion" / "trajectories.npz"


class DatasetError(GazedError):
    """A head-motion dataset file that is missing or not in the expected layout."""


def resolve_dataset(name: str | os.PathLike | None) -> Path:
    """A dataset path: `None` -> the shipped human data; a bare name that is not a
    file is looked up among the shipped assets."""
    if name is None:
        return DEFAULT_DATASET
    p = Path(name)
    if p.exists():
        return p
    cand = ASSETS_DIR / "head_motion" / p.name
    if p.name == str(name) and cand.exists():      # a bare name only: a mistyped path stays an error
        return cand
    raise DatasetError(f"{p}: no such dataset file")


def _read(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise DatasetError(f"{path}: no such dataset file") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        if "pickled" in str(err):                   # numpy's words for "not an .npz at all"
            raise DatasetError(f"{path}: not an .npz dataset") from None
        raise DatasetError(f"{path}: not a readable .npz dataset ({err})") from None


def load_dataset(path: str | os.PathLike | None = None) -> list[np.ndarray]:
    """All trajectories of a dataset as (T, 2) float64 delta arrays in degrees,
    robot convention (HeadYaw + = left, HeadPitch + = down). No filtering."""
    trajs, _ = load_dataset_with_fps(path)
    return trajs


def load_dataset_with_fps(path: str | os.PathLike | None = None) -> tuple[list[np.ndarray], float]:
    """`load_dataset` plus the file's frame rate."""
    p = resolve_dataset(path)
    z = _read(p)
    for key in ("deltas_deg", "offsets", "fps"):
        if key not in z:
            raise DatasetError(f"{p}: missing key {key!r} (expected deltas_deg, offsets, fps)")
    deltas = np.asarray(z["deltas_deg"], dtype=np.float64)
    offsets = np.asarray(z["offsets"])
    if deltas.ndim != 2 or deltas.shape[1] != 2:
        raise DatasetError(f"{p}: deltas_deg must have shape (M, 2), got {deltas.shape}")
    if (offsets.ndim != 1 or len(offsets) < 1 or not np.issubdtype(offsets.dtype, np.integer)
            or offsets[0] != 0 or offsets[-1] != len(deltas) or np.any(np.diff(offsets) < 0)):
        raise DatasetError(f"{p}: offsets must be increasing integers from 0 to len(deltas_deg)")
    if not np.all(np.isfinite(deltas)):
        raise DatasetError(f"{p}: deltas_deg has non-finite values")
    fps_arr = np.asarray(z["fps"])
    if fps_arr.size != 1 or not np.issubdtype(fps_arr.dtype, np.number):
        raise DatasetError(f"{p}: fps must be one number, got {fps_arr.dtype} of shape {fps_arr.shape}")
    fps = float(fps_arr.reshape(()))
    if not fps > 0:
        raise DatasetError(f"{p}: fps must be positive, got {fps}")
    convention = str(z["convention"]) if "convention" in z else "recording"
    if convention not in CONVENTIONS:
        raise DatasetError(f"{p}: convention must be one of {CONVENTIONS}, got {convention!r}")
    sign = RECORDING_TO_ROBOT if convention == "recording" else np.ones(2)
    robot = deltas * sign
    return [robot[a:b].copy() for a, b in zip(offsets[:-1], offsets[1:])], fps


def save_dataset(path: str | os.PathLike, trajs: list[np.ndarray], fps: float = paper.MOTION_FPS,
                 convention: str = "robot", **extra: np.ndarray) -> Path:
    """Write trajectories (list of (T, 2) deltas in degrees) in the dataset layout.

    `convention` says which signs `trajs` are in (default: the robot's, which is
    what gazed's own tools produce); it is stored, so `load_dataset` maps it
    back correctly. `extra` arrays (e.g. `stream_deg`, `markers_s`) are stored too.
    """
    if convention not in CONVENTIONS:
        raise ValueError(f"convention must be one of {CONVENTIONS}")
    arrs = [np.asarray(t, dtype=np.float64).reshape(-1, 2) for t in trajs]
    offsets = np.concatenate([[0], np.cumsum([len(a) for a in arrs])]).astype(np.int64)
    deltas = np.concatenate(arrs) if arrs else np.zeros((0, 2))
    p = Path(path)
    np.savez(p, deltas_deg=deltas, offsets=offsets, fps=np.float64(fps),
             convention=np.str_(convention), **extra)
    return p


def movements(trajs: list[np.ndarray], min_frames: int) -> list[np.ndarray]:
    """The trajectories that are real movements: at least `min_frames` frames."""
    return [t for t in trajs if len(t) >= min_frames]


def pad(trajs: list[np.ndarray], length: int = paper.TRAJ_LEN) -> np.ndarray:
    """Stack trajectories into (N, length, 2), padded with trailing zeros (the
    paper's fixed 60 frames). A longer trajectory is an error, not truncated:
    cutting it would move its end point."""
    out = np.zeros((len(trajs), length, 2))
    for i, t in enumerate(trajs):
        if len(t) > length:
            raise ValueError(f"trajectory {i} has {len(t)} frames, more than {length}")
        out[i, : len(t)] = t
    return out


def end_points(trajs: list[np.ndarray] | np.ndarray) -> np.ndarray:
    """(N, 2) end points (sum of deltas) in degrees."""
    return np.array([np.asarray(t).sum(axis=0) for t in trajs]).reshape(-1, 2)


def positions(deltas: np.ndarray) -> np.ndarray:
    """(T, 2) deltas -> (T + 1, 2) positions starting at (0, 0)."""
    d = np.asarray(deltas, dtype=np.float64)
    return np.concatenate([np.zeros((1, 2)), np.cumsum(d, axis=0)])


def sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()

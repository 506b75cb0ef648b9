"""A head trajectory as the robot plays it: absolute positions at a fixed rate."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class Trajectory:
    """(yaw, pitch) in degrees at `fps`, relative to the start pose: sample 0 is
    (0, 0), sample i is at time i / fps. HeadYaw + = left, HeadPitch + = down.

    `target` is where the trajectory ends (after clamping); `requested` is what
    was asked for; `clamped` says they differ because of the joint limits.
    """

    fps: float
    yaw: np.ndarray
    pitch: np.ndarray
    target: tuple[float, float] | None = None
    requested: tuple[float, float] | None = None
    clamped: bool = False
    notes: tuple[str, ...] = field(default=())
    seed: int | None = None          # the draw (MotionGenerator.generate), None: the model's mean

    def __post_init__(self) -> None:
        if self.yaw.shape != self.pitch.shape or self.yaw.ndim != 1:
            raise ValueError("yaw and pitch must be 1-D arrays of the same length")

    @classmethod
    def from_deltas(cls, deltas: np.ndarray, fps: float, **kw) -> "Trajectory":
        """(T, 2) per-frame changes -> T + 1 positions starting at (0, 0)."""
        d = np.asarray(deltas, dtype=np.float64).reshape(-1, 2)
        pos = np.concatenate([np.zeros((1, 2)), np.cumsum(d, axis=0)])
        return cls(fps=float(fps), yaw=pos[:, 0], pitch=pos[:, 1], **kw)

    def __len__(self) -> int:
        return len(self.yaw)

    @property
    def times(self) -> np.ndarray:
        """Seconds from the start of each sample."""
        return np.arange(len(self.yaw)) / self.fps

    @property
    def duration_s(self) -> float:
        return (len(self.yaw) - 1) / self.fps

    @property
    def positions(self) -> np.ndarray:
        """(T + 1, 2) array of (yaw, pitch)."""
        return np.stack([self.yaw, self.pitch], axis=1)

    @property
    def deltas(self) -> np.ndarray:
        """(T, 2) per-frame changes."""
        return np.diff(self.positions, axis=0)

    @property
    def end(self) -> tuple[float, float]:
        return float(self.yaw[-1]), float(self.pitch[-1])

    def settled(self, tol_deg: float = 0.25) -> "Trajectory":
        """The trajectory cut where it has arrived: after the last sample further
        than `tol_deg` from the end point, one sample that is exactly the end.

        Generated trajectories are 2 s long (the padded training length) but
        most movements arrive well before their end and then creep by a fraction
        of a degree; a robot that holds the whole 2 s skips the fixations that
        arrive during the creep. The end point is unchanged; the last step grows
        by < tol_deg.
        """
        pos = self.positions
        far = np.nonzero(np.linalg.norm(pos - pos[-1], axis=1) > tol_deg)[0]
        n = int(far[-1]) + 2 if len(far) else 1
        if n >= len(pos):
            return self
        cut = pos[:n].copy()
        cut[-1] = pos[-1]
        return Trajectory(fps=self.fps, yaw=cut[:, 0], pitch=cut[:, 1], target=self.target,
                          requested=self.requested, clamped=self.clamped, notes=self.notes, seed=self.seed)

    def offset(self, yaw0: float, pitch0: float) -> np.ndarray:
        """(T + 1, 2) absolute joint angles when started from pose (yaw0, pitch0)."""
        return self.positions + np.array([yaw0, pitch0])

    def to_json(self, with_target: bool = False) -> dict:
        d: dict = {"fps": float(self.fps),
                   "yaw": [round(float(v), 4) + 0.0 for v in self.yaw],       # + 0.0: no "-0.0"
                   "pitch": [round(float(v), 4) + 0.0 for v in self.pitch]}
        if with_target:
            d["target"] = list(self.requested if self.requested is not None else self.end)
            if self.clamped:
                d["clamped_to"] = list(self.target) if self.target is not None else list(self.end)
        if self.seed is not None:
            d["seed"] = int(self.seed)
        return d

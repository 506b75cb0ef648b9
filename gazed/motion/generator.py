"""Run-time trajectory generation: numpy only (no torch on the daemon's path).

target (yaw, pitch) in degrees, relative to the current pose
  -> normalise (alpha_yaw = 1/35, alpha_pitch = 1/25)
  -> fixation MLP -> latent z -> VAE decoder -> 60 per-frame deltas at the model's rate (30 Hz)
  -> end-point correction -> `Trajectory` of 61 absolute positions, (0, 0) first.

End-point correction (on unless `[motion] endpoint_correction = false`). The
raw decoder output ends a little off the target (the paper: ~3.7 deg; the
committed model's error on the 21 x 21 grid is in `models/motion/training.json`
and what `gazed eval motion` reports). The residual
r = target - sum(deltas) is spread over the movement in proportion to the
trajectory's own speed: delta_t += r * |delta_t| / sum_t |delta_t|. The end
point is then exact (float precision), nothing moves while the head is still,
and the added velocity has the same bell shape and timing as the movement, so
the human velocity profile and the yaw/pitch synchrony are kept; peak speed
changes by the same fraction as the amplitude. `gazed eval motion` checks both on
the grid: the end error, and the correlation of the speed profile before and
after the correction (`correction_speed_profile_corr_*` in `metrics.json`).
Chosen over latent optimisation because it is exact, closed-form and cheap.

Variability (`[motion] variability`, a scale s >= 0; 0 = the paper's
deterministic generator). A person never makes one movement twice: repeats of
one target vary in speed, duration and timing, and part of the latent code
(what the encoder gives a movement, beyond what its end point predicts)
carries that style. The fitting stores it: `latent_residuals`, each training
movement's encoder mean minus the fixation MLP's output for its end point. A
draw adds one of them, picked at random and scaled by s, to the MLP's latent:
z = MLP(target) + s * r_J. Sampling the residuals themselves (not a Gaussian
fitted to them) keeps their correlations and the collapsed dimensions at
zero; the scale is chosen on training folds (docs/motion.md). A draw is a
pure function of (target, seed): the daemon draws a new seed for every move
and writes it in the record, so any move can be generated again.

Targets outside what the model knows, on purpose:
- Joint limits: with `limits` (and the `start` pose, default (0, 0)) the
  absolute end pose start + target is clamped into the limits first; the
  trajectory then goes to the clamped target and says `clamped=True`.
- Beyond the human range (the end points of the training data, stored in the
  model as `human_min` / `human_max`, robot signs): the MLP was never
  trained there. The target is scaled into the range along its own direction
  (factor k > 1 so that target / k is on the range's box), a human trajectory
  is generated to target / k, and its positions are multiplied by k. Same
  timing and profile shape, speeds k times higher: in the human data peak
  speed rises about linearly with amplitude while the duration hardly
  changes, so this is the data's own trend extrapolated. The correction then
  lands it exactly. Even the largest relative move the Nao allows (from one
  yaw limit to the other) stays under the head's maximum joint speed
  (docs/robot.md, "Moves beyond the human range").
  With `limits` (the robot's), the end pose is clamped first, the Nao's
  yaw-dependent pitch range included (`gazed.robot.base.NAO_PITCH_BY_YAW`);
  a path that swings through a narrower part of that range on its way is cut
  by the robot backend, key by key, and says so (`clamped`).
"""

from __future__ import annotations

import json
import logging
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gazed import paper
from gazed.config import MotionConfig
from gazed.errors import GazedError
from gazed.motion.trajectory import Trajectory
from gazed.paths import models_dir

if TYPE_CHECKING:                      # the robot layer is not imported to generate
    from gazed.robot.base import JointLimits

MODEL_FILE = "motion.npz"
INFO_FILE = "training.json"
_LAYERS = ("enc", "dec", "mlp")


class ModelError(GazedError):
    """A motion model folder that is missing or unreadable."""


def _layers(arrays: dict[str, np.ndarray], prefix: str) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    i = 0
    while f"{prefix}_w{i}" in arrays:
        out.append((np.asarray(arrays[f"{prefix}_w{i}"], dtype=np.float64),
                    np.asarray(arrays[f"{prefix}_b{i}"], dtype=np.float64)))
        i += 1
    return out


def _forward(layers: list[tuple[np.ndarray, np.ndarray]], x: np.ndarray) -> np.ndarray:
    for i, (w, b) in enumerate(layers):
        x = x @ w + b
        if i < len(layers) - 1:
            np.maximum(x, 0.0, out=x)
    return x


def _mix(seed: int) -> int:
    """SplitMix64 of `seed`: a draw's residual index, the same on every machine and
    cheaper than seeding a numpy generator per move."""
    z = (seed + 0x9E3779B97F4A7C15) & 0xFFFFFFFFFFFFFFFF
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & 0xFFFFFFFFFFFFFFFF
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & 0xFFFFFFFFFFFFFFFF
    return z ^ (z >> 31)


def save_model(out_dir: str | os.PathLike, arrays: dict[str, np.ndarray], info: dict) -> Path:
    """Write the plain-array model and its JSON; returns the folder."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(d / MODEL_FILE, **arrays)
    (d / INFO_FILE).write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
    return d


def correct_endpoint(deltas: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Spread the end-point residual over (..., T, 2) deltas in proportion to
    their speed, so sum(deltas) == target (see the module docstring)."""
    d = np.asarray(deltas, dtype=np.float64)
    speed = np.linalg.norm(d, axis=-1)                          # (..., T)
    total = speed.sum(axis=-1, keepdims=True)
    # a (near) motionless raw trajectory: fall back to a minimum-jerk bell
    t = (np.arange(d.shape[-2]) + 0.5) / d.shape[-2]
    bell = 30 * t**2 * (1 - t) ** 2
    w = np.where(total > 1e-6, speed / np.maximum(total, 1e-12), bell / bell.sum())
    resid = np.asarray(target, dtype=np.float64) - d.sum(axis=-2)  # (..., 2)
    return d + w[..., None] * resid[..., None, :]


def _clamp_path(d: np.ndarray, start: tuple[float, float] | None, limits: JointLimits) -> tuple[np.ndarray, int]:
    """Hold every sample of the path inside the joints' range, not only its end:
    a human overshoot near a limit would otherwise ask the joint for more than it has.
    Returns the (T, 2) deltas of the clamped path and how many samples it moved."""
    s0 = np.asarray(start if start is not None else (0.0, 0.0), dtype=np.float64)
    pos = s0 + np.cumsum(d, axis=0)
    held = np.array([limits.clamp(float(y), float(p))[:2] for y, p in pos])
    moved = int(np.count_nonzero(np.any(np.abs(held - pos) > 1e-9, axis=1)))
    if not moved:
        return d, 0
    return np.diff(np.vstack([s0, held]), axis=0), moved


def _warn_overridden(mc: MotionConfig, arrays: dict[str, np.ndarray], gen: "MotionGenerator",
                     where: Path) -> None:
    """One warning when `[motion] fps / alpha_yaw / alpha_pitch`, set in the
    config, differ from the values the model was trained with (the model's win:
    its MLP and decoder only make sense with them). Values left at their
    defaults, and set values equal to the model's, say nothing."""
    set_keys = mc.model_fields_set
    theirs = {}
    if "fps" in arrays:
        theirs["fps"] = gen.fps
    if "alpha" in arrays:
        theirs["alpha_yaw"], theirs["alpha_pitch"] = float(gen.alpha[0]), float(gen.alpha[1])
    diff = [f"{k} = {getattr(mc, k):g} (the model's: {v:g})" for k, v in theirs.items()
            if k in set_keys and not np.isclose(getattr(mc, k), v, rtol=1e-6, atol=0.0)]
    if diff:
        logging.getLogger("gazed").warning(
            "[motion] %s ignored: %s was trained with its own value%s, which %s used",
            ", ".join(diff), where, "s" if len(diff) > 1 else "", "are" if len(diff) > 1 else "is")


def models_trained_on(sha256: str, roots: list[str | os.PathLike]) -> list[Path]:
    """Model folders (direct subfolders of `roots` with a motion.npz and a
    training.json) whose training.json `data` is exactly one file with this
    sha256: the models trained on that dataset alone. In the order of `roots`,
    then by folder name; unreadable training.json files are skipped."""
    found: list[Path] = []
    for root in roots:
        r = Path(root)
        if not r.is_dir():
            continue
        for sub in sorted(p for p in r.iterdir() if p.is_dir()):
            info_path = sub / INFO_FILE
            if not info_path.is_file() or not (sub / MODEL_FILE).is_file():
                continue
            try:
                info = json.loads(info_path.read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, json.JSONDecodeError):
                continue
            d = info.get("data") if isinstance(info, dict) else None
            if (isinstance(d, list) and len(d) == 1 and isinstance(d[0], dict)
                    and d[0].get("sha256") == sha256
                    and sub.resolve() not in {x.resolve() for x in found}):
                found.append(sub)
    return found


@dataclass
class _Plan:
    target: np.ndarray      # where the trajectory must end (after clamping)
    base: np.ndarray        # what the network is asked for (inside the human range)
    scale: float
    clamped: bool


class MotionGenerator:
    """The trained decoder and fixation MLP as numpy arrays."""

    def __init__(self, arrays: dict[str, np.ndarray], *, fps: float | None = None,
                 alpha: tuple[float, float] | None = None, endpoint_correction: bool = True,
                 info: dict | None = None, variability: float = 0.0):
        self.dec = _layers(arrays, "dec")
        self.mlp = _layers(arrays, "mlp")
        self.enc = _layers(arrays, "enc")
        if not self.dec or not self.mlp:
            raise ModelError("motion model has no decoder or fixation MLP weights")
        self.length = int(arrays["length"])
        self.latent_dim = int(arrays["latent_dim"])
        # normalisation is a property of the trained MLP: the model's own wins
        self.alpha = np.asarray(arrays["alpha"], dtype=np.float64) if "alpha" in arrays else \
            np.asarray(alpha or (paper.ALPHA_YAW, paper.ALPHA_PITCH), dtype=np.float64)
        self.fps = float(arrays["fps"]) if "fps" in arrays else float(fps or paper.MOTION_FPS)
        self.human_min = np.asarray(arrays["human_min"], dtype=np.float64)
        self.human_max = np.asarray(arrays["human_max"], dtype=np.float64)
        if (self.dec[0][0].shape[0] != self.latent_dim or self.mlp[-1][0].shape[1] != self.latent_dim
                or self.mlp[0][0].shape[0] != 2 or self.dec[-1][0].shape[1] != 2 * self.length):
            raise ValueError("layer shapes do not match latent_dim/length")
        self.endpoint_correction = endpoint_correction
        self.info = info or {}
        res = arrays.get("latent_residuals")
        self.residuals = None if res is None else np.asarray(res, dtype=np.float64).reshape(-1, self.latent_dim)
        self.variability = self._usable(variability)

    def _usable(self, variability: float) -> float:
        """`variability` as this model can apply it: 0 without stored residuals."""
        if variability < 0:
            raise ValueError("variability must be >= 0")
        return float(variability) if self.residuals is not None and len(self.residuals) else 0.0

    # ---- loading ---------------------------------------------------------
    @classmethod
    def load(cls, path: str | os.PathLike | None = None, motion_config: MotionConfig | None = None,
             models: str = "models") -> "MotionGenerator":
        """Load a model folder (or its motion.npz). `path=None`: `models/<[motion] model>`."""
        mc = motion_config or MotionConfig()
        p = Path(path) if path is not None else models_dir(models) / mc.model
        f = p / MODEL_FILE if p.is_dir() else p
        try:
            with np.load(f, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except FileNotFoundError:
            raise ModelError(f"{f}: no motion model (train one with `gazed train motion`)") from None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
            raise ModelError(f"{f}: unreadable motion model ({err})") from None
        info_path = f.parent / INFO_FILE
        try:
            info = json.loads(info_path.read_text(encoding="utf-8")) if info_path.exists() else {}
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ModelError(f"{info_path}: unreadable ({err.__class__.__name__})") from None
        try:
            gen = cls(arrays, fps=mc.fps, alpha=(mc.alpha_yaw, mc.alpha_pitch),
                      endpoint_correction=mc.endpoint_correction, info=info, variability=mc.variability)
        except KeyError as err:
            raise ModelError(f"{f}: motion model lacks {err}") from None
        except ValueError as err:
            raise ModelError(f"{f}: inconsistent motion model ({err})") from None
        _warn_overridden(mc, arrays, gen, f.parent if f.name == MODEL_FILE else f)
        if mc.variability > 0 and gen.residuals is None:
            logging.getLogger("gazed").warning(
                "[motion] variability = %g ignored: %s has no latent_residuals (train it again with "
                "`gazed train motion`); every move to a target is the same", mc.variability, f)
        return gen

    def with_variability(self, variability: float) -> "MotionGenerator":
        """The same networks with another variability scale (evaluation, the operator)."""
        other = object.__new__(MotionGenerator)
        other.__dict__.update(self.__dict__)
        other.variability = self._usable(variability)
        return other

    # ---- the networks ----------------------------------------------------
    def latent(self, targets_deg: np.ndarray) -> np.ndarray:
        """(K, 2) targets in degrees -> (K, latent) from the fixation MLP."""
        return _forward(self.mlp, np.asarray(targets_deg, dtype=np.float64).reshape(-1, 2) * self.alpha)

    def decode(self, z: np.ndarray) -> np.ndarray:
        """(K, latent) -> (K, length, 2) deltas in degrees."""
        return _forward(self.dec, np.asarray(z, dtype=np.float64).reshape(-1, self.latent_dim)
                        ).reshape(-1, self.length, 2)

    def encode(self, deltas: np.ndarray) -> np.ndarray:
        """(K, length, 2) deltas -> (K, latent) latent means (evaluation only)."""
        if not self.enc:
            raise ModelError("this motion model was saved without its encoder")
        h = _forward(self.enc, np.asarray(deltas, dtype=np.float64).reshape(len(deltas), -1))
        return h[:, : self.latent_dim]

    def style(self, seeds) -> np.ndarray:
        """(K, latent) latent offsets of the draws `seeds` (one int, or None, each):
        variability x a stored residual picked by the seed; 0 for None or when
        the model has no variability."""
        seeds = list(seeds)
        out = np.zeros((len(seeds), self.latent_dim))
        if self.variability <= 0 or self.residuals is None:
            return out
        for i, seed in enumerate(seeds):
            if seed is not None:
                out[i] = self.variability * self.residuals[_mix(int(seed)) % len(self.residuals)]
        return out

    def raw_deltas(self, targets_deg: np.ndarray, seeds=None) -> np.ndarray:
        """The paper's generator, no correction: (K, 2) -> (K, length, 2);
        `seeds` (K ints or Nones) draws with the model's variability."""
        z = self.latent(targets_deg)
        if seeds is not None:
            z = z + self.style(seeds)
        return self.decode(z)

    def sample_prior(self, n: int, seed: int = 0) -> np.ndarray:
        """(n, length, 2) deltas decoded from z ~ N(0, I)."""
        z = np.random.default_rng(seed).standard_normal((n, self.latent_dim))
        return self.decode(z)

    # ---- planning and generation -------------------------------------------
    def _plan(self, yaw: float, pitch: float, start: tuple[float, float] | None,
              limits: JointLimits | None) -> _Plan:
        target = np.array([yaw, pitch], dtype=np.float64)
        if not np.all(np.isfinite(target)):
            raise ValueError(f"target must be finite numbers, got ({yaw}, {pitch})")
        clamped = False
        if limits is not None:
            s0 = np.asarray(start if start is not None else (0.0, 0.0), dtype=np.float64)
            y, p, clamped = limits.clamp(float(s0[0] + target[0]), float(s0[1] + target[1]))
            target = np.array([y, p]) - s0
        bound = np.where(target >= 0, self.human_max, self.human_min)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(bound != 0, target / bound, 0.0)
        scale = max(1.0, float(ratio.max()))
        return _Plan(target=target, base=target / scale, scale=scale, clamped=clamped)

    def generate_deltas(self, targets_deg: np.ndarray, *, correct: bool | None = None, seeds=None) -> np.ndarray:
        """Vectorised core: (K, 2) relative targets -> (K, length, 2) deltas,
        range-scaled and (by default) end-point corrected. No joint limits.
        `seeds`: one draw seed (or None) per target, as `generate`'s."""
        t = np.asarray(targets_deg, dtype=np.float64).reshape(-1, 2)
        plans = [self._plan(a, b, None, None) for a, b in t]
        base = np.array([p.base for p in plans]).reshape(-1, 2)
        scale = np.array([p.scale for p in plans])
        if seeds is not None and len(list(seeds)) != len(t):
            raise ValueError("one seed per target")
        d = self.raw_deltas(base, seeds) * scale[:, None, None]
        if self.endpoint_correction if correct is None else correct:
            d = correct_endpoint(d, t)
        return d

    def generate(self, yaw_deg: float, pitch_deg: float, *, start: tuple[float, float] | None = None,
                 limits: JointLimits | None = None, correct: bool | None = None,
                 seed: int | None = None) -> Trajectory:
        """A trajectory to the relative target (yaw_deg, pitch_deg), HeadYaw + =
        left, HeadPitch + = down: absolute positions at `self.fps` (30 Hz) from (0, 0).
        `limits` (a `gazed.robot.base.JointLimits`) with the current `start`
        pose clamps the end pose into the joints' range first. `seed` picks the
        draw (module doc, "Variability"); None gives the model's mean movement."""
        plan = self._plan(float(yaw_deg), float(pitch_deg), start, limits)
        d = _forward(self.mlp, plan.base[None, :] * self.alpha)
        if seed is not None and self.variability > 0:
            d = d + self.style([seed])
        d = _forward(self.dec, d).reshape(self.length, 2)
        if plan.scale != 1.0:
            d = d * plan.scale
        if self.endpoint_correction if correct is None else correct:
            d = correct_endpoint(d, plan.target)
        notes = []
        if plan.clamped:
            notes.append("target clamped to the joint limits")
        if plan.scale > 1.0:
            notes.append(f"beyond the human range: human trajectory scaled x{plan.scale:.2f}")
        path_clamped = 0
        if limits is not None:
            d, path_clamped = _clamp_path(d, start, limits)
            if path_clamped:
                notes.append(f"overshoot held at the joint limits on {path_clamped} sample(s)")
        return Trajectory.from_deltas(d, self.fps, target=(float(plan.target[0]), float(plan.target[1])),
                                      requested=(float(yaw_deg), float(pitch_deg)),
                                      clamped=plan.clamped, notes=tuple(notes),
                                      seed=seed if self.variability > 0 else None)


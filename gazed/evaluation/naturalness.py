"""`gazed eval naturalness`: how human-like the head moves when the robot EXECUTES
each controller, measured on the simulated Nao head's encoders.

The paper's claim is about what the robot does, not about the generated
curves: its default controller (`setAngles` with a speed fraction, each joint
interpolated on its own) ends the pitch before the yaw, the VAE's trajectories
keep the human coordination. So both controllers drive the same
`SimulatedHead` the dry-run and the fake Nao use (joint limits, speed cap,
servo lag), in simulated time, ALMotion's 20 ms control cycle:

- VAE: `MotionGenerator.generate(...)` from the measured pose, cut where it
  has settled, and played as the daemon's `Robot.play` does (`[robot] play`:
  one timed interpolation by default, or its 30 Hz samples streamed as
  set-points when each is due);
- baseline: one `setAngles`-style command with
  `[motion] baseline_speed_fraction` (what the daemon's `Robot.move_to` does);

and the encoder readings (one per control cycle) are resampled to the human
data's 30 Hz, so speeds and smoothness are differentiated at the same rate as
the human recordings. Every measure comes from `gazed.motion.metrics`.

Targets: every human movement's own end point (so each set has the same
amplitudes and directions as the human set and the distances below compare
like with like), clamped to the joint limits, plus a grid on the normalised
box [-1, 1]^2 (+-35 deg yaw, +-25 deg pitch) as a second, uniform set.

Distance to the human set, per controller:
- per measure, the two-sample Kolmogorov-Smirnov statistic (scale-free, 0..1,
  comparable across measures) and the Wasserstein-1 distance (in the measure's
  unit, so "0.2 s" reads directly);
- one energy distance on the vector (amplitude, peak speed, duration, SPARC,
  time to peak, peak/mean), each standardised by the human mean and s.d.: it is
  multivariate, so it also sees the coupling of peak speed and duration with
  amplitude (the main sequence), which per-measure distances cannot; the end-time
  asynchrony is left out of it because it is undefined for movements along one
  axis (reported per measure instead). Its scale: the same distance between two
  random halves of the human set (`human_split_half`).

The figures are drawn from the same results by `gazed.evaluation.plots.naturalness`;
the command (`gazed.commands.eval_naturalness.run`) computes, draws and writes the files.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gazed import paper
from gazed.config import Config
from gazed.evaluation.motion import MovementSet
from gazed.motion import data, metrics
from gazed.motion.generator import MotionGenerator
from gazed.robot.base import NAO_HEAD, JointLimits
from gazed.robot.sim import SimulatedHead

CONTROL_CYCLE_S = 0.02    # ALMotion's control cycle (and the fake Nao's): one encoder reading each
SETTLE_TOL_DEG = 0.05     # a move has ended when the head is this close to its target ...
TAIL_S = 0.2              # ... then this much stillness is kept in the log
MAX_MOVE_S = 10.0         # give up on a move after this long (simulated seconds)
GRID = (7, 5)             # yaw x pitch points of the grid target set
ENERGY_FEATURES = ("amplitude_deg", "peak_speed_dps", "duration_s", "sparc", "time_to_peak", "peak_to_mean")
CONTROLLERS = ("vae", "baseline")


@dataclass(frozen=True)
class Command:
    """One call to the head at simulated time `t`: a streamed set-point
    (`speed_fraction=None`) or a setAngles-style target."""

    t: float
    yaw: float
    pitch: float
    speed_fraction: float | None = None


@dataclass(frozen=True)
class Execution:
    """What the encoders read while the head executed one move."""

    target: tuple[float, float]     # absolute, clamped to the joint limits
    t: np.ndarray                   # s, one reading per control cycle, t[0] = 0 (before any command)
    yaw: np.ndarray                 # measured, degrees
    pitch: np.ndarray
    planned: np.ndarray | None = None   # (T, 2) the VAE's absolute set-points ...
    planned_fps: float = paper.MOTION_FPS  # ... at the motion model's rate

    def resampled(self, fps: float) -> tuple[np.ndarray, np.ndarray]:
        """The encoder log linearly resampled to `fps` (the human data's rate)."""
        grid = np.arange(0.0, self.t[-1] + 1e-9, 1.0 / fps)
        return np.interp(grid, self.t, self.yaw), np.interp(grid, self.t, self.pitch)

    @property
    def end_error_deg(self) -> float:
        """Distance of the last encoder reading from the (clamped) target."""
        return float(math.hypot(self.yaw[-1] - self.target[0], self.pitch[-1] - self.target[1]))


def make_head(config: Config, start: tuple[float, float] = (0.0, 0.0),
              limits: JointLimits = NAO_HEAD) -> SimulatedHead:
    """The simulated head with the configured speed cap and servo lag (as `gazed --dry-run`)."""
    r = config.robot
    return SimulatedHead(limits, r.speed_limit_dps, r.servo_lag_s, start[0], start[1], stiffness=1.0)


def execute(head: SimulatedHead, commands: Sequence[Command], *, cycle: float = CONTROL_CYCLE_S,
            settle_tol: float = SETTLE_TOL_DEG, tail_s: float = TAIL_S,
            max_s: float = MAX_MOVE_S) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run `commands` (times relative to now) on `head` in simulated time.

    A command takes effect when it arrives; the encoders are read once per
    control cycle. Stops `tail_s` after the last command has been sent and the
    head has settled on its target (or after `max_s`). Returns (t, yaw, pitch).
    """
    cmds = sorted(commands, key=lambda c: c.t)
    t0 = head.t
    ts, ys, ps = [0.0], [head.measured()[0]], [head.measured()[1]]
    i, k, settled_at = 0, 0, None
    while True:
        k += 1
        tick = k * cycle
        while i < len(cmds) and cmds[i].t <= tick:
            head.step(max(0.0, t0 + cmds[i].t - head.t))
            head.command(cmds[i].yaw, cmds[i].pitch, cmds[i].speed_fraction)
            i += 1
        head.step(max(0.0, t0 + tick - head.t))
        y, p = head.measured()
        ts.append(tick)
        ys.append(y)
        ps.append(p)
        if i == len(cmds) and settled_at is None and head.settled(settle_tol):
            settled_at = tick
        if (settled_at is not None and tick >= settled_at + tail_s - 1e-9) or tick >= max_s:
            break
    return np.array(ts), np.array(ys), np.array(ps)


def execute_vae(gen: MotionGenerator, head: SimulatedHead, target: tuple[float, float], *,
                play: str = "stream", settle_tol_deg: float | None = None, seed: int | None = None) -> Execution:
    """Generate a trajectory (draw `seed`) from the head's measured pose to the absolute
    `target` and play it as the daemon does: cut where it has settled
    (`settle_tol_deg`, as `[motion] settle_tol_deg`), then `play_path`."""
    y0, p0 = head.measured()
    traj = gen.generate(target[0] - y0, target[1] - p0, start=(y0, p0), limits=head.limits, seed=seed)
    if settle_tol_deg is not None:
        traj = traj.settled(settle_tol_deg)
    return play_path(head, traj.offset(y0, p0), traj.fps, target, play=play)


def play_path(head: SimulatedHead, pos: np.ndarray, fps: float, target: tuple[float, float], *,
              play: str = "stream") -> Execution:
    """Play (T, 2) absolute set-points at `fps` on `head`, as the daemon's `Robot.play`:
    either streamed, one per sample when it is due (`play="stream"`), or handed to
    the robot as one timed interpolation (`"interpolation"`, `Robot.play`'s default)."""
    times = np.arange(len(pos)) / fps
    if play == "interpolation":
        keys_t = [float(t) for t in times[1:]]
        head.interpolate(list(zip(keys_t, pos[1:, 0].tolist())), list(zip(keys_t, pos[1:, 1].tolist())))
        t, y, p = execute(head, [])
    else:
        cmds = [Command(float(t), float(a), float(b)) for t, (a, b) in zip(times, pos)]
        t, y, p = execute(head, cmds)
    ty, tp, _ = head.limits.clamp(*target)
    return Execution((ty, tp), t, y, p, planned=pos, planned_fps=fps)


def execute_baseline(head: SimulatedHead, target: tuple[float, float], speed_fraction: float) -> Execution:
    """The robot's own controller: one setAngles to the target at
    `speed_fraction` of each joint's maximum speed, each joint on its own."""
    ty, tp, _ = head.limits.clamp(*target)
    t, y, p = execute(head, [Command(0.0, ty, tp, speed_fraction)])
    return Execution((ty, tp), t, y, p)


def grid_targets(n_yaw: int, n_pitch: int, alpha: Sequence[float]) -> np.ndarray:
    """(K, 2) targets on the normalised box [-1, 1]^2, without the centre (no move)."""
    yy, pp = np.meshgrid(np.linspace(-1, 1, n_yaw) / alpha[0], np.linspace(-1, 1, n_pitch) / alpha[1])
    t = np.stack([yy.ravel(), pp.ravel()], axis=1)
    return t[np.linalg.norm(t, axis=1) > 1e-9]


# ------------------------------------------------------------------ numbers
def _stats(x) -> dict[str, float]:
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    if not len(x):
        return {"n": 0, "median": float("nan"), "q25": float("nan"), "q75": float("nan")}
    return {"n": int(len(x)), "median": float(np.median(x)),
            "q25": float(np.percentile(x, 25)), "q75": float(np.percentile(x, 75))}


def synchrony(table: dict[str, np.ndarray], fps: float) -> dict[str, float]:
    """End-time difference pitch - yaw (s) over movements where both axes move
    > 5 deg: median, quartiles, and the share where the pitch ends more than
    one frame before / after the yaw."""
    a = table["end_asynchrony_s"]
    a = a[np.isfinite(a)]
    out = _stats(a)
    out["share_pitch_first"] = float(np.mean(a < -1.0 / fps)) if len(a) else float("nan")
    out["share_yaw_first"] = float(np.mean(a > 1.0 / fps)) if len(a) else float("nan")
    return out


def _standardised(table: dict[str, np.ndarray], ref: dict[str, np.ndarray]) -> np.ndarray:
    cols = []
    for k in ENERGY_FEATURES:
        r = ref[k][np.isfinite(ref[k])]
        sd = float(r.std()) or 1.0
        cols.append((table[k] - float(r.mean())) / sd)
    return np.stack(cols, axis=1)


def distances(table: dict[str, np.ndarray], human: dict[str, np.ndarray]) -> dict:
    """Per-measure KS and Wasserstein-1 to the human set, and the energy distance
    of the standardised feature vector (see the module docstring)."""
    per = {k: {"ks": metrics.ks_statistic(table[k], human[k]),
               "wasserstein": metrics.wasserstein_1d(table[k], human[k])} for k in metrics.FEATURES}
    return {"per_measure": per,
            "energy": metrics.energy_distance(_standardised(table, human), _standardised(human, human))}


def human_split_half(human: dict[str, np.ndarray], repeats: int = 20, seed: int = 0) -> float:
    """Median energy distance between two random halves of the human set: the
    distance that means "as alike as the human data is to itself"."""
    x = _standardised(human, human)
    rng = np.random.default_rng(seed)
    ds = []
    for _ in range(repeats):
        idx = rng.permutation(len(x))
        ds.append(metrics.energy_distance(x[idx[: len(x) // 2]], x[idx[len(x) // 2:]]))
    return float(np.median(ds))


def summary(table: dict[str, np.ndarray], fps: float) -> dict:
    """Per-measure medians and quartiles, the main-sequence line, the synchrony."""
    out: dict = {"n": int(len(table["amplitude_deg"]))}
    out["measures"] = {k: _stats(table[k]) for k in metrics.FEATURES}
    slope, icpt = metrics.main_sequence_fit(table["amplitude_deg"], table["peak_speed_dps"])
    out["main_sequence"] = {"slope_dps_per_deg": slope, "intercept_dps": icpt}
    dslope, dicpt = metrics.main_sequence_fit(table["amplitude_deg"], table["duration_s"])  # a line fit
    out["duration_line"] = {"slope_s_per_deg": dslope, "intercept_s": dicpt}
    out["end_time_pitch_minus_yaw_s"] = synchrony(table, fps)
    return out


def paired(table: dict[str, np.ndarray], human: dict[str, np.ndarray]) -> dict:
    """Movement by movement against the human movement to the same end point:
    median |log ratio| of peak speed and of duration, median |difference| of
    the end-time asynchrony."""
    def logratio(k):
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.abs(np.log(table[k] / human[k]))
        return float(np.nanmedian(r[np.isfinite(r)])) if np.isfinite(r).any() else float("nan")

    d = np.abs(table["end_asynchrony_s"] - human["end_asynchrony_s"])
    return {"peak_speed_abs_log_ratio_median": logratio("peak_speed_dps"),
            "duration_abs_log_ratio_median": logratio("duration_s"),
            "end_asynchrony_abs_diff_median_s": float(np.nanmedian(d)) if np.isfinite(d).any() else float("nan")}


@dataclass(frozen=True)
class ControllerRun:
    """The executed moves of one controller on one target set."""

    executions: list[Execution]
    movements: MovementSet           # the encoder logs resampled to fps, start subtracted


@dataclass(frozen=True)
class NaturalnessEvaluation:
    """Everything the evaluation found: `numbers` goes to metrics.json, the
    rest is what the figures draw."""

    numbers: dict[str, Any]
    fps: float
    human: MovementSet                          # the recorded human movements
    planned: MovementSet                        # the VAE's trajectories to their end points, not executed
    targets: dict[str, np.ndarray]              # target set ("human_end_points", "grid") -> (K, 2) degrees
    runs: dict[str, dict[str, ControllerRun]]   # controller -> target set -> its run


def _run_set(controller: str, targets: np.ndarray, gen: MotionGenerator, config: Config, fps: float,
             start: tuple[float, float], progress=None) -> ControllerRun:
    exes, moves = [], []
    for i, (y, p) in enumerate(targets):
        head = make_head(config, start)
        tgt = (float(start[0] + y), float(start[1] + p))
        if controller == "vae":             # draw i: a new movement each, as the daemon's moves are
            ex = execute_vae(gen, head, tgt, play=config.robot.play,
                             settle_tol_deg=config.motion.settle_tol_deg, seed=i)
        else:
            ex = execute_baseline(head, tgt, config.motion.baseline_speed_fraction)
        yy, pp = ex.resampled(fps)
        exes.append(ex)
        moves.append((yy - yy[0], pp - pp[0]))
        if progress is not None:
            progress.update(1)
    return ControllerRun(exes, MovementSet.of(moves, fps))


def evaluate(gen: MotionGenerator, config: Config, human: list[np.ndarray], fps: float, *,
             grid: tuple[int, int] = GRID, start: tuple[float, float] = (0.0, 0.0),
             progress=None) -> NaturalnessEvaluation:
    """Execute both controllers on both target sets and measure them against the human movements."""
    moves = data.movements(human, config.train.min_frames)
    human_set = MovementSet.from_deltas(moves, fps)
    human_tab = human_set.table
    sets = {"human_end_points": data.end_points(moves),
            "grid": grid_targets(grid[0], grid[1], gen.alpha)}
    # the generated trajectories themselves (not executed), to the same end points
    ends = sets["human_end_points"]
    planned = MovementSet.from_deltas(gen.generate_deltas(ends, correct=True, seeds=range(len(ends))), fps)
    planned_tab = planned.table

    runs: dict[str, dict[str, ControllerRun]] = {}
    for set_name, targets in sets.items():
        for c in CONTROLLERS:
            runs.setdefault(c, {})[set_name] = _run_set(c, targets, gen, config, fps, start, progress)

    res: dict[str, Any] = {}
    controllers: dict = {"human": summary(human_tab, fps)}
    controllers["human"]["source"] = "the recorded human movements (no robot)"
    for c in CONTROLLERS:
        main = runs[c]["human_end_points"]
        g = runs[c]["grid"]
        errs = np.array([e.end_error_deg for e in main.executions + g.executions])
        main_tab, grid_tab = main.movements.table, g.movements.table
        controllers[c] = {
            "targets": "the human movements' end points (the grid set under 'grid')",
            **summary(main_tab, fps),
            "vs_human": {**distances(main_tab, human_tab), "paired": paired(main_tab, human_tab)},
            "executed_end_error_deg": {"median": float(np.median(errs)), "max": float(errs.max())},
            "grid": summary(grid_tab, fps),
        }
        controllers[c]["grid"]["vs_human"] = distances(grid_tab, human_tab)
    controllers["vae_planned"] = {**summary(planned_tab, fps),
                                  "vs_human": distances(planned_tab, human_tab),
                                  "source": "the VAE's trajectories as generated, before the robot"}
    res["controllers"] = controllers
    res["human_split_half_energy"] = human_split_half(human_tab)
    res["end_time_pitch_minus_yaw_median_s"] = {
        k: controllers[k]["end_time_pitch_minus_yaw_s"]["median"] for k in ("human", "vae", "baseline")}
    res["energy_distance_to_human"] = {k: controllers[k]["vs_human"]["energy"]
                                       for k in ("vae", "baseline", "vae_planned")}
    res["targets"] = {"human_end_points": int(len(sets["human_end_points"])),
                      "grid": f"{grid[0]} x {grid[1]} on the normalised box [-1, 1]^2 without its centre "
                              f"({len(sets['grid'])} targets)",
                      "start_pose_deg": list(start)}
    r = config.robot
    res["simulator"] = {"what": "gazed.robot.sim.SimulatedHead (as gazed --dry-run and gazed fake-robot)",
                        "control_cycle_s": CONTROL_CYCLE_S, "servo_lag_s": r.servo_lag_s,
                        "speed_limit_dps": r.speed_limit_dps,
                        "joint_limits_deg": NAO_HEAD.describe(),
                        "encoders_resampled_to_fps": fps}
    res["baseline_speed_fraction"] = config.motion.baseline_speed_fraction
    res["distances"] = ("per measure: Kolmogorov-Smirnov statistic (0..1) and Wasserstein-1 (measure's unit); "
                        "energy: energy distance of the standardised vector " + ", ".join(ENERGY_FEATURES)
                        + " (human mean/s.d.); human_split_half_energy is its value between two halves "
                        "of the human set")
    res["n_human_movements"] = len(moves)
    return NaturalnessEvaluation(res, fps, human_set, planned, sets, runs)

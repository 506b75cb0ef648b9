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
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gazed import paper
from gazed.config import Config
from gazed.evaluation.figures import save as save_figure
from gazed.jsonsafe import json_safe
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
                play: str = "stream", settle_tol_deg: float | None = None) -> Execution:
    """Generate a trajectory from the head's measured pose to the absolute
    `target` and play it as the daemon does: cut where it has settled
    (`settle_tol_deg`, as `[motion] settle_tol_deg`), then either streamed as
    set-points, one per sample when it is due (`play="stream"`), or handed to
    the robot as one timed interpolation (`"interpolation"`, `Robot.play`'s
    default)."""
    y0, p0 = head.measured()
    traj = gen.generate(target[0] - y0, target[1] - p0, start=(y0, p0), limits=head.limits)
    if settle_tol_deg is not None:
        traj = traj.settled(settle_tol_deg)
    pos = traj.offset(y0, p0)
    if play == "interpolation":
        keys_t = [float(t) for t in traj.times[1:]]
        head.interpolate(list(zip(keys_t, pos[1:, 0].tolist())), list(zip(keys_t, pos[1:, 1].tolist())))
        t, y, p = execute(head, [])
    else:
        cmds = [Command(float(t), float(a), float(b)) for t, (a, b) in zip(traj.times, pos)]
        t, y, p = execute(head, cmds)
    ty, tp, _ = head.limits.clamp(*target)
    return Execution((ty, tp), t, y, p, planned=pos, planned_fps=traj.fps)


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
def _table(moves: Sequence[tuple[np.ndarray, np.ndarray]], fps: float) -> dict[str, np.ndarray]:
    return metrics.feature_table(list(moves), fps)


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


@dataclass
class _Set:
    """The executed moves of one controller on one target set."""

    executions: list[Execution]
    moves: list[tuple[np.ndarray, np.ndarray]]   # resampled to fps, start subtracted
    table: dict[str, np.ndarray]


def _run_set(controller: str, targets: np.ndarray, gen: MotionGenerator, config: Config, fps: float,
             start: tuple[float, float], progress=None) -> _Set:
    exes, moves = [], []
    for y, p in targets:
        head = make_head(config, start)
        tgt = (float(start[0] + y), float(start[1] + p))
        if controller == "vae":
            ex = execute_vae(gen, head, tgt, play=config.robot.play,
                             settle_tol_deg=config.motion.settle_tol_deg)
        else:
            ex = execute_baseline(head, tgt, config.motion.baseline_speed_fraction)
        yy, pp = ex.resampled(fps)
        exes.append(ex)
        moves.append((yy - yy[0], pp - pp[0]))
        if progress is not None:
            progress.update(1)
    return _Set(exes, moves, _table(moves, fps))


def evaluate(gen: MotionGenerator, config: Config, human: list[np.ndarray], fps: float, *,
             grid: tuple[int, int] = GRID, start: tuple[float, float] = (0.0, 0.0), progress=None) -> dict:
    """Every number (and, under "_", the arrays for the figures)."""
    moves = data.movements(human, config.train.min_frames)
    human_pos = [data.positions(d) for d in moves]
    human_moves = [(p[:, 0], p[:, 1]) for p in human_pos]
    human_tab = _table(human_moves, fps)
    sets = {"human_end_points": data.end_points(moves),
            "grid": grid_targets(grid[0], grid[1], gen.alpha)}
    # the generated trajectories themselves (not executed), to the same end points
    planned = gen.generate_deltas(sets["human_end_points"], correct=True)
    planned_moves = [(p[:, 0], p[:, 1]) for p in (data.positions(d) for d in planned)]
    planned_tab = _table(planned_moves, fps)

    res: dict = {"_": {"human": human_moves, "human_tab": human_tab, "planned_tab": planned_tab,
                       "planned": planned_moves, "targets_main": sets["human_end_points"],
                       "targets_grid": sets["grid"]}}
    runs: dict[str, dict[str, _Set]] = {}
    for set_name, targets in sets.items():
        for c in CONTROLLERS:
            runs.setdefault(c, {})[set_name] = _run_set(c, targets, gen, config, fps, start, progress)
    res["_"]["runs"] = runs

    controllers: dict = {"human": summary(human_tab, fps)}
    controllers["human"]["source"] = "the recorded human movements (no robot)"
    for c in CONTROLLERS:
        main = runs[c]["human_end_points"]
        g = runs[c]["grid"]
        errs = np.array([e.end_error_deg for e in main.executions + g.executions])
        controllers[c] = {
            "targets": "the human movements' end points (the grid set under 'grid')",
            **summary(main.table, fps),
            "vs_human": {**distances(main.table, human_tab), "paired": paired(main.table, human_tab)},
            "executed_end_error_deg": {"median": float(np.median(errs)), "max": float(errs.max())},
            "grid": summary(g.table, fps),
        }
        controllers[c]["grid"]["vs_human"] = distances(g.table, human_tab)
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
    return res


# ------------------------------------------------------------------ figures
COLORS = {"human": "k", "vae": "tab:blue", "baseline": "tab:red", "vae_planned": "tab:cyan"}
LABELS = {"human": "human recordings", "vae": "VAE, executed", "baseline": "baseline (setAngles), executed",
          "vae_planned": "VAE, as generated"}


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"font.size": 9, "axes.titlesize": 10})
    return plt


def _example_index(targets: np.ndarray) -> int:
    """A target like the paper's case study: a large yaw, a small but real pitch."""
    score = np.abs(targets[:, 0]) - 2.0 * np.abs(np.abs(targets[:, 1]) - 10.0)
    return int(np.argmax(score))


def fig_naturalness(path: Path, res: dict, fps: float, dpi: int = 100) -> None:
    """One 2 x 3 summary figure: main sequence, duration, synchrony, velocity
    profile, smoothness, and one executed example (yaw and pitch against time)."""
    plt = _plt()
    a = res["_"]
    tabs = {"human": a["human_tab"], "vae": a["runs"]["vae"]["human_end_points"].table,
            "baseline": a["runs"]["baseline"]["human_end_points"].table}
    moves = {"human": a["human"], "vae": a["runs"]["vae"]["human_end_points"].moves,
             "baseline": a["runs"]["baseline"]["human_end_points"].moves}
    fig, axs = plt.subplots(2, 3, figsize=(14, 8.2))
    (ms, du, sy), (vp, sm, ex) = axs
    for k, tab in tabs.items():
        col, lab = COLORS[k], LABELS[k]
        size = 10 if k == "human" else 7
        ms.scatter(tab["amplitude_deg"], tab["peak_speed_dps"], s=size, color=col, alpha=0.55, label=lab)
        du.scatter(tab["amplitude_deg"], tab["duration_s"], s=size, color=col, alpha=0.55, label=lab)
        asy = tab["end_asynchrony_s"][np.isfinite(tab["end_asynchrony_s"])]
        sy.hist(asy, bins=np.linspace(-1.2, 1.2, 49), histtype="step", lw=1.6, color=col,
                label=f"{lab}: median {np.median(asy):+.2f} s" if len(asy) else lab)
        sp = tab["sparc"][np.isfinite(tab["sparc"])]
        sm.hist(sp, bins=np.linspace(-2.4, -1.1, 40), histtype="step", lw=1.6, color=col,
                label=f"{lab}: median {np.median(sp):.2f}" if len(sp) else lab)
        prof = np.array([metrics.velocity_profile(y, p, fps) for y, p in moves[k]])
        u = np.linspace(0, 1, prof.shape[1])
        vp.plot(u, np.nanmedian(prof, axis=0), color=col, lw=2, label=lab)
        vp.fill_between(u, np.nanpercentile(prof, 25, axis=0), np.nanpercentile(prof, 75, axis=0),
                        color=col, alpha=0.15)
    sy.axvline(0, color="0.5", lw=0.8)
    ms.set(title="main sequence: peak speed vs amplitude", xlabel="amplitude (deg)", ylabel="peak speed (deg/s)")
    du.set(title="duration (speed > 10 % of peak) vs amplitude", xlabel="amplitude (deg)", ylabel="duration (s)")
    sy.set(title="end-time synchrony: pitch end - yaw end\n(movements with both axes > 5 deg)",
           xlabel="s  (< 0: the pitch finishes first)", ylabel="movements")
    vp.set(title="velocity profile: median and 25-75 %", xlabel="fraction of the movement", ylabel="speed / peak")
    sm.set(title="smoothness: spectral arc length (nearer 0 = smoother)", xlabel="SPARC", ylabel="movements")
    # one executed example
    targets = res["_"]["targets_main"]
    i = _example_index(targets)
    for c, ls in (("vae", "-"), ("baseline", "-")):
        e = a["runs"][c]["human_end_points"].executions[i]
        ex.plot(e.t, e.yaw, color=COLORS[c], ls=ls, lw=1.8, label=f"{LABELS[c]}: yaw")
        ex.plot(e.t, e.pitch, color=COLORS[c], ls="--", lw=1.8, label=f"{LABELS[c]}: pitch")
    hy, hp = a["human"][i]
    th = np.arange(len(hy)) / fps
    ex.plot(th, hy, color="k", lw=1.2, alpha=0.7, label="human: yaw")
    ex.plot(th, hp, color="k", ls="--", lw=1.2, alpha=0.7, label="human: pitch")
    ex.set(title=f"example: target yaw {targets[i, 0]:+.0f}, pitch {targets[i, 1]:+.0f} deg (encoders)",
           xlabel="s", ylabel="deg")
    for ax in axs.ravel():
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    med = res["end_time_pitch_minus_yaw_median_s"]
    en = res["energy_distance_to_human"]
    fig.suptitle("Naturalness on the simulated Nao head: median pitch-yaw end time "
                 f"human {med['human']:+.2f} s, VAE {med['vae']:+.2f} s, baseline {med['baseline']:+.2f} s; "
                 f"energy distance to human: VAE {en['vae']:.2f}, baseline {en['baseline']:.2f} "
                 f"(human halves {res['human_split_half_energy']:.2f})", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi)
    plt.close(fig)


def fig_examples(path: Path, res: dict, n: int = 6, dpi: int = 100) -> None:
    """Executed yaw and pitch over time for a few grid targets, both controllers:
    the baseline's joints each stop on their own, the VAE's end together."""
    plt = _plt()
    runs = res["_"]["runs"]
    targets = res["_"]["targets_grid"]
    # the corners and edges of the box, where both joints move a lot
    order = np.argsort(-(np.abs(targets[:, 0] * paper.ALPHA_YAW) + np.abs(targets[:, 1] * paper.ALPHA_PITCH)),
                       kind="stable")
    pick = [int(j) for j in order[: max(1, n)]]
    fig, axs = plt.subplots(2, (len(pick) + 1) // 2, figsize=(4.2 * ((len(pick) + 1) // 2), 6.5), squeeze=False)
    for ax, i in zip(axs.ravel(), pick):
        for c in CONTROLLERS:
            e = runs[c]["grid"].executions[i]
            ax.plot(e.t, e.yaw, color=COLORS[c], lw=1.6, label=f"{c}: yaw")
            ax.plot(e.t, e.pitch, color=COLORS[c], ls="--", lw=1.6, label=f"{c}: pitch")
            if e.planned is not None:
                tp = np.arange(len(e.planned)) / e.planned_fps
                ax.plot(tp, e.planned[:, 0], color=COLORS[c], lw=0.8, alpha=0.5, ls=":")
                ax.plot(tp, e.planned[:, 1], color=COLORS[c], lw=0.8, alpha=0.5, ls=":")
        ax.set(title=f"target ({targets[i, 0]:+.0f}, {targets[i, 1]:+.0f}) deg", xlabel="s", ylabel="deg")
        ax.grid(alpha=0.3)
    for ax in axs.ravel()[len(pick):]:
        ax.axis("off")
    axs[0, 0].legend(fontsize=7)
    fig.suptitle("Executed moves (encoders; dotted: the VAE's set-points): solid = yaw, dashed = pitch")
    fig.tight_layout()
    save_figure(fig, path, dpi)
    plt.close(fig)


def fig_distances(path: Path, res: dict, dpi: int = 100) -> None:
    """KS distance to the human set per measure, per controller."""
    plt = _plt()
    feats = list(metrics.FEATURES)
    fig, ax = plt.subplots(figsize=(10, 4))
    w = 0.27
    for j, c in enumerate(("vae", "baseline", "vae_planned")):
        ks = [res["controllers"][c]["vs_human"]["per_measure"][f]["ks"] for f in feats]
        ax.bar(np.arange(len(feats)) + (j - 1) * w, [np.nan if v is None else v for v in ks], w,
               color=COLORS[c], label=LABELS[c])
    ax.set_xticks(np.arange(len(feats)), feats, rotation=20)
    ax.set(ylabel="KS distance to the human set (0 = same)", ylim=(0, 1),
           title="Distance of each measure's distribution from the human one (same targets)")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi)
    plt.close(fig)


# ------------------------------------------------------------------ the command's core


def run(out_dir: str | os.PathLike, gen: MotionGenerator, config: Config, human: list[np.ndarray], fps: float,
        *, grid: tuple[int, int] = GRID, figures: bool = True, progress=None, model: str = "",
        human_source: str = "") -> dict:
    """Evaluate, write `metrics.json` (and the PNGs) into `out_dir`; returns the JSON document."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = evaluate(gen, config, human, fps, grid=grid, progress=progress)
    names = []
    if figures:
        for name, fn in (("naturalness.png", fig_naturalness), ("executed_examples.png", fig_examples),
                         ("distances.png", fig_distances)):
            if fn is fig_naturalness:
                fn(out / name, res, fps)
            else:
                fn(out / name, res)
            names.append(name)
    res.pop("_")
    doc = {"what": "gazed eval naturalness: VAE and baseline head moves executed by the simulated Nao "
                   "head, measured on its encoders, against the human recordings",
           "model": model, "human_data": human_source, **res, "figures": names,
           "seconds": round(time.perf_counter() - t0, 2)}
    clean = json_safe(doc)
    (out / "metrics.json").write_text(json.dumps(clean, indent=2) + "\n", encoding="utf-8")
    return clean

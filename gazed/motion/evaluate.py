"""`gazed eval motion`: the paper's analysis of the motion model, from a saved model.

Numbers go to `metrics.json`, figures to PNGs (matplotlib, Agg). Nothing here
needs torch: the model's numpy encoder gives the reconstructions.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gazed import paper
from gazed.jsonsafe import json_safe
from gazed.motion import data, metrics
from gazed.motion.generator import MotionGenerator

GRID_N = 21


def grid_targets(n: int = GRID_N, alpha: tuple[float, float] | np.ndarray | None = None) -> np.ndarray:
    """(n*n, 2) targets in degrees on the normalised grid [-1, 1]^2 (row-major:
    pitch rows, yaw columns)."""
    a = np.asarray(alpha if alpha is not None else (paper.ALPHA_YAW, paper.ALPHA_PITCH), dtype=np.float64)
    u = np.linspace(-1.0, 1.0, n)
    yy, pp = np.meshgrid(u / a[0], u / a[1])
    return np.stack([yy.ravel(), pp.ravel()], axis=1)


def grid_errors(gen: MotionGenerator, corrected: bool, n: int = GRID_N) -> dict:
    """End points and errors of trajectories to the grid targets."""
    t = grid_targets(n, gen.alpha)
    d = gen.generate_deltas(t, correct=corrected) if corrected else gen.raw_deltas(t)
    end = d.sum(axis=1)
    err = np.linalg.norm(end - t, axis=1)
    return {"targets": t, "ends": end, "deltas": d, "err": err,
            "rmse": float(np.sqrt(np.mean(err ** 2))), "max": float(err.max())}


# ---------------------------------------------------------------- numbers
def _positions_list(deltas: list[np.ndarray] | np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for d in deltas:
        p = data.positions(d)
        out.append((p[:, 0], p[:, 1]))
    return out




def evaluate_model(gen: MotionGenerator, human: list[np.ndarray], fps: float, *, min_frames: int = 5,
                   n_prior: int = 200, grid_n: int = GRID_N, seed: int = 0) -> dict:
    """Every number of the analysis for one model (arrays for the figures under '_')."""
    raw = grid_errors(gen, corrected=False, n=grid_n)
    cor = grid_errors(gen, corrected=True, n=grid_n)
    moves = data.movements(human, min_frames)
    x = data.pad(moves, gen.length)
    ends = x.sum(axis=1)
    rec = gen.decode(gen.encode(x)) if gen.enc else None
    prior = gen.sample_prior(n_prior, seed)
    to_human = gen.generate_deltas(ends, correct=True)
    raw_human = gen.raw_deltas(ends)
    raw_human_err = np.linalg.norm(raw_human.sum(axis=1) - ends, axis=1)

    human_tab = metrics.feature_table(_positions_list(moves), fps)
    gen_tab = metrics.feature_table(_positions_list(to_human), fps)
    prior_tab = metrics.feature_table(_positions_list(prior), fps)
    grid_tab = metrics.feature_table(_positions_list(cor["deltas"]), fps)

    # targets beyond the human range and a joint-limit case: the end must still be exact
    far = np.array([[100.0, 0.0], [-100.0, 10.0], [40.0, 55.0], [-60.0, -45.0], [0.0, 0.0], [0.5, -0.3]])
    far_err = np.linalg.norm(gen.generate_deltas(far, correct=True).sum(axis=1) - far, axis=1)

    # does the correction keep the velocity profile? speed-profile correlation raw vs delivered
    v_raw = np.linalg.norm(raw["deltas"], axis=-1)
    v_cor = np.linalg.norm(cor["deltas"], axis=-1)
    corr = [np.corrcoef(a, b)[0, 1] for a, b in zip(v_raw, v_cor) if a.std() > 0 and b.std() > 0]

    out = {
        "raw_endpoint_rmse_deg": raw["rmse"], "raw_endpoint_max_deg": raw["max"],
        "endpoint_rmse_deg": cor["rmse"], "endpoint_max_deg": cor["max"],
        "paper_endpoint_error_deg": paper.PAPER_ENDPOINT_ERROR_DEG,
        "grid": {"n": grid_n, "yaw_deg": [-1 / gen.alpha[0], 1 / gen.alpha[0]],
                 "pitch_deg": [-1 / gen.alpha[1], 1 / gen.alpha[1]],
                 "endpoint_correction": "speed-proportional residual spreading (gazed.motion.generator)"},
        "correction_speed_profile_corr_min": float(np.min(corr)) if corr else float("nan"),
        "correction_speed_profile_corr_median": float(np.median(corr)) if corr else float("nan"),
        "raw_endpoint_rmse_human_targets_deg": float(np.sqrt(np.mean(raw_human_err ** 2))),
        "beyond_range_endpoint_max_deg": float(far_err.max()),
        "human_movements": len(moves),
        "human_trajectories": len(human),
        "prior_samples": n_prior,
        "human_likeness": {
            "generated_to_human_targets": metrics.compare_sets(gen_tab, human_tab),
            "grid": metrics.compare_sets(grid_tab, human_tab),
            "prior": metrics.compare_sets(prior_tab, human_tab),
        },
    }
    if rec is not None:
        rec_err = np.linalg.norm(rec.sum(axis=1) - ends, axis=1)
        out["reconstruction"] = {
            "velocity_mse": float(((rec - x) ** 2).sum(-1).mean()),
            "position_mse": float(((np.cumsum(rec, 1) - np.cumsum(x, 1)) ** 2).sum(-1).mean()),
            "endpoint_rmse_deg": float(np.sqrt(np.mean(rec_err ** 2))),
        }
    out["_"] = {"raw": raw, "cor": cor, "prior": prior, "x": x, "rec": rec, "moves": moves,
                "human_tab": human_tab, "gen_tab": gen_tab, "prior_tab": prior_tab, "to_human": to_human}
    return out


# ---------------------------------------------------------------- figures
def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"font.size": 10, "axes.titlesize": 11, "figure.dpi": 110})
    return plt


def _head_view(ax, title: str) -> None:
    """Axes as seen from the head: left on the left, up at the top (robot signs:
    yaw + = left, pitch + = down, so both axes are inverted)."""
    ax.set_xlabel("yaw (deg, + = left)")
    ax.set_ylabel("pitch (deg, + = down)")
    if not ax.xaxis_inverted():
        ax.invert_xaxis()
    if not ax.yaxis_inverted():
        ax.invert_yaxis()
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.set_aspect("equal", adjustable="datalim")


def _plot_set(ax, trajs, color_by_end=True, lw=1.0, alpha=0.8):
    import matplotlib.cm as cm
    for d in trajs:
        p = data.positions(d)
        e = p[-1]
        c = cm.hsv((np.arctan2(e[1], e[0]) / (2 * np.pi)) % 1.0) if color_by_end else "k"
        ax.plot(p[:, 0], p[:, 1], color=c, lw=lw, alpha=alpha)


def fig_prior(path: Path, human: list[np.ndarray], prior: np.ndarray) -> None:
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(12, 5.2))
    _plot_set(axs[0], human)
    _head_view(axs[0], f"human data ({len(human)} trajectories)")
    _plot_set(axs[1], prior)
    _head_view(axs[1], f"{len(prior)} samples from the VAE prior z ~ N(0, I)")
    allp = np.concatenate([data.positions(d) for d in list(human) + list(prior)])
    lo, hi = allp.min(axis=0) - 3, allp.max(axis=0) + 3
    for ax in axs:
        ax.set_aspect("equal", adjustable="box")    # fixed limits: the box adjusts, not the limits
        ax.set_xlim(hi[0], lo[0])       # inverted: + yaw (left) on the left
        ax.set_ylim(hi[1], lo[1])       # inverted: + pitch (down) at the bottom
    fig.suptitle("Fig. 4a: prior samples beside the human trajectories (colour = direction of the end point)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _mesh(ax, pts: np.ndarray, n: int, **kw):
    g = pts.reshape(n, n, 2)
    for i in range(n):
        ax.plot(g[i, :, 0], g[i, :, 1], **kw)
        ax.plot(g[:, i, 0], g[:, i, 1], **kw)


def _subset_idx(n: int, k: int = 5) -> np.ndarray:
    s = np.round(np.linspace(0, n - 1, k)).astype(int)
    return np.array([r * n + c for r in s for c in s])


def fig_grid(path: Path, raw: dict, cor: dict, n: int) -> None:
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(12, 5.6))
    sub = _subset_idx(n)
    for ax, res, name in ((axs[0], raw, "raw model (network output, no correction)"),
                          (axs[1], cor, "delivered (speed-proportional end-point correction)")):
        _mesh(ax, res["targets"], n, color="0.8", lw=0.8)
        _mesh(ax, res["ends"], n, color="tab:blue", lw=1.0)
        ax.plot(res["ends"][:, 0], res["ends"][:, 1], ".", color="tab:blue", ms=3)
        ax.plot(res["ends"][sub, 0], res["ends"][sub, 1], "o", color="tab:red", ms=5)
        _head_view(ax, f"{name}\nend-point RMSE {res['rmse']:.2f} deg, max {res['max']:.2f} deg")
    fig.suptitle(f"Fig. 4b: end points of trajectories to the {n} x {n} target grid "
                 f"(grey: targets; red: the 5 x 5 subset of fig. 4c)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def fig_segments(path: Path, cor: dict, n: int) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 7))
    sub = _subset_idx(n)
    for i in sub:
        p = data.positions(cor["deltas"][i])
        for k in range(len(p) - 1):
            ax.plot(p[k: k + 2, 0], p[k: k + 2, 1], color="tab:red" if k % 2 == 0 else "tab:blue", lw=1.6)
        ax.plot(*cor["targets"][i], "x", color="k", ms=6)
    _head_view(ax, "Fig. 4c: 5 x 5 generated trajectories, one segment per frame (1/30 s),\n"
                   "alternating red/blue: long segments = fast; x = target")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def fig_reconstructions(path_pos: Path, path_vel: Path, x: np.ndarray, rec: np.ndarray, fps: float,
                        seed: int = 0) -> None:
    plt = _plt()
    idx = np.sort(np.random.default_rng(seed).choice(len(x), size=min(16, len(x)), replace=False))
    fig, axs = plt.subplots(4, 4, figsize=(12, 11))
    for ax, i in zip(axs.ravel(), idx):
        p, q = data.positions(x[i]), data.positions(rec[i])
        ax.plot(p[:, 0], p[:, 1], "--", color="k", lw=1.2, label="human")
        ax.plot(q[:, 0], q[:, 1], "-", color="tab:red", lw=1.4, label="reconstruction")
        ax.plot(0, 0, "o", color="k", ms=3)
        _head_view(ax, f"#{i}")
        ax.set_xlabel("")
        ax.set_ylabel("")
    axs[0, 0].legend(fontsize=8)
    fig.suptitle("16 training trajectories (dashed) and their VAE reconstructions (solid), "
                 "yaw/pitch in deg, viewed from the head")
    fig.tight_layout()
    fig.savefig(path_pos)
    plt.close(fig)

    t = np.arange(1, x.shape[1] + 1) / fps
    fig, axs = plt.subplots(4, 4, figsize=(12, 10), sharex=True)
    for ax, i in zip(axs.ravel(), idx):
        ax.plot(t, x[i, :, 0] * fps, "--", color="tab:blue", lw=1.1)
        ax.plot(t, rec[i, :, 0] * fps, "-", color="tab:blue", lw=1.4)
        ax.plot(t, x[i, :, 1] * fps, "--", color="tab:orange", lw=1.1)
        ax.plot(t, rec[i, :, 1] * fps, "-", color="tab:orange", lw=1.4)
        ax.set_title(f"#{i}")
        ax.grid(alpha=0.3)
    for ax in axs[-1]:
        ax.set_xlabel("time (s)")
    for ax in axs[:, 0]:
        ax.set_ylabel("deg/s")
    fig.suptitle("Velocities: human (dashed) and reconstruction (solid); blue = yaw, orange = pitch")
    fig.tight_layout()
    fig.savefig(path_vel)
    plt.close(fig)


#: bins of the end-time asynchrony (s) and smoothness (SPARC) histograms
ASYNC_BINS = np.linspace(-1, 1, 41)
SPARC_BINS = np.linspace(-2.2, -1.2, 41)

def unique_name(base: str, taken, pattern: str = "{}_{}") -> str:
    """`base`, or `pattern` of it and 2, 3, ... : the first not in `taken`."""
    name, k = base, 2
    while name in taken:
        name, k = pattern.format(base, k), k + 1
    return name


def _step_hist(ax, values: np.ndarray, bins: np.ndarray, col: str, ls: str, label: str) -> None:
    """A density step histogram; values outside the bins (or none at all) give
    an empty line in the legend rather than a division by zero."""
    inside = values[(values >= bins[0]) & (values <= bins[-1])]
    if len(inside):
        ax.hist(inside, bins=bins, histtype="step", density=True, color=col, lw=1.5, ls=ls, label=label)
    else:
        ax.plot([], [], color=col, ls=ls, label=f"{label}, none in range")


def fig_human_likeness(path: Path, sets: dict[str, dict], profiles: dict[str, np.ndarray]) -> None:
    """sets: label -> feature table; first one is the human reference."""
    plt = _plt()
    colors = ["k", "tab:red", "tab:blue", "tab:green", "tab:purple", "tab:brown"]
    fig, axs = plt.subplots(2, 3, figsize=(15, 9))
    (a, b, c), (d, e, f) = axs
    for (label, tab), col in zip(sets.items(), colors):
        ms = 14 if col == "k" else 9
        a.scatter(tab["amplitude_deg"], tab["peak_speed_dps"], s=ms, color=col, alpha=0.6, label=label)
        b.scatter(tab["amplitude_deg"], tab["duration_s"], s=ms, color=col, alpha=0.6, label=label)
        asy = tab["end_asynchrony_s"][np.isfinite(tab["end_asynchrony_s"])]
        _step_hist(c, asy, ASYNC_BINS, col, "-",
                   f"{label} (median {np.median(asy) if len(asy) else np.nan:+.2f} s)")
        sp = tab["sparc"][np.isfinite(tab["sparc"])]
        _step_hist(d, sp, SPARC_BINS, col, "-",
                   f"{label} (median {np.median(sp) if len(sp) else np.nan:.2f})")
        tp = tab["time_to_peak"][np.isfinite(tab["time_to_peak"])]
        _step_hist(e, tp, np.linspace(0, 1, 21), col, "-", label)
    for (label, prof), col in zip(profiles.items(), colors):
        m = np.nanmedian(prof, axis=0)
        lo, hi = np.nanpercentile(prof, 25, axis=0), np.nanpercentile(prof, 75, axis=0)
        u = np.linspace(0, 1, prof.shape[1])
        f.plot(u, m, color=col, lw=2, label=label)
        f.fill_between(u, lo, hi, color=col, alpha=0.15)
    a.set(title="main sequence: peak speed vs amplitude", xlabel="amplitude (deg)", ylabel="peak speed (deg/s)")
    b.set(title="duration (speed > 10% of peak) vs amplitude", xlabel="amplitude (deg)", ylabel="duration (s)")
    c.set(title="end-time asynchrony: pitch end - yaw end\n(both axes moving > 5 deg)",
          xlabel="seconds (< 0: pitch finishes first)", ylabel="density")
    d.set(title="smoothness: spectral arc length (closer to 0 = smoother)", xlabel="SPARC", ylabel="density")
    e.set(title="velocity-profile shape: time of peak speed", xlabel="fraction of the movement", ylabel="density")
    f.set(title="velocity profile (median, 25-75 %), normalised", xlabel="fraction of the movement",
          ylabel="speed / peak")
    for ax in axs.ravel():
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    c.set_ylim(top=c.get_ylim()[1] * 1.45)        # head room: the legend sits above the histograms
    c.legend(fontsize=8, loc="upper right")
    fig.suptitle("Human-likeness: generated trajectories against the human data")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


COMPARE_COLORS = ["tab:red", "tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:olive",
                  "tab:cyan", "tab:pink", "tab:orange", "tab:gray"]


def _short(label: str, n: int = 32) -> str:
    return label if len(label) <= n else "..." + label[-(n - 3):]


def _compare_groups(entries: list[dict]) -> dict:
    """The distinct human datasets of the compared models, each with the colour
    of its first model (black when all models share one)."""
    groups: dict = {}
    for i, en in enumerate(entries):
        groups.setdefault(en["data_key"], {"label": en["data_label"], "g": en["res"]["_"], "fps": en["fps"],
                                           "color": COMPARE_COLORS[i % len(COMPARE_COLORS)]})
    if len(groups) == 1:
        next(iter(groups.values()))["color"] = "k"
    return groups


def fig_compare(path: Path, entries: list[dict]) -> dict[str, list[str]]:
    """Several models on the same axes: main sequence, duration vs amplitude,
    end-time synchrony, smoothness, velocity profile (each model's trajectories
    to the end points of its own human data, that data drawn too: hollow
    markers and dashed lines, in the model's colour, or black when all models
    share one dataset), and the raw grid end-point error.

    `entries`: dicts with "label", "res" (an `evaluate_model` result), "fps",
    "data_key" (equal for the same human data) and "data_label". Returns, per
    panel, the labels drawn in it."""
    plt = _plt()
    fig, axs = plt.subplots(2, 3, figsize=(17, 10))
    (a, b, c), (d, e, f) = axs
    drawn: dict[str, list[str]] = {k: [] for k in ("main_sequence", "duration", "synchrony", "smoothness",
                                                   "velocity_profile", "raw_grid_error")}
    groups = _compare_groups(entries)

    def draw(tab: dict, prof: np.ndarray, label: str, col: str, human: bool, name: str) -> None:
        ls, lw = ("--", 2.2) if human else ("-", 1.8)
        pts = dict(s=16, facecolors="none", edgecolors=col, linewidths=0.8) if human else dict(s=9, color=col)
        a.scatter(tab["amplitude_deg"], tab["peak_speed_dps"], alpha=0.6, label=label, **pts)
        b.scatter(tab["amplitude_deg"], tab["duration_s"], alpha=0.6, label=label, **pts)
        asy = tab["end_asynchrony_s"][np.isfinite(tab["end_asynchrony_s"])]
        _step_hist(c, asy, ASYNC_BINS, col, ls,
                   f"{label} (median {np.median(asy) if len(asy) else np.nan:+.2f} s)")
        sp = tab["sparc"][np.isfinite(tab["sparc"])]
        _step_hist(d, sp, SPARC_BINS, col, ls,
                   f"{label} (median {np.median(sp) if len(sp) else np.nan:.2f})")
        if len(prof):
            u = np.linspace(0, 1, prof.shape[1])
            e.plot(u, np.nanmedian(prof, axis=0), color=col, lw=lw, ls=ls, label=label)
            e.fill_between(u, np.nanpercentile(prof, 25, axis=0), np.nanpercentile(prof, 75, axis=0),
                           color=col, alpha=0.08)
        for k in ("main_sequence", "duration", "synchrony", "smoothness", "velocity_profile"):
            drawn[k].append(name)

    for grp in groups.values():
        g = grp["g"]
        hl = f"human: {grp['label']}"
        draw(g["human_tab"], _profiles(g["moves"], grp["fps"]), _short(hl), grp["color"], True, hl)
    for i, en in enumerate(entries):
        g = en["res"]["_"]
        draw(g["gen_tab"], _profiles(g["to_human"], en["fps"]), _short(en["label"]),
             COMPARE_COLORS[i % len(COMPARE_COLORS)], False, en["label"])

    x = np.arange(len(entries))
    cols = [COMPARE_COLORS[i % len(COMPARE_COLORS)] for i in range(len(entries))]
    f.bar(x - 0.2, [en["res"]["raw_endpoint_rmse_deg"] for en in entries], 0.4, color=cols, label="raw RMSE")
    f.bar(x + 0.2, [en["res"]["raw_endpoint_max_deg"] for en in entries], 0.4, color=cols, alpha=0.45,
          hatch="//", label="raw max")
    f.axhline(paper.PAPER_ENDPOINT_ERROR_DEG, color="k", ls="--", lw=1, label="paper (3.7 deg)")
    f.set_xticks(x, [_short(en["label"], 24) for en in entries], rotation=10)
    drawn["raw_grid_error"] = [en["label"] for en in entries]

    a.set(title="main sequence: peak speed vs amplitude", xlabel="amplitude (deg)", ylabel="peak speed (deg/s)")
    b.set(title="duration (speed > 10% of peak) vs amplitude", xlabel="amplitude (deg)", ylabel="duration (s)")
    c.set(title="end-time asynchrony: pitch end - yaw end\n(both axes moving > 5 deg)",
          xlabel="seconds (< 0: pitch finishes first)", ylabel="density")
    d.set(title="smoothness: spectral arc length (closer to 0 = smoother)", xlabel="SPARC", ylabel="density")
    e.set(title="velocity profile (median, 25-75 %), normalised", xlabel="fraction of the movement",
          ylabel="speed / peak")
    f.set(title="raw end-point error on the grid (no correction)", ylabel="deg")
    for ax in axs.ravel():
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    c.set_ylim(top=c.get_ylim()[1] * 1.45)        # head room: the legend sits above the histograms
    c.legend(fontsize=7, loc="upper right")
    how = (" on the same human data" if len(groups) == 1 else
           ", each against its own data (hollow / dashed: the human data, filled / solid: the model)")
    fig.suptitle(f"{len(entries)} models compared{how}; generated = trajectories to the human end points")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return drawn


def fig_compare_prior(path: Path, entries: list[dict]) -> list[str]:
    """Prior samples of every model side by side (fig. 4a for each), on the same
    axes, beside the human data: one panel first when all share one dataset,
    else a row of each model's own data above its samples. Returns the panel titles."""
    plt = _plt()
    groups = _compare_groups(entries)
    n = len(entries)
    if len(groups) == 1:
        g = next(iter(groups.values()))
        panels = [[(f"human: {g['label']} ({len(g['g']['moves'])} movements)", g["g"]["moves"])]
                  + [(f"{_short(en['label'])}: {len(en['res']['_']['prior'])} prior samples",
                      en["res"]["_"]["prior"]) for en in entries]]
    else:
        panels = [[(f"human: {en['data_label']} ({len(en['res']['_']['moves'])} movements)",
                    en["res"]["_"]["moves"]) for en in entries],
                  [(f"{_short(en['label'])}: {len(en['res']['_']['prior'])} prior samples",
                    en["res"]["_"]["prior"]) for en in entries]]
    rows, cols = len(panels), max(len(r) for r in panels)
    allp = np.concatenate([data.positions(t) for row in panels for _, ts in row for t in ts])
    lo, hi = allp.min(axis=0) - 3, allp.max(axis=0) + 3
    ratio = float(np.clip((hi[1] - lo[1]) / max(hi[0] - lo[0], 1e-6), 0.3, 2.0))
    fig, axs = plt.subplots(rows, cols, figsize=(max(4.8 * cols, 9.0), (4.8 * ratio + 1.3) * rows + 0.6),
                            squeeze=False)
    titles = []
    for r, row in enumerate(panels):
        for k, (title, ts) in enumerate(row):
            ax = axs[r, k]
            _plot_set(ax, ts, lw=0.8)
            _head_view(ax, title)
            ax.set_aspect("equal", adjustable="box")
            ax.set_xlim(hi[0], lo[0])       # inverted: + yaw (left) on the left
            ax.set_ylim(hi[1], lo[1])       # inverted: + pitch (down) at the bottom
            titles.append(title)
        for k in range(len(row), cols):
            axs[r, k].axis("off")
    fig.suptitle(f"Fig. 4a for {n} models: samples from each VAE prior z ~ N(0, I)\n"
                 "beside the human data (colour = direction of the end point)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return titles


def _profiles(trajs, fps: float) -> np.ndarray:
    return np.array([metrics.velocity_profile(y, p, fps) for y, p in _positions_list(trajs)])


def write_figures(out: Path, res: dict, human_all: list[np.ndarray], fps: float, grid_n: int) -> list[str]:
    a = res["_"]
    names = []

    def name(n: str) -> Path:
        names.append(n)
        return out / n

    fig_prior(name("fig4a_prior_samples.png"), human_all, a["prior"])
    fig_grid(name("fig4b_distortion_grid.png"), a["raw"], a["cor"], grid_n)
    fig_segments(name("fig4c_grid_trajectories.png"), a["cor"], grid_n)
    if a["rec"] is not None:
        fig_reconstructions(name("reconstructions_positions.png"), name("reconstructions_velocities.png"),
                            a["x"], a["rec"], fps)
    sets = {"human": a["human_tab"], "generated (to the human end points)": a["gen_tab"],
            "prior samples": a["prior_tab"]}
    profiles = {"human": _profiles(a["moves"], fps),
                "generated (to the human end points)": _profiles(a["to_human"], fps)}
    fig_human_likeness(name("human_likeness.png"), sets, profiles)
    return names


@dataclass
class EvalCase:
    """One model and the human data it is evaluated against."""

    label: str                          # the model, as named in metrics.json and the legends
    gen: MotionGenerator
    human: list[np.ndarray]
    fps: float
    data: list[dict]                    # the human data files: {"path", "sha256", "trajectories"}
    choice: dict = field(default_factory=dict)   # how the model was chosen ({"how": "given"|"found"|...})
    folder: str | None = None           # subfolder of its figures (several models)

    @property
    def data_key(self) -> tuple:
        return tuple(d.get("sha256") or d["path"] for d in self.data)

    @property
    def data_label(self) -> str:
        return " + ".join(Path(d["path"]).name for d in self.data) or "human data"


def run_cases(out_dir: str | os.PathLike, cases: list[EvalCase], *, min_frames: int = 5, n_prior: int = 200,
              grid_n: int = GRID_N, seed: int = 0, figures: bool = True) -> dict:
    """Evaluate each model against its own human data; write PNGs and metrics.json.

    The first model's numbers are the top level of metrics.json; every model
    gets an entry under "models" (its numbers, the model, its data and how it
    was chosen). With several models each has its figures in a subfolder and
    `compare_models.png` / `compare_prior_samples.png` overlay them all; the
    top-level "figures" lists every file written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict] = {}
    entries = []
    used_folders: set[str] = set()
    for case in cases:
        label = unique_name(case.label, results, "{} ({})")
        res = evaluate_model(case.gen, case.human, case.fps, min_frames=min_frames, n_prior=n_prior,
                             grid_n=grid_n, seed=seed)
        if len(cases) == 1:
            sub = out
        else:
            name = unique_name(_slug(case.folder or label), used_folders)
            used_folders.add(name)
            sub = out / name
        if figures:
            sub.mkdir(parents=True, exist_ok=True)
        res["figures"] = [str((sub / n).relative_to(out)) for n in
                          (write_figures(sub, res, case.human, case.fps, grid_n) if figures else [])]
        res["model"] = label
        res["data"] = list(case.data)
        res["model_choice"] = dict(case.choice)
        res["trained_on"] = case.gen.info.get("data", [])
        results[label] = res
        entries.append({"label": label, "res": res, "fps": case.fps, "data_key": case.data_key,
                        "data_label": case.data_label})
    compare: list[str] = []
    drawn: dict = {}
    if len(results) > 1 and figures:
        drawn = fig_compare(out / "compare_models.png", entries)
        drawn["prior_samples"] = fig_compare_prior(out / "compare_prior_samples.png", entries)
        compare = ["compare_models.png", "compare_prior_samples.png"]
    for res in results.values():
        res.pop("_")
    first = next(iter(results.values()))
    doc = {**first, "human_data": [d["path"] for d in first["data"]]}
    doc["models"] = results
    doc["figures"] = compare + [f for res in results.values() for f in res["figures"]]
    if len(results) > 1:
        doc["comparison"] = {"figures": compare, "models": list(results),
                             "same_human_data": len({e["data_key"] for e in entries}) == 1, "drawn": drawn}
    clean = json_safe(doc)
    (out / "metrics.json").write_text(json.dumps(clean, indent=2) + "\n", encoding="utf-8")
    return clean


def _slug(s: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in s).strip("_") or "model"

"""The figures of `gazed eval naturalness --folds K`, drawn from `gazed.evaluation.heldout`'s results:
the distributions of every measure on the held-out movements (`heldout_distributions.png`) and
the draws of one target beside the person's own repeats of it (`heldout_draws.png`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gazed.evaluation.figures import COMPACT_STYLE, _plt, save
from gazed.evaluation.folds import end_point_clusters
from gazed.evaluation.heldout import HeldOut
from gazed.motion import metrics

SHOWN = ("vae", "vae_deterministic", "replay_nearby", "band_oracle", "nao_controller", "vae_executed")
COLORS = {"vae": "tab:blue", "vae_deterministic": "tab:cyan", "replay_nearby": "tab:green",
          "band_oracle": "tab:orange", "nao_controller": "tab:red", "vae_executed": "tab:purple"}
LABELS = {"vae": "VAE with variability", "vae_deterministic": "VAE, variability 0 (paper)",
          "replay_nearby": "nearby human movement replayed", "band_oracle": "band average (no variety)",
          "nao_controller": "Nao's own controller", "vae_executed": "VAE, executed"}
UNITS = {"amplitude_deg": "deg", "peak_speed_dps": "deg/s", "duration_s": "s", "sparc": "SPARC",
         "time_to_peak": "fraction of the move", "peak_to_mean": "ratio", "end_asynchrony_s": "s"}


def _ecdf(ax, x: np.ndarray, **kw) -> None:
    x = np.sort(x[np.isfinite(x)])
    if len(x):
        ax.step(x, np.arange(1, len(x) + 1) / len(x), where="post", **kw)


def distributions_figure(path: Path, ho: HeldOut, dpi: int = 100) -> None:
    """One panel per measure: the empirical distribution of the held-out human
    movements and of each controller's movements to the same targets."""
    plt = _plt(COMPACT_STYLE)
    keys = ("peak_speed_dps", "duration_s", "sparc", "time_to_peak", "peak_to_mean", "end_asynchrony_s")
    fig, axs = plt.subplots(2, 4, figsize=(16, 7.4))
    h = ho.human.table
    for ax, k in zip(axs.ravel(), keys):
        _ecdf(ax, h[k], color="k", lw=2.2, label="human, held out")
        for c in SHOWN:
            ks = ho.numbers["controllers"][c]["ks"].get(k)
            _ecdf(ax, ho.controllers[c].pooled[k], color=COLORS[c], lw=1.3,
                  label=f"{LABELS[c]} (KS {ks:.2f})" if ks is not None and np.isfinite(ks) else LABELS[c])
        ax.set(title=k.replace("_", " "), xlabel=UNITS[k], ylabel="share of movements")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="lower right")
    ms = axs[1, 2]
    ms.scatter(h["amplitude_deg"], h["peak_speed_dps"], s=10, color="k", label="human, held out")
    g = ho.controllers["vae"].pooled
    ms.scatter(g["amplitude_deg"], g["peak_speed_dps"], s=5, alpha=0.4, color=COLORS["vae"], label=LABELS["vae"])
    ms.set(title="main sequence", xlabel="amplitude (deg)", ylabel="peak speed (deg/s)")
    ms.grid(alpha=0.3)
    ms.legend(fontsize=7)
    bar = axs[1, 3]
    names = list(SHOWN)
    vals = [ho.numbers["controllers"][c]["energy_u"] for c in names]
    bar.barh(np.arange(len(names)), vals, color=[COLORS[c] for c in names])
    bar.axvline(ho.numbers["human"]["energy_u_split_half"], color="k", ls="--", lw=1,
                label="human half against half")
    bar.set_yticks(np.arange(len(names)), [LABELS[c] for c in names], fontsize=7)
    bar.set(title="energy distance to held-out human", xlabel="unbiased energy distance (0 = alike)")
    bar.grid(alpha=0.3, axis="x")
    bar.legend(fontsize=7)
    fig.suptitle(f"Held-out movements ({len(h['amplitude_deg'])}, {ho.folds.k} folds, "
                 f"{ho.numbers['draws']} draws per target): every measure's distribution", fontsize=11)
    save(fig, path, dpi=dpi)


def draws_figure(path: Path, ho: HeldOut, dpi: int = 100) -> None:
    """The person's repeats of the most repeated target (speed against time) and
    the model's draws to the same targets: variety against variety."""
    plt = _plt(COMPACT_STYLE)
    moves = ho.human.moves
    ends = np.array([[y[-1] - y[0], p[-1] - p[0]] for y, p in moves])
    labels = end_point_clusters(ends)
    big = int(np.argmax(np.bincount(labels)))
    idx = np.flatnonzero(labels == big)
    fig, axs = plt.subplots(1, 3, figsize=(14, 4.2), sharey=True)
    panels = (("human repeats", [ho.human], "k"),
              (LABELS["vae"], ho.controllers["vae"].draws, COLORS["vae"]),
              (LABELS["vae_deterministic"], ho.controllers["vae_deterministic"].draws, COLORS["vae_deterministic"]))
    for ax, (name, sets, color) in zip(axs, panels):
        for s in sets:
            for i in idx:
                y, p = s.moves[i]
                v = metrics.speed(y, p, ho.fps)
                ax.plot(np.arange(len(v)) / ho.fps, v, lw=1, alpha=0.6, color=color)
        ax.set(title=f"{name}: {len(idx)} targets near ({ends[idx, 0].mean():+.0f}, {ends[idx, 1].mean():+.0f}) deg",
               xlabel="s", ylabel="speed (deg/s)")
        ax.grid(alpha=0.3)
    fig.suptitle("Variety: the person's movements to one target, and the model's to the same targets", fontsize=11)
    save(fig, path, dpi=dpi)


def write_figures(out: Path, ho: HeldOut) -> list[str]:
    """Both figures into `out`; returns the file names."""
    figures = (("heldout_distributions.png", distributions_figure), ("heldout_draws.png", draws_figure))
    for name, draw in figures:
        draw(out / name, ho)
    return [name for name, _ in figures]


"""The motion model judged on human movements it never saw (`gazed eval naturalness --folds K`).

Scored in-sample, a model that replays its training data wins. So here:

1. The movements are split into K folds by end-point clusters
   (`gazed.evaluation.folds`): each fold holds out new targets and repeats of
   known ones. A model is trained on each fold's other movements (`train`, the
   same `gazed train motion` recipe), and its variability scale is chosen on
   those training movements only (`choose_scale`).
2. Every held-out movement's end point is a target; each controller makes
   `draws` movements to it (seeds 0..draws-1), so a controller that always
   makes the same movement shows it.
3. Each movement is measured (`gazed.motion.metrics`) and its feature vector
   scaled by the median and inter-quartile range of ITS fold's training
   movements; the held-out human movements are scaled the same way. Then,
   pooled over the folds (`gazed.evaluation.two_sample`): the unbiased
   energy distance (the mean over draws) with a permutation p value (draw 0),
   a classifier two-sample test on the velocity profiles (draw 0), per
   feature the KS statistic and the s.d. ratio, the spread between the draws
   of one target against the person's own repeats of one target, the main
   sequence, the time to peak and the yaw/pitch end asynchrony.

The references, scored the same way beside the model:

- `vae_deterministic`: the same fold models at variability 0 (the paper's);
- `replay_nearby`: the `draws` training movements whose end points are
  nearest, each end-point corrected to the target (draw d = the d-th nearest);
- `band_oracle`: no variability at all: every movement is the average speed
  profile, in time, of the training movements of its amplitude band, scaled
  to its amplitude, on a straight line to it;
- `nao_controller`: the robot's own `setAngles` interpolation, executed;
- `vae_executed`: the model's draws played on the simulated head;
- `human_executed`: the held-out human movements themselves played on the
  simulated head: the servo's own effect, against which `vae_executed` is
  read.

The recording's frame-to-frame jitter: measured by `jitter` (the spectrum's
floor above 3 Hz, and the same level in still frames) and not imitated, but
also not smoothed away: the human movements are judged as recorded.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gazed.config import Config
from gazed.evaluation import naturalness as nat
from gazed.evaluation import two_sample as ts
from gazed.evaluation.folds import RADIUS_DEG, REPEAT_MIN, Folds, end_point_clusters, make_folds
from gazed.evaluation.motion import MovementSet
from gazed.motion import data, metrics
from gazed.motion.generator import MotionGenerator, correct_endpoint

DRAWS = 5
SCALES = (0.0, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5)   # variability scales tried on each training fold
N_PERM = 999
BANDS = 5                  # amplitude bands of the zero-variability oracle (training quintiles)
FEATURES = ("amplitude_deg", "peak_speed_dps", "duration_s", "sparc", "time_to_peak", "peak_to_mean")
KS_FEATURES = ("duration_s", "sparc", "time_to_peak", "peak_to_mean", "peak_speed_dps")
CONTROLLERS = ("vae", "vae_executed", "vae_deterministic", "replay_nearby", "band_oracle", "nao_controller",
               "human_executed")

Trainer = Callable[[list[np.ndarray]], MotionGenerator]


def feature_matrix(table: dict[str, np.ndarray]) -> np.ndarray:
    """(n, len(FEATURES)) rows of a `MovementSet.table`."""
    return np.stack([table[k] for k in FEATURES], axis=1)


def planned(gen: MotionGenerator, targets: np.ndarray, seeds: Sequence[int | None] | None) -> list[np.ndarray]:
    """The model's deltas to each target, the whole 2 s (the planned movement). Not cut where
    it settles as `Mover` plays it: that cut's last step jumps by up to `settle_tol_deg`, which
    the measures read as speed (the servo smooths it; the executed rows show what is left)."""
    return list(gen.generate_deltas(targets, seeds=seeds))


def choose_scale(gen: MotionGenerator, train_moves: list[np.ndarray], fps: float, *, draws: int = DRAWS,
                 scales: Sequence[float] = SCALES) -> tuple[float, dict[float, float]]:
    """The variability scale whose draws to the training targets are nearest the
    training movements (unbiased energy distance, mean over draws): chosen on
    training data only. Returns (scale, energy per scale)."""
    human = feature_matrix(MovementSet.from_deltas(train_moves, fps).table)
    scale = ts.RobustScale.fit(human)
    ends = data.end_points(train_moves)
    scores: dict[float, float] = {}
    for s in scales:
        g = gen.with_variability(s)
        e = []
        for d in range(draws):
            seeds = [1_000_003 * d + i for i in range(len(ends))]
            made = feature_matrix(MovementSet.from_deltas(planned(g, ends, seeds), fps).table)
            e.append(ts.energy_u(scale(human), scale(made)))
        scores[float(s)] = float(np.mean(e))
    best = min(scores, key=lambda k: scores[k])
    return best, scores


def replay_nearby(train_moves: list[np.ndarray], targets: np.ndarray, draws: int) -> list[list[np.ndarray]]:
    """Per draw d, per target: the d-th nearest training movement (by end point),
    end-point corrected to the target."""
    ends = data.end_points(train_moves)
    out: list[list[np.ndarray]] = [[] for _ in range(draws)]
    for t in np.asarray(targets, dtype=np.float64).reshape(-1, 2):
        order = np.argsort(np.linalg.norm(ends - t, axis=1), kind="stable")
        for d in range(draws):
            m = train_moves[order[d % len(order)]]
            out[d].append(correct_endpoint(m, t))
    return out


def band_oracle(train_moves: list[np.ndarray], targets: np.ndarray, length: int,
                bands: int = BANDS) -> list[np.ndarray]:
    """Per target: the mean speed-per-degree profile of the training movements in
    its amplitude band, times its amplitude, along the straight line to it."""
    padded = data.pad(train_moves, length)
    amp = np.linalg.norm(padded.sum(axis=1), axis=1)
    speed = np.linalg.norm(padded, axis=2)                                   # deg per frame
    shape = speed / np.maximum(speed.sum(axis=1, keepdims=True), 1e-12)      # sums to 1
    edges = np.quantile(amp, np.linspace(0, 1, bands + 1)[1:-1])
    band_of = np.searchsorted(edges, amp)
    mean_shape = np.stack([shape[band_of == b].mean(axis=0) if np.any(band_of == b) else shape.mean(axis=0)
                           for b in range(bands)])
    out = []
    for t in np.asarray(targets, dtype=np.float64).reshape(-1, 2):
        a = float(np.linalg.norm(t))
        prof = mean_shape[int(np.searchsorted(edges, a))]
        out.append(prof[:, None] * t[None, :])                               # ends exactly on t
    return out


def draw_spread(tables: list[dict[str, np.ndarray]]) -> dict[str, float]:
    """Between the draws of one target (a list over draws of tables aligned by
    target): the median over targets of the peak-speed CV, the duration CV and
    the time-to-peak s.d."""
    def per_target(key: str, how: str) -> float:
        x = np.stack([t[key] for t in tables])                # (draws, targets)
        with np.errstate(invalid="ignore", divide="ignore"):
            v = np.nanstd(x, axis=0, ddof=1) if how == "sd" else np.nanstd(x, axis=0, ddof=1) / np.nanmean(x, axis=0)
        v = v[np.isfinite(v)]
        return float(np.median(v)) if len(v) else float("nan")

    return {"peak_speed_cv": per_target("peak_speed_dps", "cv"), "duration_cv": per_target("duration_s", "cv"),
            "time_to_peak_sd": per_target("time_to_peak", "sd")}


def human_repeats(moves: list[np.ndarray], fps: float, radius_deg: float = RADIUS_DEG,
                  repeat_min: int = REPEAT_MIN) -> dict[str, float]:
    """The same spread over the person's repeats of one target (end-point clusters of
    >= repeat_min movements): the median over clusters."""
    labels = end_point_clusters(data.end_points(moves), radius_deg)
    tab = MovementSet.from_deltas(moves, fps).table
    cv_p, cv_d, sd_t = [], [], []
    for c in range(int(labels.max()) + 1):
        idx = np.flatnonzero(labels == c)
        if len(idx) < repeat_min:
            continue
        p, d, t = tab["peak_speed_dps"][idx], tab["duration_s"][idx], tab["time_to_peak"][idx]
        cv_p.append(np.nanstd(p, ddof=1) / np.nanmean(p))
        cv_d.append(np.nanstd(d, ddof=1) / np.nanmean(d))
        sd_t.append(np.nanstd(t, ddof=1))
    return {"peak_speed_cv": float(np.median(cv_p)), "duration_cv": float(np.median(cv_d)),
            "time_to_peak_sd": float(np.median(sd_t)), "clusters": len(cv_p)}


@dataclass
class Scored:
    """One controller's held-out movements: per draw, aligned with the held-out human order."""

    draws: list[MovementSet]
    rows: list[np.ndarray]               # per draw: scaled feature rows

    @property
    def pooled(self) -> dict[str, np.ndarray]:
        return {k: np.concatenate([m.table[k] for m in self.draws]) for k in self.draws[0].table}


@dataclass
class HeldOut:
    """What `evaluate` found: `numbers` for metrics.json, the rest for the figures."""

    numbers: dict[str, Any]
    fps: float
    human: MovementSet                   # the held-out human movements, in fold order
    controllers: dict[str, Scored]
    folds: Folds
    scale_scores: list[dict[float, float]] = field(default_factory=list)
    models: list[tuple[MotionGenerator, float]] = field(default_factory=list)   # per fold: model, its scale
    scalers: list[ts.RobustScale] = field(default_factory=list)                # per fold
    order: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # pooled row -> movement

    def picks(self, n: int) -> np.ndarray:
        """`n` pooled rows spread evenly over the folds (for the slow, real-time checks)."""
        n = max(1, min(int(n), len(self.order)))
        return np.unique(np.linspace(0, len(self.order) - 1, n).round().astype(np.int64))

    def draw0(self, row: int) -> tuple[MotionGenerator, np.ndarray, int]:
        """The fold model (at its scale), the target and the seed of pooled row `row`'s first draw."""
        i = int(self.order[row])
        f = int(self.folds.fold[i])
        gen, scale = self.models[f]
        y, p = self.human.moves[row]
        return gen.with_variability(scale), np.array([y[-1] - y[0], p[-1] - p[0]]), i

    def add_executed(self, name: str, rows: np.ndarray, exes: list[nat.Execution], *, n_perm: int = N_PERM,
                     seed: int = 0) -> dict[str, Any]:
        """Score moves executed elsewhere (over qi) for pooled `rows`, beside the in-process
        executions of the same draws; the table gains `name` and `vae_executed_same_moves`."""
        made = _executed(exes, self.fps)
        folds_of = self.folds.fold[self.order[rows]]
        scaled = np.vstack([self.scalers[f](feature_matrix(MovementSet.of([m], self.fps).table))
                            for f, m in zip(folds_of, made.moves)])
        hrows = np.vstack([self.scalers[f](feature_matrix(MovementSet.of([m], self.fps).table))
                           for f, m in zip(self.folds.fold[self.order], self.human.moves)])
        local = self.controllers["vae_executed"].draws[0]
        same = MovementSet(moves=[local.moves[r] for r in rows],
                           table={k: v[rows] for k, v in local.table.items()}, profiles=local.profiles[rows])
        same_rows = self.controllers["vae_executed"].rows[0][rows]
        self.controllers[name] = Scored([made], [scaled])
        self.controllers["vae_executed_same_moves"] = Scored([same], [same_rows])
        for c in (name, "vae_executed_same_moves"):
            self.numbers["controllers"][c] = score(self.human, hrows, self.controllers[c], n_perm=n_perm, seed=seed)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.abs(np.log(made.table["peak_speed_dps"] / same.table["peak_speed_dps"]))
        paired = {"moves": int(len(rows)),
                  "peak_speed_abs_log_ratio_median": float(np.nanmedian(ratio)),
                  "duration_abs_diff_median_s": float(np.nanmedian(np.abs(made.table["duration_s"]
                                                                           - same.table["duration_s"]))),
                  "end_error_deg_max": float(max(e.end_error_deg for e in exes))}
        self.numbers[f"{name}_vs_in_process"] = paired
        return paired


def _movements(deltas: list[np.ndarray], fps: float) -> MovementSet:
    return MovementSet.from_deltas(deltas, fps)


def _executed(exes: list[nat.Execution], fps: float) -> MovementSet:
    moves = []
    for ex in exes:
        y, p = ex.resampled(fps)
        moves.append((y - y[0], p - p[0]))
    return MovementSet.of(moves, fps)


def score(human: MovementSet, human_rows: np.ndarray, made: Scored, *, n_perm: int = N_PERM,
          seed: int = 0) -> dict[str, Any]:
    """The table's row for one controller (see the module doc)."""
    energies = [ts.energy_u(human_rows, r) for r in made.rows]
    e0, p = ts.permutation_p(human_rows, made.rows[0], n_perm=n_perm, seed=seed)
    h, g = human.table, made.pooled
    ks = {k: metrics.ks_statistic(g[k], h[k]) for k in FEATURES + ("end_asynchrony_s",)}
    sd = {}
    for k in FEATURES:
        hs, gs = np.nanstd(h[k]), np.nanstd(g[k])
        sd[k] = float(gs / hs) if hs > 0 else float("nan")
    slope_h, _ = metrics.main_sequence_fit(h["amplitude_deg"], h["peak_speed_dps"])
    slope_g, _ = metrics.main_sequence_fit(g["amplitude_deg"], g["peak_speed_dps"])
    ttp = g["time_to_peak"][np.isfinite(g["time_to_peak"])]
    asyn = g["end_asynchrony_s"][np.isfinite(g["end_asynchrony_s"])]
    return {
        "energy_u": float(np.mean(energies)),
        "energy_u_per_draw": [float(x) for x in energies],
        "energy_permutation_p": p,
        "classifier_accuracy": ts.classifier_accuracy(human.profiles, made.draws[0].profiles, seed=seed),
        "ks": ks, "sd_ratio": sd,
        "draw_spread": draw_spread([m.table for m in made.draws]) if len(made.draws) > 1 else None,
        "main_sequence_slope_dps_per_deg": slope_g,
        "main_sequence_slope_ratio": float(slope_g / slope_h) if slope_h else float("nan"),
        "time_to_peak_median": float(np.median(ttp)) if len(ttp) else float("nan"),
        "time_to_peak_share_before_mid": float(np.mean(ttp < 0.5)) if len(ttp) else float("nan"),
        "end_asynchrony_median_s": float(np.median(asyn)) if len(asyn) else float("nan"),
        "draws": len(made.draws),
    }


def human_row(human: MovementSet, human_rows: np.ndarray, moves: list[np.ndarray], fps: float,
              *, seed: int = 0) -> dict[str, Any]:
    """The person, for the table: what the figures are read against (half against
    half for the energy distance and the classifier, the repeats for the spread)."""
    rng = np.random.default_rng(seed)
    idx = rng.permutation(len(human_rows))
    half = len(idx) // 2
    t = human.table
    ttp = t["time_to_peak"][np.isfinite(t["time_to_peak"])]
    asyn = t["end_asynchrony_s"][np.isfinite(t["end_asynchrony_s"])]
    slope, _ = metrics.main_sequence_fit(t["amplitude_deg"], t["peak_speed_dps"])
    return {
        "energy_u_split_half": ts.energy_u(human_rows[idx[:half]], human_rows[idx[half:]]),
        "classifier_accuracy_split_half": ts.classifier_accuracy(human.profiles[idx[:half]],
                                                                 human.profiles[idx[half:]], seed=seed),
        "repeats": human_repeats(moves, fps),
        "main_sequence_slope_dps_per_deg": slope,
        "time_to_peak_median": float(np.median(ttp)),
        "time_to_peak_share_before_mid": float(np.mean(ttp < 0.5)),
        "end_asynchrony_median_s": float(np.median(asyn)),
        "end_asynchrony_iqr_s": [float(np.percentile(asyn, 25)), float(np.percentile(asyn, 75))],
    }


def jitter(moves: list[np.ndarray], fps: float, floor_from_hz: float = 3.0) -> dict[str, float]:
    """The recording's frame-to-frame jitter: the share of the speed spectrum's power
    above `floor_from_hz` and how flat it is there (a white floor is the pose
    estimate's noise, head movements have no power there), and the second
    difference of position in still frames (speed < 10 % of peak) against fast ones."""
    n = 64
    power = np.zeros(n // 2 + 1)
    still, fast = [], []
    for m in moves:
        v = np.linalg.norm(m, axis=1) * fps
        power += np.abs(np.fft.rfft(v, n)) ** 2
        acc = np.linalg.norm(np.diff(data.positions(m), 2, axis=0), axis=1)
        sp = v[1:]
        still.extend(acc[sp < 0.1 * v.max()])
        fast.extend(acc[sp >= 0.5 * v.max()])
    f = np.fft.rfftfreq(n, 1.0 / fps)
    share = power / power.sum()
    hi = (f >= floor_from_hz) & (f < fps / 2)
    lo, up = share[hi][: hi.sum() // 2], share[hi][hi.sum() // 2:]
    return {"power_share_above_hz": float(share[hi].sum()), "floor_from_hz": floor_from_hz,
            "floor_flatness_upper_over_lower_half": float(up.mean() / lo.mean()) if lo.mean() > 0 else float("nan"),
            "second_difference_still_deg": float(np.median(still)),
            "second_difference_fast_deg": float(np.median(fast))}


def smoothed(moves: Sequence[tuple[np.ndarray, np.ndarray]], frames: int = 3) -> list[np.ndarray]:
    """(yaw, pitch) movements through a centred `frames`-sample moving average of the
    positions (ends held), as deltas: the recording's jitter taken out, for `jitter_check`."""
    k = np.ones(frames) / frames
    half = frames // 2
    out = []
    for y, p in moves:
        pos = np.stack([y - y[0], p - p[0]], axis=1)
        sm = np.stack([np.convolve(np.pad(pos[:, i], half, mode="edge"), k, "valid") for i in range(2)], axis=1)
        sm[0], sm[-1] = pos[0], pos[-1]
        out.append(np.diff(sm, axis=0))
    return out


def jitter_check(human: MovementSet, made: Scored, fps: float, frames: int = 3) -> dict[str, Any]:
    """KS and s.d. ratio per feature with both sides smoothed alike (`smoothed`): what the
    comparison would say if the recording's jitter were not part of the movement."""
    h = MovementSet.from_deltas(smoothed(human.moves, frames), fps).table
    g = [MovementSet.from_deltas(smoothed(m.moves, frames), fps).table for m in made.draws]
    pooled = {k: np.concatenate([t[k] for t in g]) for k in g[0]}
    return {"frames": frames,
            "ks": {k: metrics.ks_statistic(pooled[k], h[k]) for k in FEATURES},
            "sd_ratio": {k: float(np.nanstd(pooled[k]) / np.nanstd(h[k])) for k in FEATURES},
            "human_sd": {k: float(np.nanstd(h[k])) for k in FEATURES},
            "human_sd_as_recorded": {k: float(np.nanstd(human.table[k])) for k in FEATURES}}


def evaluate(moves: list[np.ndarray], fps: float, config: Config, trainer: Trainer, *, k: int = 5,
             draws: int = DRAWS, seed: int = 0, n_perm: int = N_PERM, scales: Sequence[float] = SCALES,
             variability: float | None = None, progress: Callable[[str], None] | None = None) -> HeldOut:
    """Train a model per fold with `trainer` and score every controller on the
    held-out movements (module doc). `variability`: use this scale on every fold
    instead of choosing one (None: chosen per fold on its training movements)."""
    folds = make_folds(data.end_points(moves), k, seed=seed)
    say = progress or (lambda _msg: None)
    human_moves: list[np.ndarray] = []
    human_rows: list[np.ndarray] = []
    rows: dict[str, list[list[np.ndarray]]] = {c: [] for c in CONTROLLERS}
    sets: dict[str, list[list]] = {c: [] for c in CONTROLLERS}   # per fold, per draw: MovementSets
    chosen, scale_scores, per_fold = [], [], []
    models: list[tuple[MotionGenerator, float]] = []
    scalers: list[ts.RobustScale] = []
    for f in range(k):
        tr, te = folds.train(f), folds.test(f)
        train_moves = [moves[i] for i in tr]
        test_moves = [moves[i] for i in te]
        targets = data.end_points(test_moves)
        say(f"fold {f + 1}/{k}: training on {len(tr)} movements")
        gen = trainer(train_moves)
        if variability is None:
            s, sc = choose_scale(gen, train_moves, fps, draws=draws, scales=scales)
        else:
            s, sc = float(variability), {}
        chosen.append(s)
        scale_scores.append(sc)
        models.append((gen, s))
        say(f"fold {f + 1}/{k}: variability {s:g}; generating and executing {len(te)} x {draws} draws")
        scaler = ts.RobustScale.fit(feature_matrix(MovementSet.from_deltas(train_moves, fps).table))
        scalers.append(scaler)
        human_moves.extend(test_moves)
        human_rows.append(scaler(feature_matrix(MovementSet.from_deltas(test_moves, fps).table)))
        vae, det = gen.with_variability(s), gen.with_variability(0.0)
        made: dict[str, list[MovementSet]] = {}
        seeds = [[1_000_003 * d + int(i) for i in te] for d in range(draws)]
        made["vae"] = [_movements(planned(vae, targets, sd), fps) for sd in seeds]
        made["vae_deterministic"] = [_movements(planned(det, targets, None), fps)]
        made["replay_nearby"] = [_movements(d, fps) for d in replay_nearby(train_moves, targets, draws)]
        made["band_oracle"] = [_movements(band_oracle(train_moves, targets, gen.length), fps)]
        start = (0.0, 0.0)
        made["vae_executed"] = [_executed([nat.execute_vae(vae, nat.make_head(config, start), tuple(t),
                                                           play=config.robot.play,
                                                           settle_tol_deg=config.motion.settle_tol_deg, seed=sd_i)
                                           for t, sd_i in zip(targets, sd)], fps) for sd in seeds]
        made["nao_controller"] = [_executed([nat.execute_baseline(nat.make_head(config, start), tuple(t),
                                                                  config.motion.baseline_speed_fraction)
                                             for t in targets], fps)]
        made["human_executed"] = [_executed([nat.play_path(nat.make_head(config, start), data.positions(m), fps,
                                                           tuple(m.sum(axis=0)), play=config.robot.play)
                                             for m in test_moves], fps)]
        for c, ms in made.items():
            sets[c].append(ms)
            rows[c].append([scaler(feature_matrix(m.table)) for m in ms])
        per_fold.append({"fold": f, "train": len(tr), "held_out": len(te), "variability": s,
                         "held_out_repeats_of_known_targets": int(len(folds.repeated(f)))})
    human = MovementSet.from_deltas(human_moves, fps)
    hrows = np.vstack(human_rows)
    scored: dict[str, Scored] = {}
    numbers: dict[str, Any] = {"human": human_row(human, hrows, human_moves, fps, seed=seed), "controllers": {}}
    say("scoring")
    for c in CONTROLLERS:
        nd = len(sets[c][0])
        per_draw = [MovementSet(moves=[mv for fs in sets[c] for mv in fs[d].moves],
                                table={key: np.concatenate([fs[d].table[key] for fs in sets[c]])
                                       for key in sets[c][0][d].table},
                                profiles=np.vstack([fs[d].profiles for fs in sets[c]])) for d in range(nd)]
        crow = [np.vstack([fr[d] for fr in rows[c]]) for d in range(nd)]
        scored[c] = Scored(per_draw, crow)
        numbers["controllers"][c] = score(human, hrows, scored[c], n_perm=n_perm, seed=seed)
    numbers["folds"] = {**folds.describe(), "per_fold": per_fold, "seed": seed}
    numbers["variability_chosen"] = chosen
    numbers["variability_scores"] = [{f"{s:g}": round(v, 4) for s, v in sc.items()} for sc in scale_scores]
    numbers["draws"] = draws
    numbers["jitter"] = {**jitter(moves, fps), "vae_if_smoothed_alike": jitter_check(human, scored["vae"], fps)}
    numbers["features"] = list(FEATURES)
    numbers["scaling"] = "each movement's features minus its fold's training median, over the training IQR"
    return HeldOut(numbers, fps, human, scored, folds, scale_scores, models, scalers,
                   np.concatenate([folds.test(f) for f in range(k)]))

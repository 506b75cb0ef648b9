"""`gazed eval naturalness --out DIR [--model DIR] [--data NAME.npz] [--folds K] [--draws N] [--json]`:
how human the head's movements are.

Two parts, both in `DIR/metrics.json`, with their figures:

- in sample (`gazed.evaluation.naturalness`): the shipped VAE and the robot's own
  (baseline) controller executed by the simulated Nao head, measured on its
  encoders against the human recordings;
- out of sample, `held_out` (`gazed.evaluation.heldout`, `--folds K`, default 5;
  0 skips it): a model trained per fold on the other folds' movements, its
  draws and every reference scored against the movements it never saw. This
  trains K models (torch, the `train` extra): minutes; `--vae-epochs` and
  `--mlp-epochs` shorten it for a quick look.

Prints a summary as JSON (`--json`: the whole metrics document). `run` computes,
draws (`gazed.evaluation.plots`) and writes them."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gazed.commands.train_motion import require_torch
from gazed.config import Config, TrainConfig
from gazed.errors import GazedError
from gazed.evaluation import heldout, naturalness
from gazed.evaluation.plots import heldout as heldout_plots
from gazed.evaluation.plots import naturalness as plots
from gazed.jsonsafe import json_safe
from gazed.motion import data
from gazed.motion.generator import MotionGenerator
from gazed.paths import models_dir, output_dir


def _grid(text: str) -> tuple[int, int]:
    try:
        a, b = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NYAWxNPITCH like 7x5, got {text!r}") from None
    if a < 2 or b < 2:
        raise argparse.ArgumentTypeError("the grid needs at least 2 x 2 points")
    return a, b


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", metavar="DIR", required=True, help="folder for the PNGs and metrics.json")
    parser.add_argument("--model", metavar="DIR", help="motion model folder (default: models/<[motion] model>)")
    parser.add_argument("--data", metavar="NAME.npz", help="human reference dataset (default: the shipped one)")
    parser.add_argument("--grid", type=_grid, default=(7, 5), metavar="NxM",
                        help="yaw x pitch points of the grid target set (default 7x5)")
    parser.add_argument("--no-figures", action="store_true", help="numbers only")
    parser.add_argument("--folds", type=int, default=5, metavar="K",
                        help="held-out folds, a model trained for each (default 5; 0: in sample only)")
    parser.add_argument("--draws", type=int, default=heldout.DRAWS, metavar="N",
                        help=f"movements per held-out target (default {heldout.DRAWS})")
    parser.add_argument("--seed", type=int, default=0, help="the folds' split and the permutations (default 0)")
    parser.add_argument("--variability", type=float, metavar="S",
                        help="use this scale on every fold (default: chosen on each fold's training movements)")
    parser.add_argument("--vae-epochs", type=int, metavar="N", help="override [train] vae_epochs for the fold models")
    parser.add_argument("--mlp-epochs", type=int, metavar="N", help="override [train] mlp_epochs for the fold models")
    parser.add_argument("--over-qi", type=int, default=0, metavar="N",
                        help="also play N held-out draws over real qi on `gazed fake-robot` (real time, ~3 s each)")
    parser.add_argument("--json", action="store_true", help="print the whole metrics document")


def main(args: argparse.Namespace, config: Config) -> int:
    from tqdm import tqdm

    src = data.resolve_dataset(args.data)
    human, fps = data.load_dataset_with_fps(src)
    moves = data.movements(human, config.train.min_frames)
    if len(moves) < 2:
        raise GazedError(f"{src}: fewer than 2 movements of >= {config.train.min_frames} frames")
    path = Path(args.model) if args.model else models_dir(config.paths.models_dir) / config.motion.model
    gen = MotionGenerator.load(path, config.motion)
    if args.folds < 0 or args.folds == 1:
        raise GazedError(f"--folds must be 0 (in sample only) or at least 2 (got {args.folds})")
    if not 1 <= args.draws <= 100:
        raise GazedError(f"--draws must be 1 to 100 (got {args.draws})")
    if args.variability is not None and not 0 <= args.variability <= 4:
        raise GazedError(f"--variability must be 0 to 4 (got {args.variability:g})")
    if args.over_qi and not args.folds:
        raise GazedError("--over-qi plays held-out draws: it needs --folds")
    if not 0 <= args.over_qi <= 1000:
        raise GazedError(f"--over-qi must be 0 to 1000 (got {args.over_qi})")
    if args.folds and len(moves) < 2 * args.folds:
        raise GazedError(f"{src}: {len(moves)} movements are too few for {args.folds} folds")
    train_cfg = config.train.model_copy(update={k: v for k, v in (("vae_epochs", args.vae_epochs),
                                                                   ("mlp_epochs", args.mlp_epochs)) if v is not None})
    if train_cfg.vae_epochs < 1 or train_cfg.mlp_epochs < 1:
        raise GazedError("--vae-epochs and --mlp-epochs must be at least 1")
    trainer = fold_trainer(train_cfg, config) if args.folds else None
    n_grid = len(naturalness.grid_targets(args.grid[0], args.grid[1], gen.alpha))
    total = len(naturalness.CONTROLLERS) * (len(moves) + n_grid)
    output_dir(args.out)
    with tqdm(total=total, desc="executing moves", unit="move", file=sys.stderr, leave=False) as bar:
        doc = run(args.out, gen, config, human, fps, grid=args.grid, figures=not args.no_figures,
                  progress=bar, model=str(path), human_source=str(src), folds=args.folds, draws=args.draws,
                  seed=args.seed, trainer=trainer, variability=args.variability, over_qi=args.over_qi,
                  say=lambda msg: tqdm.write(f"gazed: {msg}", file=sys.stderr), in_sample_done=bar.close)
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    print(json.dumps({
        "end_time_pitch_minus_yaw_median_s": doc["end_time_pitch_minus_yaw_median_s"],
        "energy_distance_to_human": doc["energy_distance_to_human"],
        "human_split_half_energy": doc["human_split_half_energy"],
        **({"held_out": held_out_summary(doc["held_out"])} if "held_out" in doc else {}),
        "metrics": str(Path(args.out) / "metrics.json"),
        "figures": doc["figures"],
        "seconds": doc["seconds"],
    }, indent=2))
    return 0


def fold_trainer(train_cfg: TrainConfig, config: Config) -> heldout.Trainer:
    """A fold model from training movements: `gazed train motion`'s recipe, in this process."""
    require_torch()
    from gazed.motion.train import train_motion  # torch: only when folds are asked for

    def train(moves: list[np.ndarray]) -> MotionGenerator:
        res = train_motion(moves, train_cfg, alpha=(config.motion.alpha_yaw, config.motion.alpha_pitch))
        return MotionGenerator(res.arrays, info=res.info, endpoint_correction=config.motion.endpoint_correction)

    return train


def play_over_qi(ho: heldout.HeldOut, n: int, config: Config, say: Callable[[str], None] | None) -> None:
    """Play `n` held-out draws over qi on a fake Nao of our own and add them to `ho`'s table."""
    import asyncio

    from gazed.bench.robot import FakeRobotProcess, free_port  # qi and a child process: only when asked
    from gazed.evaluation.over_qi import execute_over_qi  # imports qi: only when asked

    rows = ho.picks(n)
    fake = FakeRobotProcess(free_port())
    fake.start()
    def tell(done: int) -> None:
        if say is not None and (done % 10 == 0 or done == len(rows)):
            say(f"over qi: {done}/{len(rows)} moves played")

    try:
        exes = asyncio.run(execute_over_qi(fake.url, [ho.draw0(int(r)) for r in rows], config, tell))
    finally:
        fake.stop()
    ho.add_executed("vae_over_qi", rows, exes)


def held_out_summary(h: dict) -> dict:
    """The figures the issue's table asks for, per controller."""
    out = {"folds": h["folds"]["k"], "draws": h["draws"], "variability_chosen": h["variability_chosen"]}
    for c, r in h["controllers"].items():
        out[c] = {"energy_u": r["energy_u"], "p": r["energy_permutation_p"],
                  "classifier_accuracy": r["classifier_accuracy"],
                  "ks": {k: r["ks"][k] for k in heldout.KS_FEATURES}, "draw_spread": r["draw_spread"],
                  "time_to_peak_median": r["time_to_peak_median"],
                  "main_sequence_slope_ratio": r["main_sequence_slope_ratio"]}
    return out


def run(out_dir: str | os.PathLike, gen: MotionGenerator, config: Config, human: list[np.ndarray], fps: float,
        *, grid: tuple[int, int] = naturalness.GRID, figures: bool = True, progress=None, model: str = "",
        human_source: str = "", folds: int = 0, draws: int = heldout.DRAWS, seed: int = 0,
        trainer: heldout.Trainer | None = None, variability: float | None = None, over_qi: int = 0,
        say: Callable[[str], None] | None = None, in_sample_done: Callable[[], None] | None = None) -> dict:
    """Evaluate, write `metrics.json` (and the PNGs) into `out_dir`; returns the JSON document.
    `folds` >= 2 with a `trainer` adds the held-out evaluation."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ev = naturalness.evaluate(gen, config, human, fps, grid=grid, progress=progress)
    names = plots.write_figures(out, ev) if figures else []
    if in_sample_done is not None:
        in_sample_done()
    held: dict = {}
    if folds:
        if trainer is None:
            raise ValueError("held-out folds need a trainer")
        ho = heldout.evaluate(data.movements(human, config.train.min_frames), fps, config, trainer, k=folds,
                              draws=draws, seed=seed, variability=variability, progress=say)
        if over_qi:
            play_over_qi(ho, over_qi, config, say)
        held = {"held_out": ho.numbers}
        if figures:
            names += heldout_plots.write_figures(out, ho)
    doc = {"what": "gazed eval naturalness: VAE and baseline head moves executed by the simulated Nao "
                   "head, measured on its encoders, against the human recordings; held_out: models "
                   "trained per fold, judged on the movements they never saw",
           "model": model, "human_data": human_source, **ev.numbers, **held, "figures": names,
           "seconds": round(time.perf_counter() - t0, 2)}
    clean = json_safe(doc)
    (out / "metrics.json").write_text(json.dumps(clean, indent=2) + "\n", encoding="utf-8")
    return clean

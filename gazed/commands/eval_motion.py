"""`gazed eval motion --out DIR [--model DIR ...] [--data NAME.npz ...]`: the paper's
motion-model analysis (figures 4a-c, reconstructions, human-likeness) as PNGs
plus `DIR/metrics.json`. Several `--model`s are compared on the same figures
(one subfolder each); `--data` chooses the human reference data."""

from __future__ import annotations

import argparse

from gazed.config import Config


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", metavar="DIR", required=True, help="folder for the PNGs and metrics.json")
    parser.add_argument("--model", metavar="DIR", action="append",
                        help="model folder(s) (default: models/<[motion] model>); repeatable")
    parser.add_argument("--data", metavar="NAME.npz", action="append",
                        help="human reference dataset(s) (default: the shipped human data); repeatable")
    parser.add_argument("--prior-samples", type=int, default=200, metavar="N", help="prior samples (fig. 4a)")
    parser.add_argument("--grid", type=int, default=21, metavar="N", help="N x N target grid (fig. 4b)")
    parser.add_argument("--no-figures", action="store_true", help="numbers only")


def main(args: argparse.Namespace, config: Config) -> int:
    import json
    import sys
    from pathlib import Path

    from gazed.errors import GazedError
    from gazed.motion import data
    from gazed.motion.evaluate import run_eval
    from gazed.motion.generator import MotionGenerator
    from gazed.paths import REPO_ROOT, models_dir, output_dir

    if args.prior_samples < 1 or args.grid < 5:
        raise GazedError("--prior-samples must be >= 1 and --grid >= 5")
    output_dir(args.out)
    human, sources, fps = [], [], None
    for name in args.data or [None]:
        p = data.resolve_dataset(name)
        t, f = data.load_dataset_with_fps(p)
        if fps is not None and f != fps:
            raise GazedError(f"{p}: fps {f} differs from the other datasets' {fps}")
        fps = f
        human.extend(t)
        sources.append(str(p))
    if len(data.movements(human, config.train.min_frames)) < 2:
        raise GazedError("the human data has fewer than 2 movements")
    gens = []
    for m in args.model or [None]:
        path = Path(m) if m else models_dir(config.paths.models_dir) / config.motion.model
        try:
            label = str(path.resolve().relative_to(REPO_ROOT))
        except ValueError:
            label = str(path)
        gens.append((label, MotionGenerator.load(path, config.motion)))
    print(f"evaluating {len(gens)} model(s) against {len(human)} human trajectories ...", file=sys.stderr)
    doc = run_eval(args.out, gens, human, fps, min_frames=config.train.min_frames,
                   n_prior=args.prior_samples, grid_n=args.grid, figures=not args.no_figures,
                   human_sources=sources)
    keys = ("raw_endpoint_rmse_deg", "raw_endpoint_max_deg", "endpoint_rmse_deg", "endpoint_max_deg")
    print(json.dumps({k: doc[k] for k in keys} | {"metrics": str(Path(args.out) / "metrics.json"),
                                                   "figures": doc["figures"]}, indent=2))
    return 0

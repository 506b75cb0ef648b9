"""`gazed bench motion [--json] [-n N]`: time trajectory generation (numpy, no torch).

Times `MotionGenerator.generate` one target at a time, as the daemon calls it,
over targets spread across the human range; prints the per-trajectory time.
The goal is under 1 ms per trajectory.
"""

from __future__ import annotations

import argparse

from gazed.config import Config
from gazed.errors import GazedError
from gazed.motion.generator import MotionGenerator


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-n", type=int, default=2000, metavar="N", help="trajectories to time (default 2000)")
    parser.add_argument("--model", metavar="DIR", help="model folder (default: models/<[motion] model>)")
    parser.add_argument("--json", action="store_true", help="print JSON")


def main(args: argparse.Namespace, config: Config) -> int:
    import json
    import sys
    import time
    from pathlib import Path

    import numpy as np

    if args.n < 10:
        raise GazedError("-n must be at least 10")
    t0 = time.perf_counter()
    gen = MotionGenerator.load(Path(args.model) if args.model else None, config.motion,
                               models=config.paths.models_dir)
    load_ms = (time.perf_counter() - t0) * 1e3
    rng = np.random.default_rng(0)
    targets = rng.uniform([-60, -30], [60, 35], size=(args.n, 2))
    for i, (y, p) in enumerate(targets[:50]):      # warm-up
        gen.generate(y, p, seed=i)
    times = np.empty(args.n)
    for i, (y, p) in enumerate(targets):          # a new draw each, as the daemon's moves
        t = time.perf_counter()
        gen.generate(float(y), float(p), seed=i)
        times[i] = time.perf_counter() - t
    us = times * 1e6
    res = {"trajectories": args.n, "mean_us": float(us.mean()), "median_us": float(np.median(us)),
           "p99_us": float(np.percentile(us, 99)), "max_us": float(us.max()), "load_ms": load_ms,
           "torch_imported": "torch" in sys.modules, "goal_us": 1000.0,
           "meets_goal": bool(np.percentile(us, 99) < 1000.0), "variability": gen.variability}
    if args.json:
        print(json.dumps({k: (round(v, 2) if isinstance(v, float) else v) for k, v in res.items()}))
    else:
        print(f"motion generate: {res['median_us']:.0f} us median, {res['mean_us']:.0f} us mean, "
              f"{res['p99_us']:.0f} us p99 per trajectory over {args.n} "
              f"(goal < 1000 us; torch imported: {res['torch_imported']}; model load {load_ms:.1f} ms)")
    return 0

"""`gazed motion generate --yaw DEG --pitch DEG [--json]` or `--targets FILE.json [--json]`.

Prints the trajectory as `{"fps": 30.0, "yaw": [...], "pitch": [...]}`: absolute
positions in degrees relative to the start pose (first sample 0, 0), HeadYaw
positive = left, HeadPitch positive = down. With `--targets` (a JSON list of
[yaw, pitch] pairs) a list of such objects, each with its "target". The end
pose (the start pose, `--start YAW PITCH`, default the centre (0, 0), plus the
target) is clamped to the Nao's joint limits first, with a note on stderr and
`"clamped_to"` in the `--targets` output; `--no-limits` generates any target.

Variety (`[motion] variability` > 0): `--seed S` picks one draw (the record's
`draw_seed` of a move gives that move again); `--draws N` gives N draws per
target, seeds S, S+1, ... (S default 0): then the output is, per target, a list
of N trajectories, each with its "seed" (with --yaw/--pitch, that one list).
Without either, the model's mean movement, the same every time.
"""

from __future__ import annotations

import argparse
import math
import sys

from gazed.config import Config
from gazed.errors import GazedError, read_json
from gazed.motion.generator import MotionGenerator
from gazed.robot.base import NAO_HEAD


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--yaw", metavar="DEG", help="relative target yaw (+ = left)")
    parser.add_argument("--pitch", metavar="DEG", help="relative target pitch (+ = down)")
    parser.add_argument("--targets", metavar="FILE.json", help="JSON list of [yaw, pitch] targets")
    parser.add_argument("--start", nargs=2, metavar=("YAW", "PITCH"),
                        help="current absolute pose (default 0 0): start + target is clamped to the Nao's joint limits")
    parser.add_argument("--no-limits", action="store_true", help="do not clamp to the Nao's joint limits")
    parser.add_argument("--model", metavar="DIR", help="model folder (default: models/<[motion] model>)")
    parser.add_argument("--raw", action="store_true", help="no end-point correction (the network's own output)")
    parser.add_argument("--seed", type=int, metavar="S", help="the draw (a move's draw_seed in a record); "
                                                              "with --draws the first of S, S+1, ...")
    parser.add_argument("--draws", type=int, metavar="N", help="N draws per target (with [motion] variability > 0)")
    parser.add_argument("--json", action="store_true", help="print JSON (default: a short summary)")


def _number(text, what: str) -> float:
    if isinstance(text, bool):
        raise GazedError(f"{what} must be a number, got {text!r}")
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise GazedError(f"{what} must be a number of degrees, got {text!r}") from None
    if not math.isfinite(v):
        raise GazedError(f"{what} must be a finite number, got {text!r}")
    return v


def read_targets(path: str) -> list[tuple[float, float]]:
    """A JSON file holding [[yaw, pitch], ...] -> list of float pairs (GazedError otherwise)."""
    doc = read_json(path, missing="{path}: no such targets file",
                    unreadable="{path}: cannot read targets file ({err.__class__.__name__})",
                    invalid="{path}: not valid JSON (line {err.lineno}: {err.msg})")
    if not isinstance(doc, list):
        raise GazedError(f"{path}: expected a JSON list of [yaw, pitch] pairs")
    if not doc:
        raise GazedError(f"{path}: no targets (an empty list)")
    out = []
    for i, item in enumerate(doc):
        if not isinstance(item, list) or len(item) != 2 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in item):
            raise GazedError(f"{path}: item {i} is not a [yaw, pitch] pair of numbers: {item!r}")
        out.append((_number(item[0], f"{path}: item {i} yaw"), _number(item[1], f"{path}: item {i} pitch")))
    return out


def main(args: argparse.Namespace, config: Config) -> int:
    import json
    from pathlib import Path

    if args.targets is not None:
        if args.yaw is not None or args.pitch is not None:
            raise GazedError("give either --targets or --yaw/--pitch, not both")
        targets = read_targets(args.targets)
        many = True
    else:
        if args.yaw is None or args.pitch is None:
            raise GazedError("give --yaw DEG and --pitch DEG, or --targets FILE.json")
        targets = [(_number(args.yaw, "--yaw"), _number(args.pitch, "--pitch"))]
        many = False
    start = (0.0, 0.0)
    if args.start is not None:
        start = (_number(args.start[0], "--start yaw"), _number(args.start[1], "--start pitch"))
    limits = None if args.no_limits else NAO_HEAD
    gen = MotionGenerator.load(Path(args.model) if args.model else None, config.motion,
                               models=config.paths.models_dir)
    if args.draws is not None and not 1 <= args.draws <= 10000:
        raise GazedError(f"--draws must be 1 to 10000 (got {args.draws})")
    if args.seed is not None and args.seed < 0:
        raise GazedError(f"--seed must be >= 0 (got {args.seed})")
    if (args.draws is not None or args.seed is not None) and gen.variability <= 0:
        print("gazed: note: [motion] variability is 0 (or the model has no latent residuals): "
              "every draw is the same movement", file=sys.stderr)
    first = args.seed if args.seed is not None else 0
    seeds = [first + i for i in range(args.draws)] if args.draws is not None else [args.seed]
    drawn = [[gen.generate(y, p, start=start, limits=limits, correct=False if args.raw else None, seed=sd)
              for sd in seeds] for y, p in targets]
    trajs = [t[0] for t in drawn]
    for t in trajs:
        if t.clamped:
            print(f"gazed: note: target {t.requested} from {start} is beyond the Nao's joint limits; "
                  f"clamped to {tuple(round(v, 2) for v in t.target)}", file=sys.stderr)
        for note in t.notes:
            if note.startswith("overshoot"):
                print(f"gazed: note: target {t.requested}: {note}", file=sys.stderr)
    if args.json:
        if args.draws is not None:
            lists = [[t.to_json(with_target=True) for t in per] for per in drawn]
            doc = lists if many else lists[0]
        else:
            doc = [t.to_json(with_target=True) for t in trajs] if many else trajs[0].to_json()
        print(json.dumps(doc))
        return 0
    for t in (t for per in drawn for t in per):
        import numpy as np

        v = np.linalg.norm(t.deltas, axis=1) * t.fps
        note = f"  ({'; '.join(t.notes)})" if t.notes else ""
        if t.seed is not None:
            note = f" [draw {t.seed}]" + note
        print(f"target ({t.requested[0]:+.2f}, {t.requested[1]:+.2f}) deg -> end ({t.end[0]:+.2f}, "
              f"{t.end[1]:+.2f}) deg, {len(t)} samples at {t.fps:g} Hz, peak speed {v.max():.0f} deg/s{note}")
    return 0

"""`gazed sim [ROOM.toml | --source FILE] [--cost PROFILE.json] [--record F.jsonl] [--seed N] [--json]`:
the whole daemon on a simulated clock.

The same daemon as `gazed --dry-run --world ROOM.toml` (or `--source FILE`), the
same code paths, on a clock that jumps over the waiting (`gazed.clock`,
`gazed.sim`): the run takes as long as its computation, and the scorer's cost
is charged to the clock: as measured on this CPU (default) or from a cost
profile written by `gazed bench asd --write-cost PROFILE.json`, so a run shows
how a slower or faster machine would behave, late and dropped ticks included.
With a profile the same inputs, seed and profile give a byte-identical
record. It writes the record a real-time run writes (`--record`), then the
report `gazed report` prints (against the room, or `--truth`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gazed.config import Config
from gazed.daemon.lean import defer_matplotlib
from gazed.daemon.telemetry import CACHE_COUNTS
from gazed.errors import GazedError
from gazed.sim import CostProfile, seeded, simulate


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("room", metavar="ROOM.toml", nargs="?",
                        help="the simulated room (docs/world.md); without it and without --source, the demo room")
    parser.add_argument("--source", metavar="FILE", help="replay a video file (with audio) instead of a room")
    parser.add_argument("--cost", metavar="PROFILE.json",
                        help="what the scorer's work costs (`gazed bench asd --write-cost`); default: as measured "
                             "on this CPU as it runs")
    parser.add_argument("--record", metavar="FILE.jsonl", help="write the record (as `gazed --record`)")
    parser.add_argument("--duration", metavar="SECONDS", type=float, help="stop after this long (simulated)")
    parser.add_argument("--seed", type=int, help="the policy's sampling: overrides [attention] seed (default: that "
                                                 "seed, or 0 where it is unset: a simulated run is reproducible); "
                                                 "also the motion model's draws where [motion] seed is unset")
    parser.add_argument("--truth", metavar="TURNS.json|ROOM.toml", help="judge a --source run against these turns")
    parser.add_argument("--report", metavar="DIR", help="folder for the report's figures and summary.json "
                                                         "(default: RECORD_report/ beside the record)")
    parser.add_argument("--no-figures", action="store_true", help="the report's numbers only")
    parser.add_argument("--json", action="store_true", help="print the run and its report as JSON")


def main(args: argparse.Namespace, config: Config) -> int:
    if args.room and args.source:
        raise GazedError("a room and --source are two inputs: give one of them")
    if args.truth and not args.source:
        raise GazedError("--truth judges a --source run; a room is its own truth")
    if args.duration is not None and not args.duration > 0:
        raise GazedError(f"--duration must be a positive number of seconds (got {args.duration:g})")
    profile = CostProfile.load(args.cost) if args.cost else None
    config = seeded(config, args.seed)
    seed = config.attention.seed
    defer_matplotlib()
    res = simulate(config, room=args.room, source=args.source, profile=profile, record=args.record,
                   duration=args.duration)
    summary = res.summary
    out = {"simulated_s": summary["ran_s"], "wall_s": round(res.wall_s, 2),
           "speed": round(summary["ran_s"] / res.wall_s, 2) if res.wall_s > 0 else None,
           "cost": args.cost or "measured on this CPU", "seed": seed,
           "scored": summary["scored"], "late_ticks": summary["late_ticks"],
           "dropped_snapshots": summary["dropped_snapshots"], "moves": summary["moves"],
           "skipped_fixations": summary["skipped_fixations"],
           "scorer_ms_p50": summary["scorer_ms_p50"], "record": args.record,
           **{k: summary[k] for k in CACHE_COUNTS if k in summary}}
    report = _report(args, config) if args.record else None
    if args.json:
        print(json.dumps({**out, **({"report": report[0]} if report else {})}, indent=2))
    else:
        print(f"gazed sim: {out['simulated_s']:g} s simulated in {out['wall_s']:g} s ({out['speed']}x); "
              f"cost {out['cost']}; scored {out['scored']}, late {out['late_ticks']}, "
              f"dropped {out['dropped_snapshots']}; moves {out['moves']}, skipped {out['skipped_fixations']}")
        if report:
            print(report[1])
    return res.code


def _report(args: argparse.Namespace, config: Config):
    """(the JSON `gazed report --json` prints, its text) for the record just written."""
    from gazed.commands.report import brief, default_out, run, text  # (defers matplotlib: --record only)

    out = Path(args.report) if args.report else default_out(args.record)
    try:
        summary = run(args.record, out, truth=args.truth, hfov_deg=config.camera.hfov_deg,
                      size=(config.camera.width, config.camera.height), figures=not args.no_figures)
    except OSError as err:
        raise GazedError(f"--report {out}: cannot write ({err.strerror or err})") from None
    for w in summary["warnings"]:
        print(f"gazed sim: report: warning: {w}", file=sys.stderr)
    return brief(summary, out), text(summary, out)

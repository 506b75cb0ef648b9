"""`gazed report RECORD.jsonl --out DIR [--truth TURNS.json] [--skip-bad]`: plot a
daemon `--record` file (head yaw/pitch with the commanded trajectories and
fixations, face scores, moves and skips, speaker turns) and summarise it in
`DIR/summary.json`. A bad line stops it with `FILE:LINE: reason` unless
`--skip-bad` (see `gazed.evaluation.record`)."""

from __future__ import annotations

import argparse

from gazed.config import Config


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("record", metavar="RECORD.jsonl", help="a file written by `gazed --record`")
    parser.add_argument("--out", metavar="DIR", required=True, help="folder for report.png and summary.json")
    parser.add_argument("--truth", metavar="TURNS.json",
                        help="ground-truth speaker turns (e.g. gazed/assets/demo_scene.json)")
    parser.add_argument("--skip-bad", action="store_true",
                        help="skip and count malformed lines instead of stopping at the first")
    parser.add_argument("--tol-deg", type=float, default=None, metavar="DEG",
                        help="the head points at the speaker within this yaw (default 10)")
    parser.add_argument("--reaction-s", type=float, default=None, metavar="S",
                        help="reaction allowance at the start of a turn (default 2)")
    parser.add_argument("--no-figures", action="store_true", help="summary.json only")


def main(args: argparse.Namespace, config: Config) -> int:
    import json
    import sys
    from pathlib import Path

    from gazed.errors import GazedError
    from gazed.evaluation import report

    tol = report.POINT_TOL_DEG if args.tol_deg is None else args.tol_deg
    reaction = report.REACTION_S if args.reaction_s is None else args.reaction_s
    if not tol > 0 or reaction < 0:
        raise GazedError("--tol-deg must be > 0 and --reaction-s >= 0")
    try:
        summary = report.run(args.record, args.out, truth=args.truth, skip_bad=args.skip_bad,
                             hfov_deg=config.camera.hfov_deg, size=(config.camera.width, config.camera.height),
                             tol_deg=tol, reaction_s=reaction, figures=not args.no_figures)
    except OSError as err:          # the output folder
        raise GazedError(f"--out {args.out}: cannot write ({err.strerror or err})") from None
    if summary["skipped_bad_lines"]:
        lines = ", ".join(str(b["line"]) for b in summary["bad_lines"][:5])
        print(f"gazed report: skipped {summary['skipped_bad_lines']} bad line(s) (first: {lines})", file=sys.stderr)
    if summary["truncated_last_line"]:
        print("gazed report: the last line is unfinished (the daemon stopped mid-write); dropped", file=sys.stderr)
    brief = {"moves": summary["moves"], "fixations": summary["fixations"],
             "joints_rate_hz": summary["joints_rate_hz"]}
    if "truth" in summary:
        t = summary["truth"]
        brief["truth"] = {k: t.get(k) for k in ("share_on_speaker", "share_on_speaker_after_reaction",
                                                "fixations_on_speaker_share", "speaker_probability")}
    brief["summary"] = str(Path(args.out) / "summary.json")
    brief["figures"] = summary["figures"]
    print(json.dumps(brief, indent=2))
    return 0

"""`gazed bench asd [--faces N] [--ticks K] [--json] [--no-eager]`: time one real-time scoring tick.

A tick = `SpeakerScorer.score` of a 1 s buffer (25 frames, audio) with 0.5 s
new, on a scene of N faces composed from the real clips: face detection of
the new frames, tracking, crops, MFCC and the ONNX model, each in ms, and
the whole tick (`tick_ms`). In the same run the reference-style eager
PyTorch model scores the same model inputs (`eager_ms_per_face`, and the
ratio `speedup_vs_eager`). Targets: a 3-face tick <= 80 ms (paper: 200 ms);
model <= 20 ms per face and >= 4x faster than eager.
"""

from __future__ import annotations

import argparse

from gazed.config import Config
from gazed.errors import GazedError


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--faces", type=int, default=3, metavar="N", help="faces in the scene (default 3)")
    parser.add_argument("--ticks", type=int, default=20, metavar="K", help="ticks to time (default 20)")
    parser.add_argument("--no-eager", action="store_true", help="skip the eager PyTorch comparison (no torch)")
    parser.add_argument("--json", action="store_true", help="print JSON")


def main(args: argparse.Namespace, config: Config) -> int:
    import json

    if not 1 <= args.faces <= 6:
        raise GazedError("--faces must be 1 to 6 (people side by side in a 640x480 frame)")
    if args.ticks < 1:
        raise GazedError("--ticks must be at least 1")
    if not args.no_eager:
        try:
            import torch  # noqa: F401
        except ImportError:
            raise GazedError("the eager comparison needs torch (pip install '.[train]'), or pass --no-eager") from None
    from gazed.bench.asd_pipeline import bench_ticks

    res = bench_ticks(args.faces, args.ticks, config, eager=not args.no_eager)
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    f = lambda v: "-" if v is None else f"{v:.1f}"  # noqa: E731
    print(f"{res['faces']} face(s) ({res['faces_tracked']} tracked), {res['ticks']} ticks, "
          f"weights {res['weights']}, {res['threads']} threads")
    print(f"  detection {f(res['detection_ms'])} ms | tracking {f(res['tracking_ms'])} ms | "
          f"crops {f(res['crops_ms'])} ms | mfcc {f(res['mfcc_ms'])} ms | model {f(res['model_ms'])} ms")
    print(f"  tick {f(res['tick_ms'])} ms median, {f(res['tick_ms_p90'])} ms p90 (target 80 ms at 3 faces)")
    print(f"  model {f(res['model_ms_per_face'])} ms/face, eager {f(res['eager_ms_per_face'])} ms/face, "
          f"x{f(res['speedup_vs_eager'])}")
    return 0

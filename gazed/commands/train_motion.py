"""`gazed train motion [--data NAME.npz ...] [--out DIR]`: train the VAE and the fixation MLP.

Writes `motion.npz` (plain arrays, read without torch) and `training.json`
(what it was trained on: data files with sha256, counts, hyper-parameters,
final losses, seed, and the raw end-point error on the 21 x 21 grid) to
`--out`, by default `models/<[motion] model>`.
"""

from __future__ import annotations

import argparse

from gazed.config import Config


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", metavar="NAME.npz", action="append",
                        help="dataset file(s) in the deltas_deg/offsets/fps layout; repeatable "
                             "(default: the shipped human data)")
    parser.add_argument("--out", metavar="DIR", help="model folder (default: models/<[motion] model>)")
    parser.add_argument("--seed", type=int, help="override [train] seed")
    parser.add_argument("--vae-epochs", type=int, metavar="N", help="override [train] vae_epochs")
    parser.add_argument("--mlp-epochs", type=int, metavar="N", help="override [train] mlp_epochs")


def main(args: argparse.Namespace, config: Config) -> int:
    import json
    import platform
    import sys
    import time

    from gazed.errors import GazedError
    from gazed.motion import data
    from gazed.paths import REPO_ROOT, models_dir, output_dir

    try:
        import torch  # noqa: F401
    except ImportError:
        raise GazedError("training needs torch: install the 'train' extra (scripts/setup does)") from None
    from tqdm import tqdm

    from gazed.motion.evaluate import grid_errors
    from gazed.motion.generator import MotionGenerator, save_model
    from gazed.motion.train import train_motion

    overrides = {k: v for k, v in (("seed", args.seed), ("vae_epochs", args.vae_epochs),
                                   ("mlp_epochs", args.mlp_epochs)) if v is not None}
    for k, v in overrides.items():
        if k != "seed" and v < 1:
            raise GazedError(f"--{k.replace('_', '-')} must be at least 1")
    cfg = config.train.model_copy(update=overrides)

    sources = args.data or [None]
    trajs, files = [], []
    fps = None
    for name in sources:
        path = data.resolve_dataset(name)
        t, f = data.load_dataset_with_fps(path)
        if fps is not None and f != fps:
            raise GazedError(f"{path}: fps {f} differs from the other datasets' {fps}")
        fps = f
        too_long = [i for i, x in enumerate(t) if len(x) > 60]
        if too_long:
            raise GazedError(f"{path}: trajectory {too_long[0]} is longer than 60 frames")
        moves = data.movements(t, cfg.min_frames)
        try:
            shown = str(path.resolve().relative_to(REPO_ROOT))
        except ValueError:
            shown = str(path)
        files.append({"path": shown, "sha256": data.sha256(path), "trajectories": len(t),
                      "movements": len(moves)})
        trajs.extend(t)
    if fps != config.motion.fps:
        raise GazedError(f"datasets are at {fps} fps but [motion] fps is {config.motion.fps}")
    if len(data.movements(trajs, cfg.min_frames)) < 2:
        raise GazedError(f"need at least 2 movements of >= {cfg.min_frames} frames in the data")

    out = output_dir(args.out if args.out else models_dir(config.paths.models_dir) / config.motion.model)
    bar = tqdm(total=cfg.vae_epochs + cfg.mlp_epochs, desc="train motion", unit="epoch",
               file=sys.stderr, dynamic_ncols=True)

    def progress(stage: str, epoch: int, parts: dict) -> None:
        bar.update(1)
        if epoch % 10 == 0:
            key = "loss" if stage == "vae" else "latent_mse"
            bar.set_postfix_str(f"{stage} {key}={parts[key]:.4f}")

    t0 = time.monotonic()
    result = train_motion(trajs, cfg, alpha=(config.motion.alpha_yaw, config.motion.alpha_pitch),
                          fps=fps, progress=progress)
    bar.close()
    elapsed = time.monotonic() - t0

    gen = MotionGenerator(result.arrays, endpoint_correction=False)
    raw = grid_errors(gen, corrected=False)
    info = {
        "what": "gazed head-motion model: VAE decoder + fixation MLP (+ encoder for evaluation), "
                "plain float32 arrays in motion.npz, read by gazed.motion.generator without torch",
        "data": files,
        **result.info,
        "seed": cfg.seed,
        "hyper_parameters": cfg.model_dump(mode="json"),
        "alpha": [config.motion.alpha_yaw, config.motion.alpha_pitch],
        "fps": fps,
        "raw_grid_endpoint_rmse_deg": round(raw["rmse"], 4),
        "raw_grid_endpoint_max_deg": round(raw["max"], 4),
        "train_seconds": round(elapsed, 1),
        "torch": torch.__version__,
        "python": platform.python_version(),
    }
    save_model(out, result.arrays, info)
    print(json.dumps({"out": str(out), "movements": info["n_movements"],
                      "raw_grid_endpoint_rmse_deg": info["raw_grid_endpoint_rmse_deg"],
                      "raw_grid_endpoint_max_deg": info["raw_grid_endpoint_max_deg"],
                      "final_losses": info["final_losses"]}, indent=2))
    return 0

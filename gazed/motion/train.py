"""Training of the VAE and the fixation MLP (torch; never imported at run time).

`train_motion(trajs, cfg)` follows the paper's appendix: VAE with Adam
(lr 1e-3, betas (0.9, 0.999)), batch 16, 500 epochs; then the fixation MLP
from normalised end points to the encoder's latent means, Adam lr 1e-3, full
batch, 500 epochs. The result is a dict of plain float32 arrays in the layout
`gazed.motion.generator` reads (no torch needed to use it).

Deterministic: one seed drives the initial weights, the shuffling and the
VAE's sampling noise (explicit torch.Generator objects), and torch's
deterministic algorithms are switched on for the run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from gazed import paper
from gazed.config import TrainConfig
from gazed.motion import data
from gazed.motion.vae import FixationMLP, TrajectoryVAE, linear_layers, vae_loss


@dataclass
class TrainResult:
    arrays: dict[str, np.ndarray]
    info: dict = field(default_factory=dict)


def _seed_all(seed: int) -> None:
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True)


def _export(prefix: str, seq: torch.nn.Sequential) -> dict[str, np.ndarray]:
    out = {}
    for i, lin in enumerate(linear_layers(seq)):
        out[f"{prefix}_w{i}"] = lin.weight.detach().numpy().T.astype(np.float32).copy()   # (in, out)
        out[f"{prefix}_b{i}"] = lin.bias.detach().numpy().astype(np.float32).copy()
    return out


def train_vae(x: np.ndarray, cfg: TrainConfig, progress: Callable[[int, dict], None] | None = None
              ) -> tuple[TrajectoryVAE, dict]:
    """Fit the VAE on padded deltas x (N, 60, 2). Returns the model and the last epoch's losses."""
    _seed_all(cfg.seed)
    model = TrajectoryVAE(x.shape[1], cfg.latent_dim, list(cfg.vae_hidden))
    opt = torch.optim.Adam(model.parameters(), lr=cfg.vae_lr, betas=tuple(cfg.betas))
    xt = torch.as_tensor(x, dtype=torch.float32)
    g_shuffle = torch.Generator().manual_seed(cfg.seed + 1)
    g_noise = torch.Generator().manual_seed(cfg.seed + 2)
    last: dict = {}
    for epoch in range(cfg.vae_epochs):
        model.train()
        perm = torch.randperm(len(xt), generator=g_shuffle)
        sums = {"loss": 0.0, "velocity": 0.0, "position": 0.0, "kl": 0.0}
        for i in range(0, len(xt), cfg.vae_batch):
            xb = xt[perm[i: i + cfg.vae_batch]]
            x_hat, mu, logvar = model(xb, generator=g_noise)
            loss, parts = vae_loss(xb, x_hat, mu, logvar, cfg.lambda_pos, cfg.lambda_kl)
            opt.zero_grad()
            loss.backward()
            opt.step()
            w = len(xb) / len(xt)
            sums["loss"] += loss.item() * w
            for k, v in parts.items():
                sums[k] += v * w
        last = sums
        if progress:
            progress(epoch, sums)
    return model, last


def _fixation_inputs(trajs_end: np.ndarray, cfg_alpha: tuple[float, float]) -> torch.Tensor:
    return torch.as_tensor(trajs_end * np.asarray(cfg_alpha), dtype=torch.float32)


def train_fixation(vae: TrajectoryVAE, x: np.ndarray, alpha: tuple[float, float], cfg: TrainConfig,
                   progress: Callable[[int, dict], None] | None = None) -> tuple[FixationMLP, dict]:
    """Fit the MLP from normalised end points to the encoder's latent means (full batch).

    The paper's loss is the latent MSE alone; with it the raw end-point error on
    the 21 x 21 grid stays high, because the decoder misses the end point even
    of the encoder's own means and the MLP interpolates between them. So,
    beyond the paper, the decoded end-point error is added (weight
    `mlp_endpoint_weight`, in deg^2) on the training targets and on
    `mlp_endpoint_samples` random targets per epoch, uniform in the normalised
    box [-1, 1]^2; the decoder stays frozen. That lowers the grid error a lot
    while the latent MSE rises only slightly (latents stay where the
    encoder puts human movements; the figures: the README's motion table).
    Set the weight to 0 for the paper's recipe.
    """
    torch.manual_seed(cfg.seed + 3)
    vae.eval()
    for p in vae.parameters():
        p.requires_grad_(False)
    xt = torch.as_tensor(x, dtype=torch.float32)
    with torch.no_grad():
        mu, _ = vae.encode(xt)
    ends = torch.as_tensor(x.sum(axis=1), dtype=torch.float32)
    inputs = _fixation_inputs(x.sum(axis=1), alpha)
    inv_alpha = torch.as_tensor(1.0 / np.asarray(alpha), dtype=torch.float32)
    g = torch.Generator().manual_seed(cfg.seed + 4)
    net = FixationMLP(cfg.latent_dim, list(cfg.mlp_hidden))
    opt = torch.optim.Adam(net.parameters(), lr=cfg.mlp_lr, betas=tuple(cfg.betas))
    last: dict = {}
    for epoch in range(cfg.mlp_epochs):
        z = net(inputs)
        latent = ((z - mu) ** 2).sum(-1).mean()
        loss = latent
        parts = {"latent_mse": 0.0}
        if cfg.mlp_endpoint_weight > 0:
            end = ((vae.decode(z).sum(1) - ends) ** 2).sum(-1).mean()
            loss = loss + cfg.mlp_endpoint_weight * end
            parts["endpoint_mse_train"] = end.item()
            if cfg.mlp_endpoint_samples > 0:
                r = torch.rand((cfg.mlp_endpoint_samples, 2), generator=g) * 2 - 1
                end_r = ((vae.decode(net(r)).sum(1) - r * inv_alpha) ** 2).sum(-1).mean()
                loss = loss + cfg.mlp_endpoint_weight * end_r
                parts["endpoint_mse_box"] = end_r.item()
        opt.zero_grad()
        loss.backward()
        opt.step()
        parts["latent_mse"] = latent.item()
        last = parts
        if progress:
            progress(epoch, parts)
    for p in vae.parameters():
        p.requires_grad_(True)
    return net, last


def train_motion(trajs: list[np.ndarray], cfg: TrainConfig, alpha: tuple[float, float] | None = None,
                 fps: float = paper.MOTION_FPS,
                 progress: Callable[[str, int, dict], None] | None = None) -> TrainResult:
    """Train both networks on movements (list of (T, 2) robot-convention deltas)."""
    alpha = alpha or (paper.ALPHA_YAW, paper.ALPHA_PITCH)
    moves = data.movements(trajs, cfg.min_frames)
    if len(moves) < 2:
        raise ValueError(f"need at least 2 movements of >= {cfg.min_frames} frames, got {len(moves)}")
    x = data.pad(moves, paper.TRAJ_LEN)
    torch.set_num_threads(max(1, min(2, torch.get_num_threads())))
    vae, vae_last = train_vae(x, cfg, (lambda e, p: progress("vae", e, p)) if progress else None)
    net, mlp_last = train_fixation(vae, x, alpha, cfg, (lambda e, p: progress("mlp", e, p)) if progress else None)
    ends = x.sum(axis=1)
    arrays = {**_export("enc", vae.encoder), **_export("dec", vae.decoder), **_export("mlp", net.net)}
    arrays["latent_residuals"] = residuals(vae, net, x, alpha)
    arrays.update({
        "alpha": np.asarray(alpha, dtype=np.float64),
        "fps": np.float64(fps),
        "length": np.int64(paper.TRAJ_LEN),
        "latent_dim": np.int64(cfg.latent_dim),
        "human_min": ends.min(axis=0),
        "human_max": ends.max(axis=0),
    })
    info = {
        "n_movements": len(moves),
        "n_dropped_short": len(trajs) - len(moves),
        "final_losses": {"vae": _round(vae_last), "mlp": _round(mlp_last)},
        "human_range_deg": {"yaw": [float(ends[:, 0].min()), float(ends[:, 0].max())],
                            "pitch": [float(ends[:, 1].min()), float(ends[:, 1].max())]},
    }
    return TrainResult(arrays=arrays, info=info)


def residuals(vae: TrajectoryVAE, net: FixationMLP, x: np.ndarray, alpha: tuple[float, float]) -> np.ndarray:
    """(N, latent) float32: each training movement's encoder mean minus the MLP's
    latent for its end point, the style a draw adds (`gazed.motion.generator`)."""
    with torch.no_grad():
        mu, _ = vae.encode(torch.as_tensor(x, dtype=torch.float32))
        z = net(_fixation_inputs(x.sum(axis=1), alpha))
    return (mu - z).numpy().astype(np.float32)


def _round(d: dict) -> dict:
    return {k: (round(v, 6) if isinstance(v, float) and math.isfinite(v) else v) for k, v in d.items()}

"""Issue 21: the motion model judged out of sample. The two-sample estimators, the
folds, the model's seeded draws, and `gazed eval naturalness --folds` end to end
(few epochs: the numbers of the full run are in the README, not judged here)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gazed.cli import main as cli_main
from gazed.config import Config, MotionConfig
from gazed.evaluation import heldout
from gazed.evaluation import two_sample as ts
from gazed.evaluation.folds import end_point_clusters, make_folds
from gazed.evaluation.motion import grid_targets
from gazed.motion import data, metrics
from gazed.motion.generator import MotionGenerator
from gazed.paths import models_dir
from gazed.robot.base import PITCH_MAX_SPEED_DPS, YAW_MAX_SPEED_DPS


@pytest.fixture(scope="module")
def moves() -> list[np.ndarray]:
    human, _ = data.load_dataset_with_fps()
    return data.movements(human, 5)


@pytest.fixture(scope="module")
def gen() -> MotionGenerator:
    cfg = Config()
    return MotionGenerator.load(models_dir(cfg.paths.models_dir) / cfg.motion.model, cfg.motion)


# ---- the estimators ---------------------------------------------------------------
def test_unbiased_energy_is_zero_on_one_distribution_where_the_biased_one_is_not():
    rng = np.random.default_rng(0)
    u, v = [], []
    for _ in range(300):
        a, b = rng.standard_normal((40, 3)), rng.standard_normal((40, 3))
        u.append(ts.energy_u(a, b))
        v.append(metrics.energy_distance(a, b) ** 2)       # the biased V-statistic
    se = np.std(u) / np.sqrt(len(u))
    assert abs(np.mean(u)) < 3 * se
    assert np.mean(v) > 10 * se                            # the bias the issue measured
    assert min(u) < 0                                      # unbiased: it can go below 0


def test_energy_and_its_permutation_test_see_a_difference():
    rng = np.random.default_rng(1)
    a = rng.standard_normal((60, 3))
    same = rng.standard_normal((60, 3))
    other = rng.standard_normal((60, 3)) * np.array([1.0, 1.0, 1.8]) + np.array([0.6, 0.0, 0.0])
    e_same, p_same = ts.permutation_p(a, same, n_perm=199, seed=0)
    e_other, p_other = ts.permutation_p(a, other, n_perm=199, seed=0)
    assert e_other > 0.2 > e_same
    assert p_other <= 0.01
    assert p_same > 0.05
    assert ts.energy_u(a, other) == pytest.approx(e_other)


def test_classifier_two_sample_accuracy():
    rng = np.random.default_rng(2)
    t = np.linspace(0, 1, 20)
    bell = np.sin(np.pi * t)
    late = np.sin(np.pi * t ** 0.7)
    a = bell + 0.05 * rng.standard_normal((150, 20))
    b = bell + 0.05 * rng.standard_normal((150, 20))
    c = late + 0.05 * rng.standard_normal((150, 20))
    assert 0.38 <= ts.classifier_accuracy(a, b) <= 0.62
    assert ts.classifier_accuracy(a, c) >= 0.9


def test_robust_scale_uses_the_reference_only():
    ref = np.array([[0.0, 10.0], [1.0, 20.0], [2.0, 30.0], [3.0, 40.0], [4.0, 50.0]])
    sc = ts.RobustScale.fit(ref)
    assert np.allclose(sc(ref)[2], [0.0, 0.0])
    assert np.allclose(sc([[4.0, 50.0]]), [[1.0, 1.0]])   # IQR 2 and 20


# ---- the folds ----------------------------------------------------------------------
def test_folds_hold_every_movement_out_once_and_never_train_on_it(moves):
    ends = data.end_points(moves)
    folds = make_folds(ends, 5, seed=0)
    held = np.concatenate([folds.test(f) for f in range(5)])
    assert sorted(held.tolist()) == list(range(len(moves)))
    for f in range(5):
        assert not set(folds.test(f)) & set(folds.train(f))
        assert len(folds.train(f)) + len(folds.test(f)) == len(moves)
        # both kinds of held-out movement: repeats of targets the model knows, and new targets
        rep = len(folds.repeated(f))
        assert 0 < rep < len(folds.test(f))
    assert np.array_equal(make_folds(ends, 5, seed=0).fold, folds.fold)
    assert not np.array_equal(make_folds(ends, 5, seed=1).fold, folds.fold)


def test_clusters_group_end_points_within_the_radius():
    ends = np.array([[0.0, 0.0], [3.0, 0.0], [30.0, 0.0], [0.0, 4.0], [31.0, 1.0]])
    lab = end_point_clusters(ends, 5.0)
    assert lab[0] == lab[1] == lab[3] and lab[2] == lab[4] and lab[0] != lab[2]


# ---- the model's draws --------------------------------------------------------------
def test_shipped_model_varies_its_moves(gen):
    assert gen.variability > 0 and gen.residuals is not None and len(gen.residuals) >= 100


def test_seeded_draws_repeat_differ_and_land(gen):
    targets = [(30.0, 10.0), (-20.0, -5.0), (5.0, 15.0), (-60.0, 20.0)]
    for y, p in targets:
        a = [gen.generate(y, p, seed=s) for s in range(12)]
        b = [gen.generate(y, p, seed=s) for s in range(12)]
        for t, u in zip(a, b):
            assert np.array_equal(t.positions, u.positions) and t.seed == u.seed
        speeds = [np.abs(np.diff(t.positions, axis=0)).max() for t in a]
        assert len({round(float(v), 6) for v in speeds}) >= 6      # different seeds, different movements
        for t in a:
            assert np.hypot(t.end[0] - y, t.end[1] - p) < 0.1
    still = gen.with_variability(0.0)
    assert np.array_equal(still.generate(30, 10, seed=1).positions, still.generate(30, 10, seed=2).positions)
    assert still.generate(30, 10, seed=1).seed is None


def test_draws_stay_within_the_nao_s_joint_speeds(gen):
    """Even the largest moves the head allows, drawn with the model's variability."""
    t = grid_targets(9, gen.alpha) * 2.0                      # twice the normalised box: beyond the human range
    for s in range(5):
        d = gen.generate_deltas(t, seeds=[s * 1000 + i for i in range(len(t))])
        v = np.abs(d).max(axis=1) * gen.fps                    # per axis, deg/s
        assert v[:, 0].max() < YAW_MAX_SPEED_DPS and v[:, 1].max() < PITCH_MAX_SPEED_DPS


def test_vectorised_draws_match_single_draws(gen):
    t = np.array([[25.0, 5.0], [-15.0, 10.0]])
    d = gen.generate_deltas(t, seeds=[7, 8])
    for row, (y, p), s in zip(d, t, (7, 8)):
        assert np.allclose(np.cumsum(row, axis=0)[-1], gen.generate(y, p, seed=s).end, atol=1e-9)
        assert np.allclose(np.cumsum(row, axis=0), gen.generate(y, p, seed=s).positions[1:], atol=1e-9)


def test_a_model_without_residuals_warns_and_stays_deterministic(tmp_path, gen, caplog):
    with np.load(models_dir("models") / "motion" / "motion.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != "latent_residuals"}
    np.savez(tmp_path / "motion.npz", **arrays)
    old = MotionGenerator.load(tmp_path, MotionConfig(variability=1.0))
    assert "no latent_residuals" in caplog.text
    assert old.variability == 0.0
    assert np.array_equal(old.generate(20, 5, seed=1).positions, old.generate(20, 5, seed=2).positions)


def test_motion_generate_draws_json(capsys):
    assert cli_main(["motion", "generate", "--yaw", "30", "--pitch", "10", "--draws", "3", "--seed", "40",
                     "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [t["seed"] for t in doc] == [40, 41, 42]
    assert len({tuple(t["yaw"]) for t in doc}) == 3
    for t in doc:
        assert abs(t["yaw"][-1] - 30) < 0.1 and abs(t["pitch"][-1] - 10) < 0.1
    assert cli_main(["motion", "generate", "--yaw", "30", "--pitch", "10", "--seed", "41", "--json"]) == 0
    one = json.loads(capsys.readouterr().out)
    assert one["yaw"] == doc[1]["yaw"] and one["seed"] == 41


def test_motion_generate_draws_per_target(tmp_path, capsys):
    f = tmp_path / "t.json"
    f.write_text("[[20, 5], [-10, 0]]")
    assert cli_main(["motion", "generate", "--targets", str(f), "--draws", "2", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc) == 2 and all(len(per) == 2 for per in doc)
    assert doc[1][0]["target"] == [-10, 0] and [t["seed"] for t in doc[0]] == [0, 1]
    assert cli_main(["motion", "generate", "--yaw", "3", "--pitch", "1", "--draws", "0"]) == 2
    assert "--draws" in capsys.readouterr().err


# ---- the command, end to end --------------------------------------------------------
def test_eval_naturalness_folds_end_to_end(tmp_path, capsys, moves):
    out = tmp_path / "nat"
    assert cli_main(["eval", "naturalness", "--out", str(out), "--folds", "2", "--draws", "2",
                     "--vae-epochs", "4", "--mlp-epochs", "4", "--over-qi", "3", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    h = doc["held_out"]
    assert sum(h["folds"]["held_out"]) == len(moves)
    assert len(h["variability_chosen"]) == 2
    assert set(h["controllers"]) == set(heldout.CONTROLLERS) | {"vae_over_qi", "vae_executed_same_moves"}
    # the same draws played over real qi by the fake Nao move as they do in process (same servo model;
    # real time, so a frame of timing either way)
    qi = h["vae_over_qi_vs_in_process"]
    assert qi["moves"] == 3 and qi["end_error_deg_max"] < 0.5
    assert qi["peak_speed_abs_log_ratio_median"] < 0.1 and qi["duration_abs_diff_median_s"] <= 0.1
    for r in (h["controllers"][c] for c in heldout.CONTROLLERS):
        assert np.isfinite(r["energy_u"]) and 0 < r["energy_permutation_p"] <= 1
        assert 0 <= r["classifier_accuracy"] <= 1
        assert set(heldout.KS_FEATURES) <= set(r["ks"])
    # a deterministic controller has no spread between draws; replaying people has the person's
    assert h["controllers"]["vae_deterministic"]["draw_spread"] is None
    assert h["controllers"]["replay_nearby"]["draw_spread"]["duration_cv"] > 0.05
    assert h["human"]["repeats"]["clusters"] >= 10
    assert h["jitter"]["power_share_above_hz"] < 0.05
    assert {"heldout_distributions.png", "heldout_draws.png"} <= set(doc["figures"])
    for name in doc["figures"]:
        assert (out / name).stat().st_size > 10_000
    assert json.loads((out / "metrics.json").read_text())["held_out"]["draws"] == 2


@pytest.mark.parametrize("argv, needle", [
    (["--folds", "1"], "--folds"), (["--draws", "0"], "--draws"), (["--variability", "-1"], "--variability"),
    (["--folds", "100"], "too few"), (["--folds", "0", "--over-qi", "2"], "--over-qi"),
])
def test_eval_naturalness_bad_flags_are_one_line(tmp_path, capsys, argv, needle):
    assert cli_main(["eval", "naturalness", "--out", str(tmp_path / "o"), "--no-figures", *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err

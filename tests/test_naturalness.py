"""`gazed eval naturalness`: the committed motion model and the baseline, executed
by the real SimulatedHead, measured against the shipped human data."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from gazed.cli import main as cli_main
from gazed.commands import eval_naturalness
from gazed.config import Config
from gazed.evaluation import naturalness as nat
from gazed.motion import data, metrics
from gazed.motion.generator import MotionGenerator
from gazed.paths import models_dir
from gazed.robot.sim import PITCH_MAX_SPEED_DPS, YAW_MAX_SPEED_DPS

FPS = 30.0


@pytest.fixture(scope="module")
def config() -> Config:
    return Config()


@pytest.fixture(scope="module")
def gen(config) -> MotionGenerator:
    return MotionGenerator.load(models_dir(config.paths.models_dir) / config.motion.model, config.motion)


@pytest.fixture(scope="module")
def doc(tmp_path_factory, gen, config) -> dict:
    human, fps = data.load_dataset_with_fps()
    out = tmp_path_factory.mktemp("nat")
    return eval_naturalness.run(out, gen, config, human, fps, figures=False)


# ---- the executor ---------------------------------------------------------------
def test_a_command_takes_effect_when_it_arrives(config):
    head = nat.make_head(config)
    t, y, p = nat.execute(head, [nat.Command(0.5, 20.0, 0.0)])
    before, after = t < 0.5 - 1e-9, t > 0.6
    assert np.all(y[before] == 0.0)
    assert np.all(y[after] > 0.0)
    assert abs(y[-1] - 20.0) <= nat.SETTLE_TOL_DEG
    assert np.allclose(np.diff(t), nat.CONTROL_CYCLE_S)      # one encoder reading per control cycle


def test_baseline_joints_run_on_their_own(config):
    """setAngles at fraction f: each joint ramps at f x its own max speed, so
    the end-time difference is pitch/(f v_pitch) - yaw/(f v_yaw)."""
    f = config.motion.baseline_speed_fraction
    target = (30.0, 10.0)
    ex = nat.execute_baseline(nat.make_head(config), target, f)
    y, p = ex.resampled(FPS)
    measured = metrics.end_time_asynchrony(y, p, FPS)
    theory = target[1] / (f * PITCH_MAX_SPEED_DPS) - target[0] / (f * YAW_MAX_SPEED_DPS)
    assert theory < -0.3
    assert measured == pytest.approx(theory, abs=0.1)
    assert ex.end_error_deg < 0.1


def test_vae_is_streamed_and_lands(config, gen):
    target = (30.0, 10.0)
    ex = nat.execute_vae(gen, nat.make_head(config), target)
    assert ex.planned is not None and len(ex.planned) == 61
    assert ex.end_error_deg < 0.1
    # the encoders follow the set-points a servo lag behind, never ahead
    plan_t = np.arange(len(ex.planned)) / FPS
    mid = (ex.t > 0.2) & (ex.t < 0.8)
    planned_yaw = np.interp(ex.t[mid], plan_t, ex.planned[:, 0])
    assert np.all(ex.yaw[mid] <= planned_yaw + 1e-6)
    assert np.max(planned_yaw - ex.yaw[mid]) < 8.0
    # the VAE's yaw and pitch end together, unlike the baseline's
    y, p = ex.resampled(FPS)
    base = nat.execute_baseline(nat.make_head(config), target, config.motion.baseline_speed_fraction)
    by, bp = base.resampled(FPS)
    assert metrics.end_time_asynchrony(y, p, FPS) > metrics.end_time_asynchrony(by, bp, FPS) + 0.2


# ---- the evaluation ---------------------------------------------------------------
def test_baseline_pitch_ends_before_its_yaw(doc):
    """The paper: the default controller's pitch terminates before its yaw."""
    c = doc["controllers"]
    base = c["baseline"]["end_time_pitch_minus_yaw_s"]
    human = c["human"]["end_time_pitch_minus_yaw_s"]
    vae = c["vae"]["end_time_pitch_minus_yaw_s"]
    assert base["n"] >= 50
    assert base["median"] < -2.0 / FPS
    assert base["share_pitch_first"] > 0.5
    for other in (human, vae):
        assert other["median"] > base["median"] + 0.15
        assert other["share_pitch_first"] < 0.3
    assert abs(vae["median"] - human["median"]) < abs(base["median"] - human["median"])
    assert doc["end_time_pitch_minus_yaw_median_s"]["baseline"] == base["median"]


def test_vae_is_closer_to_the_human_set(doc):
    c = doc["controllers"]
    e = doc["energy_distance_to_human"]
    assert 0 < doc["human_split_half_energy"] < e["vae"] < e["baseline"]
    assert e["baseline"] > 1.5 * e["vae"]
    # main sequence: the human peak speed grows with amplitude, the baseline's hardly does
    hs = c["human"]["main_sequence"]["slope_dps_per_deg"]
    assert c["vae"]["main_sequence"]["slope_dps_per_deg"] == pytest.approx(hs, rel=0.35)
    assert c["baseline"]["main_sequence"]["slope_dps_per_deg"] < 0.3 * hs
    # bell-shaped velocity profile (human ~1.8) against the baseline's plateau
    ptm = {k: c[k]["measures"]["peak_to_mean"]["median"] for k in ("human", "vae", "baseline")}
    assert abs(ptm["vae"] - ptm["human"]) < 0.2 < abs(ptm["baseline"] - ptm["human"])
    ks = {k: c[k]["vs_human"]["per_measure"] for k in ("vae", "baseline")}
    for m in ("peak_speed_dps", "end_asynchrony_s", "peak_to_mean"):
        assert ks["vae"][m]["ks"] < ks["baseline"][m]["ks"]
    # same targets: the amplitudes match the human set's (only joint-limit clamping differs)
    assert ks["vae"]["amplitude_deg"]["ks"] < 0.1 and ks["baseline"]["amplitude_deg"]["ks"] < 0.1


def test_every_executed_move_lands(doc):
    for c in ("vae", "baseline"):
        assert doc["controllers"][c]["executed_end_error_deg"]["max"] < 0.1
    assert doc["targets"]["human_end_points"] == doc["n_human_movements"] == 167
    json.dumps(doc)   # JSON-clean (NaN -> null)


def test_set_distances():
    rng = np.random.default_rng(1)
    a = rng.normal(size=300)
    assert metrics.wasserstein_1d(a, a + 0.7) == pytest.approx(0.7)
    assert metrics.wasserstein_1d(a, a) == 0.0
    x = rng.normal(size=(200, 3))
    y = rng.normal(size=(200, 3))
    assert metrics.energy_distance(x, x) == pytest.approx(0.0, abs=1e-9)
    near, far = metrics.energy_distance(x, y), metrics.energy_distance(x, y + 1.0)
    assert near < 0.3 < far
    with_nan = np.vstack([x, [[np.nan, 0, 0]]])
    assert metrics.energy_distance(with_nan, y) == pytest.approx(near)


# ---- the command ---------------------------------------------------------------
def test_command_writes_metrics_and_figures(tmp_path, capsys):
    out = tmp_path / "nat"
    assert cli_main(["eval", "naturalness", "--out", str(out), "--grid", "3x3", "--folds", "0"]) == 0
    printed = json.loads(capsys.readouterr().out)
    doc = json.loads((out / "metrics.json").read_text())
    assert printed["end_time_pitch_minus_yaw_median_s"] == doc["end_time_pitch_minus_yaw_median_s"]
    assert set(doc["controllers"]) == {"human", "vae", "baseline", "vae_planned"}
    assert doc["controllers"]["vae"]["grid"]["n"] == 8
    assert len(doc["figures"]) == 3
    for name in doc["figures"]:
        with Image.open(out / name) as im:
            assert im.format == "PNG" and im.size[0] >= 800 and im.size[1] >= 350
            assert len(im.getcolors(256) or []) > 8      # a drawing, not a blank page


def test_command_bad_input(tmp_path, capsys):
    assert cli_main(["eval", "naturalness", "--out", str(tmp_path / "x"), "--data", str(tmp_path / "no.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("gazed: error:") and "no.npz" in err[0]
    assert cli_main(["eval", "naturalness", "--out", str(tmp_path / "x"), "--model", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "motion model" in err[0]

"""Command-line contracts: motion generate, bench motion, eval motion."""

import json
import subprocess
import sys

import pytest

from gazed.cli import main as cli
from gazed.paths import REPO_ROOT


def _run(argv, capsys):
    rc = cli(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_generate_json_contract(capsys):
    rc, out, _ = _run(["motion", "generate", "--yaw", "25", "--pitch", "-10", "--json"], capsys)
    assert rc == 0
    doc = json.loads(out)
    assert set(doc) == {"fps", "yaw", "pitch"}
    assert doc["fps"] == 30.0
    assert len(doc["yaw"]) == len(doc["pitch"]) == 61
    assert doc["yaw"][0] == 0.0 and doc["pitch"][0] == 0.0
    assert abs(doc["yaw"][-1] - 25) < 0.01 and abs(doc["pitch"][-1] + 10) < 0.01


def test_generate_targets_file(tmp_path, capsys):
    f = tmp_path / "t.json"
    f.write_text(json.dumps([[10, 5], [-30.5, 12], [0, 0]]))
    rc, out, _ = _run(["motion", "generate", "--targets", str(f), "--json"], capsys)
    assert rc == 0
    docs = json.loads(out)
    assert [d["target"] for d in docs] == [[10, 5], [-30.5, 12], [0, 0]]
    for d in docs:
        assert d["fps"] == 30.0 and d["yaw"][0] == 0.0 and len(d["pitch"]) == 61
        assert abs(d["yaw"][-1] - d["target"][0]) < 0.01 and abs(d["pitch"][-1] - d["target"][1]) < 0.01


@pytest.mark.parametrize("content, needle", [
    (None, "no such targets file"),
    ("[[1, 2], [3", "not valid JSON"),
    ('{"yaw": 1}', "JSON list"),
    ('[[1, "a"]]', "item 0"),
    ("[[1, 2, 3]]", "item 0"),
    ("[[true, 2]]", "item 0"),
    ("[]", "no targets"),
])
def test_bad_targets_file_is_one_line_exit_2(tmp_path, capsys, content, needle):
    f = tmp_path / "t.json"
    if content is not None:
        f.write_text(content)
    rc, out, err = _run(["motion", "generate", "--targets", str(f), "--json"], capsys)
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gazed: error:") and needle in lines[0]


@pytest.mark.parametrize("argv, needle", [
    (["--yaw", "abc", "--pitch", "0"], "--yaw must be a number"),
    (["--yaw", "1", "--pitch", "inf"], "--pitch must be a finite"),
    (["--yaw", "1"], "give --yaw DEG and --pitch DEG"),
])
def test_bad_target_is_one_line_exit_2(capsys, argv, needle):
    rc, out, err = _run(["motion", "generate", *argv, "--json"], capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0]


def test_bad_target_through_the_console_script_has_no_traceback():
    p = subprocess.run([sys.executable, "-m", "gazed", "motion", "generate", "--yaw", "left", "--pitch", "0"],
                       capture_output=True, text=True, cwd=REPO_ROOT)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == ["gazed: error: --yaw must be a number of degrees, got 'left'"]


def test_bench_motion_json(capsys):
    rc, out, _ = _run(["bench", "motion", "-n", "50", "--json"], capsys)
    assert rc == 0
    doc = json.loads(out)
    assert doc["trajectories"] == 50 and doc["median_us"] > 0


def test_eval_motion_writes_metrics_and_figures(tmp_path, capsys):
    out = tmp_path / "eval"
    rc, printed, _ = _run(["eval", "motion", "--out", str(out), "--prior-samples", "20", "--grid", "5"], capsys)
    assert rc == 0
    m = json.loads((out / "metrics.json").read_text())
    for k in ("raw_endpoint_rmse_deg", "raw_endpoint_max_deg", "endpoint_rmse_deg", "endpoint_max_deg"):
        assert isinstance(m[k], (int, float))
    assert m["endpoint_max_deg"] < 0.5
    assert m["raw_endpoint_max_deg"] >= m["raw_endpoint_rmse_deg"] > 0
    assert m["grid"]["n"] == 5 and m["prior_samples"] == 20
    hl = m["human_likeness"]["generated_to_human_targets"]
    assert {"peak_speed_dps", "duration_s", "end_asynchrony_s", "sparc", "main_sequence"} <= hl.keys()
    for f in m["figures"]:
        assert (out / f).stat().st_size > 10_000 and f.endswith(".png")
    assert len(m["figures"]) == 6


def test_eval_motion_missing_model_is_one_line(tmp_path, capsys):
    rc, _, err = _run(["eval", "motion", "--out", str(tmp_path / "e"), "--model", str(tmp_path / "none")], capsys)
    assert rc == 2 and "gazed train motion" in err and len(err.strip().splitlines()) == 1


def _two_models_and_a_small_dataset(tmp_path):
    """A copy of the committed model, 30 of the shipped trajectories, and an output folder."""
    import shutil

    from gazed.motion import data

    other = tmp_path / "other_model"
    shutil.copytree(REPO_ROOT / "models" / "motion", other)
    mine = data.save_dataset(tmp_path / "mine.npz", data.load_dataset()[:30])
    return other, mine, tmp_path / "eval"


def test_eval_motion_compares_models_on_one_dataset(tmp_path, capsys):
    """Several --model with one --data (or none): every model against the same human data."""
    other, mine, out = _two_models_and_a_small_dataset(tmp_path)
    rc, _, _ = _run(["eval", "motion", "--out", str(out), "--model", str(REPO_ROOT / "models" / "motion"),
                     "--model", str(other), "--data", str(mine), "--grid", "5", "--prior-samples", "5",
                     "--no-figures"], capsys)
    assert rc == 0
    m = json.loads((out / "metrics.json").read_text())
    assert len(m["models"]) == 2
    a, b = m["models"].values()
    assert a["raw_endpoint_rmse_deg"] == b["raw_endpoint_rmse_deg"] == m["raw_endpoint_rmse_deg"]
    assert m["human_trajectories"] == a["human_trajectories"] == b["human_trajectories"] == 30
    assert len(m["human_data"]) == 1 and a["data"] == b["data"]
    assert a["model_choice"]["how"] == b["model_choice"]["how"] == "given"
    assert m["comparison"]["same_human_data"] is True


def test_eval_motion_pairs_models_and_datasets_by_position(tmp_path, capsys):
    """As many --model as --data: each model against the dataset at its position."""
    from gazed.motion import data

    other, mine, out = _two_models_and_a_small_dataset(tmp_path)
    rc, _, err = _run(["eval", "motion", "--out", str(out), "--model", str(REPO_ROOT / "models" / "motion"),
                       "--model", str(other), "--data", str(mine), "--data", str(data.DEFAULT_DATASET),
                       "--grid", "5", "--prior-samples", "5", "--no-figures"], capsys)
    assert rc == 0
    m = json.loads((out / "metrics.json").read_text())
    a, b = m["models"].values()
    assert a["model"] == "models/motion" and b["model"] == str(other)
    assert a["data"][0]["sha256"] == data.sha256(mine) and a["human_trajectories"] == 30
    assert b["data"][0]["sha256"] == data.sha256(data.DEFAULT_DATASET) and b["human_trajectories"] == 174
    assert m["human_trajectories"] == 30 and m["raw_endpoint_rmse_deg"] == a["raw_endpoint_rmse_deg"]
    assert "mine.npz: model models/motion (given: --model #1)" in err
    assert "trajectories.npz: model " + str(other) + " (given: --model #2)" in err


def test_eval_motion_data_finds_or_trains_a_model_per_dataset(tmp_path, capsys):
    """`--data` without `--model`: the shipped data finds models/motion (its
    training.json names exactly that file), a new dataset has no model and one
    is trained now (fast [train] settings); both are compared on the same figures."""
    from gazed.motion import data
    from helpers import write_toml

    shipped = data.load_dataset()
    mirrored = data.save_dataset(tmp_path / "mirrored.npz", [t * [-1.0, 1.0] for t in shipped])
    cfg = write_toml(tmp_path / "fast.toml", {"train": {"vae_epochs": 5, "mlp_epochs": 5}})
    out = tmp_path / "eval"
    argv = ["--config", str(cfg), "eval", "motion", "--out", str(out), "--data", str(mirrored),
            "--data", str(data.DEFAULT_DATASET), "--grid", "5", "--prior-samples", "10"]
    rc, printed, err = _run(argv, capsys)
    assert rc == 0, err
    trained = out / "models" / "mirrored"
    assert f"mirrored.npz: training a model into {trained}" in err
    assert "trajectories.npz: model models/motion (found models/motion" in err
    info = json.loads((trained / "training.json").read_text())
    assert [d["sha256"] for d in info["data"]] == [data.sha256(mirrored)]
    assert info["hyper_parameters"]["vae_epochs"] == 5 and info["hyper_parameters"]["mlp_epochs"] == 5

    m = json.loads((out / "metrics.json").read_text())
    a, b = m["models"].values()
    assert a["model"] == str(trained) and a["model_choice"]["how"] == "trained"
    assert b["model"] == "models/motion" and b["model_choice"] == {"how": "found", "folder": "models/motion"}
    assert a["data"][0]["sha256"] == data.sha256(mirrored) and a["trained_on"] == info["data"]
    assert b["data"][0]["sha256"] == data.sha256(data.DEFAULT_DATASET)
    assert a["human_trajectories"] == b["human_trajectories"] == 174
    for k in ("raw_endpoint_rmse_deg", "raw_endpoint_max_deg", "endpoint_rmse_deg", "endpoint_max_deg"):
        assert m[k] == a[k]                                     # the top level is the first model's
    assert b["raw_endpoint_rmse_deg"] < 1.0 < a["raw_endpoint_rmse_deg"]   # 5 epochs against 500
    assert a["endpoint_max_deg"] < 0.5 and b["endpoint_max_deg"] < 0.5
    assert m["human_data"] == [a["data"][0]["path"]]

    # the comparison figures overlay both models and both datasets
    cmp = m["comparison"]
    assert cmp["same_human_data"] is False and cmp["models"] == [a["model"], b["model"]]
    for panel in ("main_sequence", "duration", "synchrony", "smoothness", "velocity_profile"):
        assert cmp["drawn"][panel] == ["human: mirrored.npz", "human: trajectories.npz", a["model"], b["model"]]
    assert cmp["drawn"]["raw_grid_error"] == [a["model"], b["model"]]
    assert len(cmp["drawn"]["prior_samples"]) == 4
    for f in ("compare_models.png", "compare_prior_samples.png"):
        assert (out / f).stat().st_size > 50_000
    assert m["figures"][:2] == ["compare_models.png", "compare_prior_samples.png"]
    assert len(m["figures"]) == 2 + 6 + 6
    assert {f.split("/")[0] for f in m["figures"][2:]} == {"mirrored", "trajectories"}
    for f in m["figures"]:
        assert (out / f).stat().st_size > 10_000
    assert json.loads(printed)["figures"] == m["figures"]

    # again: the model trained into DIR/models is found now, not trained twice
    rc, _, err = _run(argv + ["--no-figures"], capsys)
    assert rc == 0
    assert f"mirrored.npz: model {trained} (found {trained}" in err and "training a model" not in err


def test_eval_motion_data_finds_a_model_under_the_models_dir(tmp_path, capsys, monkeypatch):
    """A model folder whose training.json names exactly the dataset (by sha256) is used;
    one trained on that dataset and another is not."""
    import shutil

    from gazed.motion import data

    mine = data.save_dataset(tmp_path / "mine.npz", data.load_dataset()[:50])
    models = tmp_path / "models"
    for name, files in (("both", [mine, data.DEFAULT_DATASET]), ("only_mine", [mine])):
        shutil.copytree(REPO_ROOT / "models" / "motion", models / name)
        info = json.loads((models / name / "training.json").read_text())
        info["data"] = [{"path": str(f), "sha256": data.sha256(f)} for f in files]
        (models / name / "training.json").write_text(json.dumps(info))
    monkeypatch.setenv("GAZED_MODELS", str(models))
    out = tmp_path / "eval"
    rc, _, err = _run(["eval", "motion", "--out", str(out), "--data", str(mine), "--grid", "5",
                       "--prior-samples", "5", "--no-figures"], capsys)
    assert rc == 0, err
    assert f"mine.npz: model {models / 'only_mine'} (found {models / 'only_mine'}" in err
    m = json.loads((out / "metrics.json").read_text())
    (only,) = m["models"].values()
    assert only["model_choice"]["how"] == "found" and only["human_trajectories"] == 50
    assert not (out / "models").exists()


def test_eval_motion_model_and_data_counts_must_pair(tmp_path, capsys):
    from gazed.motion import data

    mine = data.save_dataset(tmp_path / "mine.npz", data.load_dataset()[:30])
    rc, _, err = _run(["eval", "motion", "--out", str(tmp_path / "e"), "--model", str(REPO_ROOT / "models" / "motion"),
                       "--data", str(mine), "--data", str(data.DEFAULT_DATASET)], capsys)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "1 --model for 2 --data" in lines[0]


def test_config_values_the_model_overrides_are_warned_once(tmp_path, caplog):
    from gazed.config import load_config
    from gazed.motion.generator import MotionGenerator
    from helpers import write_toml

    model = REPO_ROOT / "models" / "motion"
    cases = [
        ({"motion": {"fps": 25.0, "alpha_yaw": 0.03}}, ["fps = 25", "alpha_yaw = 0.03"]),
        ({"motion": {"fps": 30.0, "alpha_yaw": 1 / 35, "alpha_pitch": 0.04}}, []),   # set, and equal
        ({"train": {"seed": 1}}, []),                                                # defaults
    ]
    for i, (sections, needles) in enumerate(cases):
        cfg = load_config(write_toml(tmp_path / f"c{i}.toml", sections))
        caplog.clear()
        with caplog.at_level("WARNING", logger="gazed"):
            gen = MotionGenerator.load(model, cfg.motion)
        warned = [r for r in caplog.records if r.name == "gazed"]
        assert gen.fps == 30.0 and gen.alpha[0] == pytest.approx(1 / 35)     # the model's own
        if not needles:
            assert warned == []
            continue
        assert len(warned) == 1
        msg = warned[0].getMessage()
        assert all(n in msg for n in needles) and "alpha_pitch" not in msg
        assert "trained with" in msg and "used" in msg


def test_negative_numbers_in_any_notation_and_joint_limits(capsys):
    # argparse alone calls "-1e3" an unknown option; gazed takes it as a value
    rc, out, err = _run(["motion", "generate", "--yaw", "-1e3", "--pitch", "-1.5e1", "--json"], capsys)
    assert rc == 0
    doc = json.loads(out)
    # from the centre, a -1000 deg yaw is clamped to the Nao's -119.5 deg, and said so
    assert doc["yaw"][-1] == pytest.approx(-119.5, abs=0.01)
    assert doc["pitch"][-1] == pytest.approx(-15.0, abs=0.01)
    assert "clamped" in err
    rc, out, _ = _run(["motion", "generate", "--yaw", "-1e3", "--pitch", "0", "--no-limits", "--json"], capsys)
    assert rc == 0 and json.loads(out)["yaw"][-1] == pytest.approx(-1000.0, abs=0.01)
    rc, out, _ = _run(["motion", "generate", "--yaw", "100", "--pitch", "0", "--start", "50", "0", "--json"], capsys)
    assert rc == 0 and json.loads(out)["yaw"][-1] == pytest.approx(119.5 - 50, abs=0.01)


@pytest.mark.parametrize("argv", [
    ["eval", "motion", "--out", "{file}"],
    ["eval", "motion", "--out", "/proc/gazed-no-such/x"],
    ["dataset", "show", "trajectories.npz", "--out", "{file}"],
    ["motion", "generate", "--model", "{cut}", "--yaw", "1", "--pitch", "1"],
    ["eval", "motion", "--model", "{cut}", "--out", "{dir}"],
    ["eval", "motion", "--data", "{cut}", "--out", "{dir}"],
])
def test_bad_output_folders_and_truncated_files_are_one_line_exit_2(tmp_path, capsys, argv):
    """Checked before the work starts, so nothing long runs to end in a traceback."""
    (tmp_path / "file").write_text("x")
    (tmp_path / "cut.npz").write_bytes((REPO_ROOT / "models" / "motion" / "motion.npz").read_bytes()[:3000])
    argv = [a.format(file=tmp_path / "file", cut=tmp_path / "cut.npz", dir=tmp_path / "o") for a in argv]
    rc, _, err = _run(argv, capsys)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("gazed: error: "), err

"""The shipped human data, its sign convention, the dataset layout; the config file."""

import numpy as np
import pytest

from gazed.config import Config, load_config
from gazed.motion import data
from gazed.paths import REPO_ROOT


def test_config_toml_matches_defaults():
    assert load_config(REPO_ROOT / "config.toml") == Config()


def test_shipped_data_loads_in_robot_convention():
    raw = np.load(data.DEFAULT_DATASET, allow_pickle=False)
    trajs = data.load_dataset()
    assert len(trajs) == 174 == len(raw["offsets"]) - 1
    assert all(t.ndim == 2 and t.shape[1] == 2 for t in trajs)
    o = raw["offsets"]
    # both signs flip: recording yaw - = left, pitch + = up -> robot yaw + = left, pitch + = down
    assert np.array_equal(trajs[5], -raw["deltas_deg"][o[5]:o[5 + 1]])
    ends = data.end_points(trajs)
    # the table grid (looking down) gives the large pitches: positive (down) in robot signs
    assert ends[:, 1].max() == pytest.approx(39.33, abs=0.01)
    assert ends[:, 1].min() == pytest.approx(-30.99, abs=0.01)
    assert ends[:, 0].min() == pytest.approx(-67.04, abs=0.01)


def test_short_recordings_are_dropped():
    trajs = data.load_dataset()
    moves = data.movements(trajs, Config().train.min_frames)
    assert len(moves) == 167
    assert min(len(t) for t in moves) >= 5


def test_pad_keeps_end_points_and_refuses_longer():
    trajs = data.load_dataset()[:10]
    x = data.pad(trajs, 60)
    assert x.shape == (10, 60, 2)
    assert np.allclose(x.sum(axis=1), data.end_points(trajs))
    with pytest.raises(ValueError):
        data.pad([np.zeros((61, 2))], 60)


def test_save_and_load_round_trip(tmp_path):
    trajs = [np.arange(10.0).reshape(5, 2), np.ones((7, 2))]
    p = data.save_dataset(tmp_path / "mine.npz", trajs, fps=30.0, convention="robot",
                          stream_deg=np.zeros((100, 2)))
    back, fps = data.load_dataset_with_fps(p)
    assert fps == 30.0
    assert len(back) == 2 and all(np.array_equal(a, b) for a, b in zip(trajs, back))
    p2 = data.save_dataset(tmp_path / "rec.npz", trajs, convention="recording")
    assert np.array_equal(data.load_dataset(p2)[0], -trajs[0])


def test_bad_files_are_user_errors(tmp_path):
    with pytest.raises(data.DatasetError, match="no such dataset"):
        data.load_dataset(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(data.DatasetError, match="not an .npz dataset"):
        data.load_dataset(tmp_path / "junk.npz")
    whole = data.DEFAULT_DATASET.read_bytes()
    (tmp_path / "cut.npz").write_bytes(whole[:3000])            # a truncated copy
    with pytest.raises(data.DatasetError, match="not a readable"):
        data.load_dataset(tmp_path / "cut.npz")
    np.savez(tmp_path / "fps2.npz", deltas_deg=np.zeros((3, 2)), offsets=np.array([0, 3]), fps=np.array([30.0, 25.0]))
    with pytest.raises(data.DatasetError, match="fps must be one number"):
        data.load_dataset(tmp_path / "fps2.npz")
    np.savez(tmp_path / "fpss.npz", deltas_deg=np.zeros((3, 2)), offsets=np.array([0, 3]), fps=np.str_("abc"))
    with pytest.raises(data.DatasetError, match="fps must be one number"):
        data.load_dataset(tmp_path / "fpss.npz")
    np.savez(tmp_path / "nokeys.npz", x=np.zeros(3))
    with pytest.raises(data.DatasetError, match="missing key"):
        data.load_dataset(tmp_path / "nokeys.npz")
    np.savez(tmp_path / "badoff.npz", deltas_deg=np.zeros((5, 2)), offsets=np.array([0, 3]), fps=30.0)
    with pytest.raises(data.DatasetError, match="offsets"):
        data.load_dataset(tmp_path / "badoff.npz")
    # pickled object arrays are refused, not unpickled
    np.savez(tmp_path / "obj.npz", deltas_deg=np.array([None, 1], dtype=object),
             offsets=np.array([0, 2]), fps=30.0)
    with pytest.raises(data.DatasetError):
        data.load_dataset(tmp_path / "obj.npz")


def test_a_bare_name_finds_the_shipped_data_but_a_mistyped_path_does_not(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert data.resolve_dataset("trajectories.npz") == data.DEFAULT_DATASET
    with pytest.raises(data.DatasetError, match="no such dataset"):
        data.resolve_dataset("typo_dir/trajectories.npz")

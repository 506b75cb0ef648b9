"""GoPro import (`gazed dataset import`) on a real GoPro MAX recording, on
copies of it made bad on purpose, and on synthetic head streams whose
movements are known by construction.

The sample (tests/data/gopro_max_heromode.mp4) is someone walking with the
camera: the head never rests for the 20 frames the paper's end rule needs, so
the cut finds no trajectory in it (an honest result, asserted below). The
cut, the layout and the round trip into training are tested on synthetic
streams; the stream, its axes, its timing and the HiLight tags on the real file.
"""

from __future__ import annotations

import json
import re
import struct
from pathlib import Path

import av
import numpy as np
import pytest

from gazed import paper
from gazed.cli import main as cli
from gazed.dataset import orientation as ori
from gazed.dataset.gpmf import read_telemetry
from gazed.dataset.importer import HeadStream, NoMovementError, build, head_stream, import_recording, save
from gazed.errors import MediaError
from gazed.motion.data import load_dataset, load_dataset_with_fps

DATA = Path(__file__).parent / "data"
GOPRO = DATA / "gopro_max_heromode.mp4"


@pytest.fixture(scope="module")
def tel():
    return read_telemetry(GOPRO)


@pytest.fixture(scope="module")
def imported():
    return import_recording(GOPRO)


# --- helpers that make bad or tagged copies of the real file, in place (same size) ---

def _with_hilights(dst: Path, times_ms: list[int], src: Path = GOPRO) -> Path:
    raw = bytearray(src.read_bytes())
    i = raw.index(b"HMMT")                        # udta/HMMT: size, type, count, 100 slots
    size = struct.unpack(">I", raw[i - 4:i])[0]
    assert len(times_ms) <= (size - 12) // 4
    raw[i + 4:i + 8] = struct.pack(">I", len(times_ms))
    for k, ms in enumerate(times_ms):
        raw[i + 8 + 4 * k:i + 12 + 4 * k] = struct.pack(">I", ms)
    dst.write_bytes(bytes(raw))
    return dst


def _without_motion(dst: Path) -> Path:
    """Every CORI sample set to the identity quaternion: a camera that never turned."""
    raw = bytearray(GOPRO.read_bytes())
    n_klv = 0
    for m in re.finditer(rb"CORIs\x08", raw):      # key, type 's' (int16), struct size 8
        j = m.start()
        repeat = struct.unpack(">H", raw[j + 6:j + 8])[0]
        raw[j + 8:j + 8 + 8 * repeat] = struct.pack(">4h", 32767, 0, 0, 0) * repeat
        n_klv += 1
    assert n_klv == 11                             # one per 1-s payload
    dst.write_bytes(bytes(raw))
    return dst


def _patch_stream(raw: bytearray, key: bytes, struct_size: int, samples) -> int:
    """Overwrite the int16 samples of every `key` KLV in the telemetry, in order."""
    it = iter(samples)
    n = 0
    for m in re.finditer(re.escape(key) + b"s" + bytes([struct_size]), raw):
        j = m.start()
        repeat = struct.unpack(">H", raw[j + 6:j + 8])[0]
        for k in range(repeat):
            v = next(it)
            o = j + 8 + k * struct_size
            raw[o:o + struct_size] = struct.pack(f">{struct_size // 2}h", *v)
            n += 1
    return n


def _matrix_to_quat(r: np.ndarray) -> np.ndarray:
    w = np.sqrt(max(1.0 + np.trace(r), 1e-12)) / 2
    return np.array([w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w)])


def _rot(axis: int, deg: float) -> np.ndarray:
    c, s_ = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.eye(3)
    r[i, i] = r[j, j] = c
    r[i, j], r[j, i] = -s_, s_
    return r


def _with_head_motion(dst: Path, yaw_pitch: np.ndarray, hilights_ms: list[int] = ()) -> Path:
    """The real file with its CORI replaced by a head following `yaw_pitch` (robot
    convention, one row per CORI sample) and GRAV by straight down: a recording
    whose movements are known."""
    quats = []
    for yaw, pitch in yaw_pitch:
        cam_to_ref = _rot(1, -yaw) @ _rot(0, -pitch)          # turn left, then look down
        q = _matrix_to_quat(cam_to_ref.T)                      # CORI stores the transpose
        quats.append(np.round(q * 32767).astype(int))
    raw = bytearray(GOPRO.read_bytes())
    assert _patch_stream(raw, b"CORI", 8, quats) == len(yaw_pitch)
    assert _patch_stream(raw, b"GRAV", 6, [(0, 32767, 0)] * len(yaw_pitch)) == len(yaw_pitch)
    dst.write_bytes(bytes(raw))
    if hilights_ms:
        _with_hilights(dst, list(hilights_ms), src=dst)
    return dst


def _cli_error(capsys, argv: list[str]) -> str:
    rc = cli(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("gazed: error: "), err
    return err[0]


# --- the real file ---

def test_telemetry_streams_of_the_sample(tel):
    assert tel.camera == "GoPro Max"
    assert {"CORI", "GRAV", "GYRO", "ACCL"} <= set(tel.streams)
    assert tel.imu_axes == "ZXY"
    cori = tel.streams["CORI"]
    assert cori.values.shape[1] == 4
    assert np.allclose(np.linalg.norm(cori.values, axis=1), 1.0, atol=1e-3)   # unit quaternions
    assert cori.rate_hz == pytest.approx(30000 / 1001, rel=1e-3)             # one per video frame
    assert 150 < tel.streams["GYRO"].rate_hz < 250


def test_stream_length_matches_the_video_duration(imported):
    with av.open(str(GOPRO)) as c:                 # the duration as PyAV (FFmpeg) reads it
        v = c.streams.video[0]
        video_s = float(v.duration * v.time_base)
    n = len(imported.stream.yaw_pitch_deg)
    assert imported.stream.method == "CORI"
    assert n == int(np.floor(video_s * paper.MOTION_FPS)) + 1    # frames at k/30 s, 0 <= k/30 <= duration
    assert np.allclose(np.diff(imported.stream.t), 1 / 30)
    assert imported.stream.t[0] == 0.0


def test_orientation_stream_is_plausible(imported):
    s = imported.stream.yaw_pitch_deg
    assert np.allclose(s[0, 0], 0.0, atol=1e-9)    # yaw is relative to the first frame's heading
    # GRAV says the camera looks ~7.6 deg below the horizon at the start (robot: + = down)
    assert 6.0 < s[0, 1] < 10.0
    # the clip ends with a fast turn to the right (the scene flows left in the video): yaw < 0
    assert s[-1, 0] < -10.0
    assert s[:, 0].max() - s[:, 0].min() > 20.0


def test_the_video_agrees_with_the_signs(imported):
    """The camera frame and the robot signs checked against the picture: in the
    clip's last 0.7 s the camera turns right and tips down; the scene must flow
    left and up, by a plausible number of pixels per degree (424 px across a
    ~110-degree field of view: ~4 px/deg)."""
    cv2 = pytest.importorskip("cv2")
    a, b = 9.8, 10.5
    flow, prev = np.zeros(2), None
    with av.open(str(GOPRO)) as c:
        for fr in c.decode(video=0):
            if fr.time < a - 0.04:
                continue
            img = cv2.resize(fr.to_ndarray(format="gray"), (424, 240))
            if prev is not None and a < fr.time <= b:
                f = cv2.calcOpticalFlowFarneback(prev, img, None, 0.5, 3, 21, 3, 5, 1.1, 0)
                flow += np.median(f.reshape(-1, 2), axis=0)        # px: + = right, + = down
            prev = img
    s, t = imported.stream.yaw_pitch_deg, imported.stream.t
    ia, ib = np.searchsorted(t, [a, b])
    dyaw, dpitch = s[min(ib, len(s) - 1)] - s[ia]
    assert dyaw < -10 and dpitch > 3               # turned right (yaw + = left), tipped down (+ = down)
    assert 2.0 < flow[0] / dyaw < 8.0               # turning right: the scene flows left
    assert 2.0 < -flow[1] / dpitch < 8.0            # looking down: the scene flows up


def test_cori_and_integrated_gyro_agree(tel):
    """Tolerance: 1.5 deg max, 0.5 deg RMS over the 10.5 s clip, on both angles.
    The gyroscope is integrated without bias estimation and CORI is the camera's
    filtered fusion estimate, stamped ~10 ms apart from the raw gyro: at the
    clip's peak rate (~100 deg/s) that alone is ~1 deg for a moment. Measured:
    0.97 deg max / 0.29 RMS (yaw), 0.38 / 0.11 (pitch). A wrong axis or sign
    mapping misses by many degrees (checked below), so the test has teeth."""
    c = head_stream(tel, "cori")
    g = head_stream(tel, "gyro")
    assert c.method == "CORI" and g.method == "GYRO"
    assert len(c.yaw_pitch_deg) == len(g.yaw_pitch_deg)
    d = c.yaw_pitch_deg - g.yaw_pitch_deg
    assert np.abs(d).max() < 1.5
    assert np.sqrt((d ** 2).mean(axis=0)).max() < 0.5
    # the same integration with one axis negated (a plausible mistake) disagrees
    wrong = ori.integrate_gyro(tel.streams["GYRO"].t, ori.imu_to_cori(tel.streams["GYRO"].values, "zXY"))
    down = ori.gravity_in_reference(wrong, tel.streams["GYRO"].t, tel.streams["GRAV"].t,
                                    tel.streams["GRAV"].values)
    _, w = ori.resample_30hz(tel.streams["GYRO"].t, ori.head_angles(wrong, down), tel.video_duration_s)
    assert np.abs(c.yaw_pitch_deg - w).max() > 5.0


def test_gyro_is_the_fallback_without_cori(tel):
    import dataclasses

    older = dataclasses.replace(tel, streams={k: v for k, v in tel.streams.items() if k != "CORI"})
    hs = head_stream(older)
    assert hs.method == "GYRO" and "integrated" in hs.detail
    with pytest.raises(MediaError, match="no CORI"):
        head_stream(older, "cori")


def test_hilight_tags(tmp_path, tel):
    # the sample's HiLight list (udta/HMMT) is present but holds no button press
    assert tel.hilights_s == [] and tel.hilight_source.startswith("HMMT (empty")
    tagged = read_telemetry(_with_hilights(tmp_path / "tagged.mp4", [2500, 7040]))
    assert tagged.hilights_s == [2.5, 7.04] and tagged.hilight_source == "HMMT"
    res = import_recording(tmp_path / "tagged.mp4")
    out = save(res, tmp_path / "tagged.npz")
    with np.load(out, allow_pickle=False) as z:
        assert z["markers_s"].tolist() == [2.5, 7.04]


def test_the_paper_cut_finds_no_trajectory_in_the_walking_sample(imported):
    assert imported.trajectories == []
    # why: the head never rests 20 frames below 0.0175 deg/frame
    assert imported.quietest_window_deg > paper.END_THRESHOLD_DEG


def test_npz_layout_is_loadable_by_the_motion_code(tmp_path, imported):
    out = save(imported, tmp_path / "max.npz")
    with np.load(out, allow_pickle=False) as z:
        assert z["deltas_deg"].dtype == np.float64 and z["deltas_deg"].shape == (0, 2)
        assert z["offsets"].dtype == np.int64 and z["offsets"].tolist() == [0]
        assert z["fps"].shape == () and float(z["fps"]) == 30.0
        assert z["stream_deg"].shape == imported.stream.yaw_pitch_deg.shape
        assert np.array_equal(z["stream_deg"], imported.stream.yaw_pitch_deg)
        assert z["markers_s"].shape == (0,)
        assert str(z["orientation"]).startswith("CORI")
        assert str(z["source"]) == GOPRO.name and str(z["convention"]) == "robot"
    trajs, fps = load_dataset_with_fps(out)
    assert trajs == [] and fps == 30.0


def test_import_command_prints_a_summary(tmp_path, capsys):
    assert cli(["dataset", "import", str(GOPRO), "--out", str(tmp_path / "m.npz")]) == 0
    out = capsys.readouterr().out
    assert "orientation  CORI" in out and "316 frames" in out and "trajectories 0" in out
    assert (tmp_path / "m.npz").exists()


def test_import_that_cuts_nothing_warns_in_one_line(tmp_path, capsys):
    """The walking sample moves but never settles: the file is still written (the
    stream is useful) and the exit status is 0, with one warning saying why and what to do."""
    out_npz = tmp_path / "walk.npz"
    assert cli(["dataset", "import", str(GOPRO), "--out", str(out_npz)]) == 0
    cap = capsys.readouterr()
    assert out_npz.exists()
    warn = [ln for ln in cap.err.splitlines() if ln.startswith("gazed: warning:")]
    assert len(warn) == 1 and "gazed: warning" not in cap.out
    w = warn[0]
    assert "no trajectory could be cut from gopro_max_heromode.mp4" in w
    assert "never settles" in w and "20 frames" in w and "0.0175 deg/frame" in w
    assert "holding still for about 0.7 s" in w
    # the span of 316 frames at 30 Hz is 315 / 30 s, not 316 / 30
    assert "316 frames at 30 Hz (10.50 s" in cap.out and "10.53" not in cap.out


def test_import_with_cuts_does_not_warn(tmp_path, capsys):
    n = len(read_telemetry(GOPRO).streams["CORI"].t)
    head, _ = _scripted_head(n)
    rec = _with_head_motion(tmp_path / "scripted.mp4", head)
    assert cli(["dataset", "import", str(rec), "--out", str(tmp_path / "s.npz")]) == 0
    assert "warning" not in capsys.readouterr().err


# --- bad input: one line, exit 2 ---

def test_video_without_gpmf(capsys, tmp_path):
    line = _cli_error(capsys, ["dataset", "import", str(DATA / "face1.mp4"), "--out", str(tmp_path / "x.npz")])
    assert "no GoPro telemetry (GPMF) track" in line


def test_truncated_recording(capsys, tmp_path):
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(GOPRO.read_bytes()[:2_000_000])
    line = _cli_error(capsys, ["dataset", "import", str(cut), "--out", str(tmp_path / "x.npz")])
    assert "truncated" in line
    with pytest.raises(MediaError, match="truncated"):          # cut inside the index, too
        (tmp_path / "cut2.mp4").write_bytes(GOPRO.read_bytes()[:-5000])
        read_telemetry(tmp_path / "cut2.mp4")


def test_not_a_video(capsys, tmp_path):
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"this is not a video\n" * 10)
    assert "not an MP4/MOV file" in _cli_error(capsys, ["dataset", "import", str(junk), "--out", str(tmp_path / "x.npz")])


def test_recording_without_movement(capsys, tmp_path):
    still = _without_motion(tmp_path / "still.mp4")
    with pytest.raises(NoMovementError):
        import_recording(still)
    line = _cli_error(capsys, ["dataset", "import", str(still), "--out", str(tmp_path / "x.npz")])
    assert "no head movement" in line
    assert not (tmp_path / "x.npz").exists()


# --- the axes and the robot convention, on orientations known by construction ---

def _q_axis(axis, deg):
    """Unit quaternion (w, x, y, z) of a rotation by `deg` about `axis` (CORI frame)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    h = np.radians(deg) / 2
    return np.concatenate([[np.cos(h)], np.sin(h) * a])


def test_cori_convention_turn_left_and_look_down():
    level = np.array([0.0, 1.0, 0.0])          # y = down
    # camera -> reference for a head turned 30 deg to the left is a rotation of -30
    # deg about y (down); CORI stores its transpose, the +30 quaternion
    q = np.stack([_q_axis([0, 1, 0], 0), _q_axis([0, 1, 0], 30)])
    yp = ori.head_angles(ori.cori_to_reference(q), level)
    assert np.allclose(yp[1], [30.0, 0.0], atol=1e-9)           # HeadYaw + = left
    # looking 20 deg down: forward (+z) turns toward +y, a rotation of -20 deg about x
    # (right), camera -> reference; CORI stores +20
    q = np.stack([_q_axis([1, 0, 0], 0), _q_axis([1, 0, 0], 20)])
    yp = ori.head_angles(ori.cori_to_reference(q), level)
    assert np.allclose(yp[1], [0.0, 20.0], atol=1e-9)           # HeadPitch + = down


def test_gyro_axes_turn_left():
    # ORIO "ZXY": channel 0 is the IMU's Z (up); turning left is +Z, i.e. -y (down) in CORI
    t = np.arange(0, 1.0001, 0.005)
    gyro = np.zeros((len(t), 3))
    gyro[:, 0] = np.radians(30.0)               # 30 deg/s for 1 s
    rot = ori.integrate_gyro(t, ori.imu_to_cori(gyro, "ZXY"))
    yp = ori.head_angles(rot, np.array([0.0, 1.0, 0.0]))
    assert yp[-1] == pytest.approx([30.0, 0.0], abs=1e-6)


def test_levelling_uses_gravity():
    # camera pitched 10 deg down on the head at the start: gravity has a +z component
    down = np.array([0.0, np.cos(np.radians(10)), np.sin(np.radians(10))])
    yp = ori.head_angles(np.eye(3)[None], down)
    assert yp[0] == pytest.approx([0.0, 10.0], abs=1e-9)


# --- the cut and the layout on a synthetic stream, and the round trip into training ---

def _min_jerk(n: int) -> np.ndarray:
    s = np.linspace(0, 1, n)
    return 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5


def synthetic_stream(targets, rest=40, move=30, start=(5.0, 2.0)):
    """Rest, move to start + target, rest, ...: (stream, list of (from, to) poses)."""
    pose = np.asarray(start, float)
    parts, poses = [np.tile(pose, (rest, 1))], []
    for tgt in targets:
        new = pose + np.asarray(tgt, float)
        parts.append(pose + np.outer(_min_jerk(move), new - pose))
        parts.append(np.tile(new, (rest, 1)))
        poses.append((pose, new))
        pose = new
    return np.concatenate(parts), poses


def _head(stream):
    return HeadStream(t=np.arange(len(stream)) / 30, yaw_pitch_deg=stream, method="CORI", detail="synthetic")


TARGETS = [(30.0, -10.0), (-45.0, 5.0), (10.0, 20.0), (-20.0, -15.0), (25.0, 10.0), (-5.0, -12.0)]


def test_cut_and_layout_on_a_synthetic_stream(tmp_path):
    stream, poses = synthetic_stream(TARGETS)
    res = build(Path("synthetic.mp4"), _head(stream), np.zeros(0))
    assert len(res.trajectories) == len(TARGETS)
    for traj, (s, e), (a, b) in zip(res.trajectories, res.spans, poses):
        assert 1 <= len(traj) == e - s <= 60
        # relative to the start pose: the end point is the change of pose over the cut ...
        assert np.allclose(traj.sum(axis=0), stream[e] - stream[s], atol=1e-9)
        # ... which misses the movement only by the sub-threshold creep the rule leaves out
        assert np.allclose(traj.sum(axis=0), b - a, atol=0.1)
    out = save(res, tmp_path / "synth.npz")
    back = load_dataset(out)                                        # robot convention both ways
    assert len(back) == len(TARGETS)
    for x, y in zip(back, res.trajectories):
        assert np.array_equal(x, y)
    with np.load(out, allow_pickle=False) as z:
        assert z["offsets"].tolist() == np.cumsum([0] + [len(t) for t in res.trajectories]).tolist()
        assert z["spans"].shape == (len(TARGETS), 2)


def test_movements_too_long_are_stored_as_dropped_spans(tmp_path):
    short, _ = synthetic_stream(TARGETS[:2])
    long_, _ = synthetic_stream([(40.0, 10.0)], move=80, start=short[-1])
    stream = np.concatenate([short, long_[1:]])
    res = build(Path("long.mp4"), _head(stream), np.zeros(0))
    assert len(res.trajectories) == 2 and len(res.too_long) == 1
    a, b = res.too_long[0]
    assert b - a > 60
    out = save(res, tmp_path / "long.npz")
    with np.load(out, allow_pickle=False) as z:
        assert z["dropped_spans"].dtype == np.int64 and z["dropped_spans"].tolist() == [[a, b]]
    assert len(load_dataset(out)) == 2
    # nothing but a too-long movement: the reason says so
    only, _ = synthetic_stream([(40.0, 10.0)], move=80)
    res = build(Path("only.mp4"), _head(only), np.zeros(0))
    assert res.trajectories == [] and "longer than 60 frames" in res.why_no_trajectory()
    with np.load(save(res, tmp_path / "only.npz"), allow_pickle=False) as z:
        assert z["dropped_spans"].shape == (1, 2)
    # no movement too long: an empty (0, 2) array, not a missing key
    with np.load(save(build(Path("s.mp4"), _head(short), np.zeros(0)), tmp_path / "s.npz"),
                 allow_pickle=False) as z:
        assert z["dropped_spans"].shape == (0, 2) and z["dropped_spans"].dtype == np.int64


def test_markers_split_the_stream_into_trials():
    stream, _ = synthetic_stream(TARGETS)
    # movement i spans frames 40 + 70 i .. 70 + 70 i; tags after the 1st and inside the 2nd
    after1, mid2 = 75, 125
    res = build(Path("s.mp4"), _head(stream), np.array([after1, mid2]) / 30)
    # before the first tag is not a trial; the 2nd movement's first half never ends inside
    # its trial; its second half starts the next trial; movements 3..6 are whole
    assert len(res.trajectories) == len(TARGETS) - 1
    assert res.spans[0, 0] == mid2
    for a, b in res.spans:
        assert not (a < after1 < b) and not (a < mid2 < b)


def test_round_trip_import_then_train(tmp_path, capsys):
    stream, _ = synthetic_stream(TARGETS * 2)
    out = save(build(Path("synthetic.mp4"), _head(stream), np.zeros(0)), tmp_path / "synth.npz")
    cfg = tmp_path / "fast.toml"
    cfg.write_text("[train]\nvae_epochs = 2\nmlp_epochs = 2\n")
    model = tmp_path / "model"
    rc = cli(["--config", str(cfg), "train", "motion", "--data", str(out), "--out", str(model)])
    assert rc == 0, capsys.readouterr().err
    info = json.loads((model / "training.json").read_text())
    (src,) = info["data"]
    assert src["trajectories"] == 2 * len(TARGETS) and src["movements"] == 2 * len(TARGETS)
    assert info["hyper_parameters"]["vae_epochs"] == 2


# --- end to end: a real GoPro file whose CORI was rewritten to known head movements ---

MOVES = [(30.0, 10.0), (-40.0, -5.0), (15.0, -20.0), (-25.0, 12.0)]   # robot convention


def _scripted_head(n: int = 316, rest: int = 35, move: int = 25) -> tuple[np.ndarray, list]:
    pose = np.zeros(2)
    rows = [np.tile(pose, (rest, 1))]
    for m in MOVES:
        new = pose + np.asarray(m)
        rows += [pose + np.outer(_min_jerk(move), new - pose), np.tile(new, (rest, 1))]
        pose = new
    yp = np.concatenate(rows)
    assert len(yp) <= n
    return np.concatenate([yp, np.tile(pose, (n - len(yp), 1))]), MOVES


def test_import_finds_known_movements_in_a_gopro_file(tmp_path, capsys):
    n = len(read_telemetry(GOPRO).streams["CORI"].t)
    head, moves = _scripted_head(n)
    rec = _with_head_motion(tmp_path / "scripted.mp4", head)
    res = import_recording(rec)
    assert res.stream.method == "CORI"
    # the stream is the scripted head (resampled 29.97 -> 30 Hz), in the robot's signs
    assert np.allclose(res.stream.yaw_pitch_deg[0], 0.0, atol=0.01)
    assert np.allclose(res.stream.yaw_pitch_deg[-1], head[-1], atol=0.02)
    assert len(res.trajectories) == len(moves)
    for traj, m in zip(res.trajectories, moves):
        assert len(traj) <= 60
        assert np.allclose(traj.sum(axis=0), m, atol=0.1)     # minus the sub-threshold creep
    # and it trains
    out = tmp_path / "scripted.npz"
    assert cli(["dataset", "import", str(rec), "--out", str(out)]) == 0
    cfg = tmp_path / "fast.toml"
    cfg.write_text("[train]\nvae_epochs = 2\nmlp_epochs = 2\n")
    assert cli(["--config", str(cfg), "train", "motion", "--data", str(out),
                "--out", str(tmp_path / "model")]) == 0, capsys.readouterr().err
    info = json.loads((tmp_path / "model" / "training.json").read_text())
    assert info["data"][0]["trajectories"] == len(moves)
    # and the evaluation takes it as the human reference
    ev = tmp_path / "eval"
    assert cli(["eval", "motion", "--model", str(tmp_path / "model"), "--data", str(out), "--no-figures",
                "--grid", "5", "--prior-samples", "10", "--out", str(ev)]) == 0, capsys.readouterr().err
    assert json.loads((ev / "metrics.json").read_text())["human_trajectories"] == len(moves)


def test_hilights_split_an_imported_recording(tmp_path):
    n = len(read_telemetry(GOPRO).streams["CORI"].t)
    head, moves = _scripted_head(n)
    # tags after the 1st movement and inside the 3rd (movement i: frames 35 + 60 i .. 60 + 60 i)
    rec = _with_head_motion(tmp_path / "tagged.mp4", head, hilights_ms=[int(80 / 29.97 * 1000), int(160 / 29.97 * 1000)])
    res = import_recording(rec)
    assert res.markers_s.tolist() == pytest.approx([80 / 29.97, 160 / 29.97], abs=1e-3)
    # the 1st is before the first trial, the 3rd is split: its end half and the 2nd and 4th remain
    assert len(res.trajectories) == 3
    assert np.allclose(res.trajectories[0].sum(axis=0), moves[1], atol=0.1)
    assert np.allclose(res.trajectories[2].sum(axis=0), moves[3], atol=0.1)

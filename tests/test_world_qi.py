"""A world room over real qi: `gazed fake-robot --world` serves ALVideoDevice and ALAudioDevice
(NAOqi's signatures and units), and the daemon takes its camera and microphones from it
(`[camera]`/`[audio] backend = "naoqi"`), as it would from a Nao without a webcam.

(a) a raw qi client: the image array's layout, pictures that follow the head pose set through
ALMotion, audio buffers without gaps, qi errors for bad handles and unknown clients;
(b) the daemon, once `--dry-run --world` and once over qi against the fake robot: in both
records the faces are where the room's geometry (`World.in_view` at the recorded joints)
puts them. Nothing waits a fixed time for the machine: conditions are polled with PATIENCE_S.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from gazed import media
from gazed import naoqi_api as qiutil
from gazed.capture.decimate import Decimator
from gazed.capture.naoqi_microphone import NaoqiMicrophone
from gazed.capture.robot_clock import RobotClock
from gazed.config import parse_config
from gazed.errors import ConfigError
from gazed.fakenao.stage import nao_world
from gazed.frames import AudioChunk
from gazed.naoqi_api import NAO_MIC_NAMES
from gazed.world import DEMO_ROOM
from gazed.world.room import load_room
from gazed.world.world import World
from helpers import PATIENCE_S, free_port, wait_health, wait_until, write_toml

qi = qiutil.import_qi()

RED, GREEN = (0, 0, 230), (0, 220, 0)          # BGR
BLOCK_S = qiutil.BUFFER_SAMPLES_48K / qiutil.ALL_CHANNELS_RATE
US = 2e-6                                       # stamps are whole microseconds


# ------------------------------------------------------------------ the pieces, without processes
def test_the_robot_clock_is_the_lower_envelope_of_the_arrivals():
    c = RobotClock()
    rng = np.random.default_rng(0)
    offset = -1.79e9                            # local = robot + offset (a wall clock vs a monotonic one)
    for i in range(200):
        stamp = 1.79e9 + i / 30
        c.observe(stamp, stamp + offset + 0.004 + rng.exponential(0.01))
    assert c.offset - offset == pytest.approx(0.004, abs=0.002)     # late by the fastest delivery only
    c.observe(1.79e9 + 10, 1.79e9 + 10 + offset + 0.0001)
    assert c.offset - offset == pytest.approx(0.0001, abs=1e-6)
    # a robot clock stepped back by an hour is followed after a few items
    for i in range(10):
        stamp = 1.79e9 - 3600 + 20 + i / 30
        c.observe(stamp, stamp + 3600 + offset + 0.003)
    assert c.to_local(1.79e9 - 3600 + 30) == pytest.approx(1.79e9 + 30 + offset + 0.003, abs=1e-3)
    c.bind(object())                            # a new connection: start afresh
    assert c.offset is None


def test_decimation_is_the_same_in_any_blocks_and_keeps_the_voice_band():
    rng = np.random.default_rng(1)
    x = rng.standard_normal(48000)
    whole = Decimator(3)(x)[1]
    d, parts, firsts = Decimator(3), [], []
    for a, b in zip([0, 8192, 8193, 20000, 30001], [8192, 8193, 20000, 30001, 48000]):
        first, y = d(x[a:b])
        firsts.append(first)
        parts.append(y)
    assert np.allclose(np.concatenate(parts), whole[:sum(map(len, parts))], atol=1e-12)
    assert all(f % 3 == 0 for f in firsts)      # output sample k is input sample 3k
    t = np.arange(48000) / 48000
    for freq, gain in ((1000.0, 1.0), (10000.0, 0.0)):
        y = Decimator(3)(np.sin(2 * np.pi * freq * t))[1][200:-200]
        assert np.sqrt(2 * np.mean(y ** 2)) == pytest.approx(gain, abs=0.01)


class _Robot:
    url, call_timeout_s = "tcp://nowhere:9559", 1.0

    def session_now(self):
        return None


def test_the_microphones_buffers_become_one_contiguous_mono_line_and_named_channels():
    mic = NaoqiMicrophone(_Robot(), rate=16000)
    chunks: list[AudioChunk] = []
    named: list[tuple[float, np.ndarray]] = []

    class Sink:
        def push_frame(self, f):
            pass

        def push_audio(self, c):
            chunks.append(c)

    async def go():
        mic._loop, mic._sink = asyncio.get_running_loop(), Sink()
        mic.channel_listeners.append(lambda t, x, rate: named.append((t, x)))
        n = qiutil.BUFFER_SAMPLES_48K
        for k in range(6):
            robot_order = np.stack([np.full(n, 100 * (i + 1) + k, np.int16) for i in range(4)])
            stamp = 5000.0 + k * n / 48000 + (BLOCK_S if k >= 4 else 0.0)   # one buffer lost before the 5th
            us = int(round(stamp * 1e6))
            arrival = 100.0 + (stamp - 5000.0) + BLOCK_S + 0.003 + 0.002 * (k % 2)   # as if live, with jitter
            mic._on_buffer(4, n, [us // 1_000_000, us % 1_000_000], robot_order.T.tobytes(), arrival)
        await asyncio.sleep(0.05)

    asyncio.run(go())
    assert mic.robot_gaps == 1 and mic.bad_buffers == 0
    # the channels come in the robot's order and leave in NAO_MIC_NAMES' order
    want = [100 * (qiutil.CHANNEL_ORDER.index(n) + 1) for n in NAO_MIC_NAMES]
    assert [int(v) for v in named[0][1][:, 0]] == want
    assert all(c.rate == 16000 for c in chunks)
    for a, b in zip(chunks[:3], chunks[1:4]):   # before the gap: contiguous to the sample
        assert b.t == pytest.approx(a.t + len(a.samples) / 16000, abs=1e-9)
    gap = chunks[4].t - (chunks[3].t + len(chunks[3].samples) / 16000)
    assert gap == pytest.approx(BLOCK_S, abs=0.01)


def test_naoqi_backends_need_the_qi_robot_and_naoqi_formats():
    from gazed.capture.open import open_live
    from gazed.robot.fake import FakeRobot

    cfg = parse_config({"camera": {"backend": "naoqi"}, "audio": {"backend": "naoqi"}})
    assert cfg.camera.hfov_deg == qiutil.NAO_CAMERA_HFOV_DEG          # the Nao's own field of view
    assert parse_config({"camera": {"backend": "naoqi", "hfov_deg": 55}}).camera.hfov_deg == 55
    with pytest.raises(ConfigError, match="needs \\[robot\\] backend"):
        open_live(cfg, FakeRobot())
    for bad, what in (({"camera": {"backend": "naoqi", "width": 600}}, "640x480"),
                      ({"camera": {"backend": "naoqi", "fps": 60}}, "1..30 fps"),
                      ({"audio": {"backend": "naoqi", "rate": 44100}}, "divide")):
        with pytest.raises(ConfigError, match=what):
            parse_config(bad, "c.toml")


# ------------------------------------------------------------------ (a) a raw qi client
def _clip(path: Path, colour, seconds: float, freq: float) -> Path:
    fps, rate = 25.0, 16000
    frames = [np.full((64, 64, 3), colour, np.uint8) for _ in range(int(seconds * fps))]
    t = np.arange(int(seconds * rate)) / rate
    media.write_video(path, frames, fps, (8000 * np.sin(2 * np.pi * freq * t)).astype(np.int16), rate)
    return path


def start_fake_robot(url: str, *extra: str) -> subprocess.Popen:
    p = subprocess.Popen([sys.executable, "-m", "gazed", "fake-robot", "--listen", url, *extra],
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    line = p.stdout.readline()
    assert url in line and "ALVideoDevice" in line, line
    return p


def stop(p: subprocess.Popen) -> None:
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
        p.wait(timeout=PATIENCE_S)


@pytest.fixture(scope="module")
def room(tmp_path_factory) -> Path:
    """Red 15 deg to the left speaking all the time (440 Hz); green 40 deg to the right, silent."""
    d = tmp_path_factory.mktemp("qi_room")
    red, green = _clip(d / "red.mp4", RED, 2.0, 440.0), _clip(d / "green.mp4", GREEN, 2.0, 300.0)
    (d / "room.toml").write_text(
        f'duration_s = 600.0\n'
        f'[[person]]\nname = "red"\nclip = "{red}"\nyaw_deg = 15.0\npitch_deg = 0.0\nface_height_deg = 10.0\n'
        f'[[person]]\nname = "green"\nclip = "{green}"\nyaw_deg = -40.0\npitch_deg = 5.0\nface_height_deg = 10.0\n'
        f'[[turn]]\nperson = "red"\nstart_s = 0.0\nend_s = 600.0\n')
    return d / "room.toml"


@pytest.fixture(scope="module")
def fake(room):
    url = f"tcp://127.0.0.1:{free_port()}"
    p = start_fake_robot(url, "--world", str(room))
    s = qi.Session()
    s.connect(url)
    try:
        yield s
    finally:
        s.close()
        stop(p)


def _colour_box(image: np.ndarray, bgr, tol: int = 40):
    mask = np.all(np.abs(image.astype(int) - np.array(bgr)) < tol, axis=2)
    ys, xs = np.nonzero(mask)
    return None if len(xs) < 20 else (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)


def _measured(s) -> list[float]:
    return json.loads(s.service("GazedFakeNao").pose())["measured"]


def _head_to(s, pose) -> None:
    motion = s.service("ALMotion")
    motion.setStiffnesses("Head", 1.0)
    motion.setAngles(["HeadYaw", "HeadPitch"], [math.radians(pose[0]), math.radians(pose[1])], 0.5)
    wait_until(lambda: np.allclose(_measured(s), pose, atol=0.02), what=f"the head at {pose}")


def _image_after(video, handle, robot_t: float):
    """The first image the robot took at or after robot time `robot_t`."""
    def newer():
        img = video.getImageRemote(handle)
        return img if img[4] + img[5] * 1e-6 >= robot_t else None
    return wait_until(newer, what="an image taken after the head arrived")


def test_images_have_naoqi_s_layout_and_follow_the_head(fake, room):
    video, ctl = fake.service("ALVideoDevice"), fake.service("GazedFakeNao")
    world = nao_world(room)                                  # the same room through the same camera
    handle = video.subscribeCamera("rawtest", qiutil.TOP_CAMERA, qiutil.K_VGA, qiutil.K_BGR, 30)
    try:
        img = video.getImageRemote(handle)
        now = json.loads(ctl.clock())["now"]
        assert len(img) == len(qiutil.IMAGE_FIELDS) == 12
        w, h, layers, space, sec, usec, data, cam = img[:8]
        assert (w, h, layers, space, cam) == (640, 480, 3, qiutil.K_BGR, qiutil.TOP_CAMERA)
        assert isinstance(sec, int) and 0 <= usec < 1_000_000 and abs(sec + usec * 1e-6 - now) < 1.0
        assert len(data) == 640 * 480 * 3
        left, top, right, bottom = img[8:]
        assert math.degrees(left - right) == pytest.approx(qiutil.NAO_CAMERA_HFOV_DEG, abs=1e-3)
        assert math.degrees(bottom - top) == pytest.approx(qiutil.NAO_CAMERA_VFOV_DEG, abs=0.1)
        # the camera's rate: consecutive pictures one period apart on the robot's clock (median)
        stamps = [x[4] + x[5] * 1e-6 for x in (video.getImageRemote(handle) for _ in range(15))]
        assert np.median(np.diff(stamps)) == pytest.approx(1 / 30, rel=0.1)

        for pose in ((0.0, 0.0), (-25.0, 4.0)):
            _head_to(fake, pose)
            img = _image_after(video, handle, json.loads(ctl.clock())["now"])
            image = np.frombuffer(img[6], np.uint8).reshape(480, 640, 3)
            views = {v.name: v for v in world.in_view(pose)}
            for name, bgr in (("red", RED), ("green", GREEN)):
                box = _colour_box(image, bgr)
                if name not in views:
                    assert box is None, (pose, name, box)
                    continue
                assert box is not None, (pose, name)
                assert np.allclose(box, views[name].visible_box, atol=3), (pose, name, box, views[name].visible_box)
            assert set(views) == ({"red"} if pose == (0.0, 0.0) else {"green"})
    finally:
        assert video.unsubscribe(handle) is True


@pytest.mark.parametrize("resolution, space, layers", [(1, 11, 3), (0, 9, 2), (2, 0, 1), (1, 10, 3)])
def test_other_sizes_and_colour_spaces(fake, resolution, space, layers):
    video = fake.service("ALVideoDevice")
    handle = video.subscribeCamera("formats", 0, resolution, space, 15)
    try:
        img = video.getImageRemote(handle)
        w, h = qiutil.RESOLUTIONS[resolution]
        assert tuple(img[:4]) == (w, h, layers, space) and len(img[6]) == w * h * layers
        assert video.getResolution(handle) == resolution and video.getColorSpace(handle) == space
        assert video.releaseImage(handle) is True
    finally:
        video.unsubscribe(handle)


def test_yuv422_the_daemon_asks_for_decodes_to_the_bgr_picture(fake):
    """NaoqiCamera asks for kYUV422 (the camera's own format) and decodes it with OpenCV's YUYV
    (BT.601 video range): the same picture as kBGR, bar the shared chroma of pixel pairs."""
    import cv2

    video = fake.service("ALVideoDevice")
    handles = [video.subscribeCamera("same", 0, qiutil.K_VGA, space, 30) for space in (qiutil.K_BGR, qiutil.K_YUV422)]
    try:
        def same_frame():
            a, b = (video.getImageRemote(h) for h in handles)
            return (a, b) if tuple(a[4:6]) == tuple(b[4:6]) else None
        bgr, yuv = wait_until(same_frame, what="both formats of one picture")
    finally:
        for h in handles:
            video.unsubscribe(h)
    want = np.frombuffer(bgr[6], np.uint8).reshape(480, 640, 3).astype(int)
    got = cv2.cvtColor(np.frombuffer(yuv[6], np.uint8).reshape(480, 640, 2), cv2.COLOR_YUV2BGR_YUYV).astype(int)
    assert np.abs(got - want).mean() < 1.5 and np.percentile(np.abs(got - want), 99) < 12


def test_bad_handles_and_unknown_clients_are_qi_errors_not_crashes(fake):
    video, audio = fake.service("ALVideoDevice"), fake.service("ALAudioDevice")
    for call, what in ((lambda: video.getImageRemote("nobody"), "no subscriber"),
                       (lambda: video.unsubscribe("nobody"), "no subscriber"),
                       (lambda: video.subscribeCamera("x", 1, 2, 13, 30), "top camera"),
                       (lambda: video.subscribeCamera("x", 0, 5, 13, 30), "resolution"),
                       (lambda: video.subscribeCamera("x", 0, 2, 13, 60), "fps"),
                       (lambda: audio.subscribe("NoSuchModule"), "no module"),
                       (lambda: audio.unsubscribe("NoSuchModule"), "not subscribed"),
                       (lambda: audio.setClientPreferences("x", 16000, qiutil.ALLCHANNELS, 0), "48000"),
                       (lambda: audio.setClientPreferences("x", 48000, qiutil.FRONTCHANNEL, 0), "16000")):
        with pytest.raises(RuntimeError, match=what):
            call()
    assert _measured(fake)                       # still there


class _Collector:
    """A client module: what ALAudioDevice pushes, as it arrives."""

    def __init__(self) -> None:
        self.got: list[tuple[int, int, float, bytes]] = []
        self.lock = threading.Lock()

    @qi.bind(qi.Void, (qi.Int32, qi.Int32, qi.Dynamic, qi.Buffer))
    def processRemote(self, nbOfChannels, nbOfSamplesByChannel, timeStamp, inputBuffer):  # noqa: N802,N803
        with self.lock:
            self.got.append((nbOfChannels, nbOfSamplesByChannel, timeStamp[0] + timeStamp[1] * 1e-6,
                             bytes(inputBuffer)))


def _lag(a: np.ndarray, b: np.ndarray, reach: int = 20) -> int:
    """The lag (samples) by which `b` follows `a`."""
    a, b = a - a.mean(), b - b.mean()
    lags = range(-reach, reach + 1)
    return max(lags, key=lambda k: float(np.dot(a[reach:-reach], b[reach + k:len(b) - reach + k])))


def test_audio_buffers_come_without_gaps_in_every_format(fake):
    audio = fake.service("ALAudioDevice")
    _head_to(fake, (0.0, 0.0))
    clients = {"QiAll": (48000, qiutil.ALLCHANNELS, 0), "QiAllDe": (48000, qiutil.ALLCHANNELS, 1),
               "QiFront": (16000, qiutil.FRONTCHANNEL, 0)}
    got, ids = {}, []
    for name, prefs in clients.items():
        got[name] = _Collector()
        ids.append(fake.registerService(name, got[name]))
        audio.setClientPreferences(name, *prefs)
    try:
        for name in clients:
            audio.subscribe(name)
        wait_until(lambda: all(len(c.got) >= 8 for c in got.values()), what="8 buffers for every client")
    finally:
        for name in clients:
            audio.unsubscribe(name)
        for i in ids:
            fake.unregisterService(i)
    for name, (rate, flag, _) in clients.items():
        blocks = got[name].got
        channels = 4 if flag == qiutil.ALLCHANNELS else 1
        for nch, n, _, data in blocks:
            assert nch == channels and len(data) == nch * n * 2
            assert n == qiutil.BUFFER_SAMPLES_48K if rate == 48000 else n in (2730, 2731)   # 170.7 ms a buffer
        for (_, n, t0, _), (_, _, t1, _) in zip(blocks, blocks[1:]):
            assert t1 - t0 == pytest.approx(n / rate, abs=US), name      # contiguous: no gap, no overlap
    # the same sound interleaved and not; the speaker heard; the channels in the robot's order
    inter = {b[2]: np.frombuffer(b[3], "<i2").reshape(-1, 4).T for b in got["QiAll"].got}
    deint = {b[2]: np.frombuffer(b[3], "<i2").reshape(4, -1) for b in got["QiAllDe"].got}
    common = sorted(set(inter) & set(deint))
    assert common and all(np.array_equal(inter[t], deint[t]) for t in common)
    x = np.concatenate([inter[t] for t in sorted(inter)], axis=1).astype(float)
    assert np.sqrt(np.mean(x ** 2)) > 500                              # red speaks
    ch = {name: x[qiutil.CHANNEL_ORDER.index(name)] for name in qiutil.CHANNEL_ORDER}
    # red is in front, 15 deg to the left: the front microphones hear it ~8 samples before the
    # rear ones, the left ones ~2.5 before the right ones (48 kHz, gazed.world.sound.NAO_MICS)
    assert _lag(ch["front-left"], ch["rear-left"]) in range(6, 11)
    assert _lag(ch["rear-left"], ch["rear-right"]) in range(1, 5)


# ------------------------------------------------------------------ (b) the daemon, both ways
REC_S = 20.0
NEAR = 0.05              # a face within this fraction of the width of where the pinhole puts a person
STILL_DEG = 0.5          # faces are checked where the head moved less than this within +-0.25 s


def faces_against_geometry(record: list[dict], world: World, relative: bool) -> dict:
    """Every fresh face of every `faces` line taken while the head was still, against the people
    `world.in_view` puts in the picture at the recorded joints (relative to the first reading for
    a dry run: the world's poses are the head's since the start; absolute for the fake Nao).
    The counts, and under "unplaced" one line per face not placed saying where it was and why
    it may not have been (`_unplaced`)."""
    joints = np.array([(r["t"], r["yaw"], r["pitch"]) for r in record if r["type"] == "joints"])
    origin = joints[0, 1:] if relative else np.zeros(2)

    def pose_at(t: float) -> np.ndarray:
        return np.array([np.interp(t, joints[:, 0], joints[:, 1]), np.interp(t, joints[:, 0], joints[:, 2])])

    out = {"lines": 0, "faces": 0, "placed": 0, "inside": 0, "found": 0}
    unplaced: list[str] = []
    width = world.camera.width
    for r in record:
        if r["type"] != "faces" or r["t"] < joints[0, 0] + 0.3 or r["t"] > joints[-1, 0] - 0.3:
            continue
        moved = float(np.abs(pose_at(r["t"] + 0.25) - pose_at(r["t"] - 0.25)).max())
        if moved > STILL_DEG:
            continue
        pose = tuple(pose_at(r["t"]) - origin)
        views = world.in_view(pose)
        centres = [((f["box"][0] + f["box"][2]) / 2, (f["box"][1] + f["box"][3]) / 2, f.get("fresh", True))
                   for f in r["faces"]]
        out["lines"] += 1
        for f, (cx, cy, fresh) in zip(r["faces"], centres):
            if fresh:                     # the model ran on it this tick (False: over budget, last scores kept)
                out["faces"] += 1
                placed = any(math.hypot(cx - v.centre[0], cy - v.centre[1]) < NEAR * width for v in views)
                out["placed"] += placed
                if not placed:
                    unplaced.append(_unplaced(r, f, views, world, pose, moved))
        for v in views:
            if v.inside:
                out["inside"] += 1
                out["found"] += any(math.hypot(cx - v.centre[0], cy - v.centre[1]) < NEAR * width
                                    for cx, cy, _ in centres)
    return {**out, "unplaced": unplaced}


def _unplaced(line: dict, face: dict, views, world: World, pose, moved: float) -> str:
    """Why a face of a `faces` line was not placed: its time, track and box, the head's pose and
    motion, the nearest person in the picture and the nearest of the room (their direction's
    pixel, maybe off the picture), and what the box is (off the picture: a track held after its
    face left the view; inside another face's box: a second box on one face)."""
    from gazed.perception.faces import containment
    from gazed.world.geometry import pinhole_point

    cam = world.camera
    box = face["box"]
    cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2

    def dist(px) -> float:
        return math.hypot(cx - px[0], cy - px[1])

    in_pic = min(((dist(v.centre), v.name) for v in views), default=None)
    room = [(dist(px), p.name) for p in world.room.people
            if (px := pinhole_point(p.yaw_deg, p.pitch_deg, pose, cam.width, cam.height, cam.hfov_deg)) is not None]
    nearest = min(room, default=None)
    why = []
    if box[2] <= 0 or box[0] >= cam.width or box[3] <= 0 or box[1] >= cam.height:
        why.append("box wholly off the picture (a track held after its face left the view)")
    elif not (0 <= cx <= cam.width and 0 <= cy <= cam.height):
        why.append("box centre off the picture")
    for other in line["faces"]:
        if other is not face and containment(box, other["box"]) > 0:
            why.append(f"overlaps face {other['id']}'s box ({containment(box, other['box']):.2f} of the smaller)")
    if len(line["faces"]) > len(views):
        why.append(f"{len(line['faces'])} faces in the line, {len(views)} in the picture")
    if not views:
        why.append("nobody in the picture")
    return (f"t={line['t']:.2f} face {face['id']} box={[round(v) for v in box]} "
            f"head ({pose[0]:+.1f}, {pose[1]:+.1f}) moved {moved:.2f} deg in +-0.25 s; "
            f"nearest in the picture: {f'{in_pic[1]} at {in_pic[0]:.0f} px' if in_pic else 'none'}, "
            f"in the room: {f'{nearest[1]} at {nearest[0]:.0f} px' if nearest else 'none'} "
            f"(placed within {NEAR * cam.width:.0f} px); {'; '.join(why) or 'no reason found'}")


def _env() -> dict:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.pop("NOTIFY_SOCKET", None)
    env.pop("GAZED_CONFIG", None)
    return env


def _run_daemon(tmp: Path, cfg: dict, *args: str, policy: str = "paper", seconds: float = REC_S) -> dict:
    sock, rec = tmp / "gazed.sock", tmp / "run.jsonl"
    cfg = {**cfg, "attention": {"seed": 0, "policy": policy}, "health": {"socket": str(sock), "status_interval_s": 1.0}}
    proc = subprocess.Popen([sys.executable, "-m", "gazed", "--config", str(write_toml(tmp / "c.toml", cfg)),
                             "--record", str(rec), "--duration", str(seconds), *args], cwd=tmp, env=_env(),
                            stdout=subprocess.DEVNULL, stderr=open(tmp / "stderr.txt", "w"))
    try:
        # mid-run: scoring for a while, every source running
        health = wait_health(sock, proc, lambda h: h["scoring"]["scored"] >= 8)
        started = __import__("time").monotonic() - health["uptime_s"]      # the record's t = 0, this host's clock
        rc = proc.wait(timeout=seconds + PATIENCE_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    return {"rc": rc, "health": health, "stderr": (tmp / "stderr.txt").read_text(), "started": started,
            "record": [json.loads(x) for x in rec.read_text().splitlines()], "path": rec}


@pytest.fixture(scope="module")
def dry_run(tmp_path_factory):
    """The demo room on the in-process head, on simulated time (faces against the geometry do not
    depend on the machine; over qi, below, the same check in real time)."""
    from helpers import simulate

    rec = simulate(tmp_path_factory.mktemp("world_dry"), sections={"attention": {"seed": 0, "policy": "paper"}},
                   duration=REC_S)
    return {"rc": 0, "stderr": "", "record": rec}


@pytest.fixture(scope="module")
def qi_run(tmp_path_factory):
    """The whole demo room through the fake Nao's camera, microphones and ALSoundLocalization,
    with the default (group) policy; `world_t0` is the room's time 0 on the record's time line."""
    tmp = tmp_path_factory.mktemp("world_qi")
    url = f"tcp://127.0.0.1:{free_port()}"
    robot = start_fake_robot(url, "--world")                     # the demo room, through the Nao's camera
    try:
        run = _run_daemon(tmp, {"robot": {"backend": "qi", "url": url, "reconnect_max_s": 0.5},
                                "camera": {"backend": "naoqi"}, "audio": {"backend": "naoqi"},
                                "hearing": {"doa": "naoqi"}},
                          policy="group", seconds=load_room(DEMO_ROOM).duration_s + 1.0)
        s = qi.Session()
        s.connect(url)
        try:
            fake = s.service("GazedFakeNao")
            t0, clock = json.loads(fake.world())["t0"], json.loads(fake.clock())
            run["localization"] = json.loads(fake.media())["localization"]
        finally:
            s.close()
        run["world_t0"] = (t0 - clock["now"] + clock["monotonic"]) - run["started"]
        return run
    finally:
        stop(robot)


def _check_faces(run: dict, world: World, relative: bool, fixations: bool = True) -> None:
    assert run["rc"] == 0, run["stderr"][-3000:]
    assert "Traceback" not in run["stderr"]
    got = faces_against_geometry(run["record"], world, relative)
    assert got["lines"] >= 5 and got["faces"] >= 5, got
    assert got["placed"] >= 0.95 * got["faces"], (            # the faces are where the geometry puts them
        f"{got['placed']} of {got['faces']} fresh faces placed (95 % needed), not placed:\n  "
        + "\n  ".join(got["unplaced"]))
    assert got["found"] >= 0.8 * got["inside"], got          # and the people wholly in view are found
    if not fixations:
        return
    # where the daemon decided to look (its pixels -> angles with [camera] hfov_deg): at people
    off = [min(math.hypot(r["yaw"] - p.yaw_deg, r["pitch"] - p.pitch_deg) for p in world.room.people)
           for r in run["record"] if r["type"] == "fixation"]
    assert off and np.median(off) < 3.0 and max(off) < 8.0, off


@pytest.mark.slow
def test_a_dry_run_world_record_matches_the_room(dry_run):
    _check_faces(dry_run, World(load_room(DEMO_ROOM)), relative=True)
    assert any(r["type"] == "world" for r in dry_run["record"])


@pytest.mark.slow
def test_over_qi_the_fake_robot_s_camera_and_microphones_drive_the_daemon(qi_run):
    _check_faces(qi_run, nao_world(None), relative=False, fixations=False)
    cam, mic = qi_run["health"]["capture"]["sources"]
    assert cam["kind"] == "camera" and cam["state"] == "running" and cam["frames"] > 0
    assert mic["kind"] == "microphone" and mic["state"] == "running" and mic["audio_chunks"] > 0
    assert mic["robot_gaps"] == 0 and mic["bad_buffers"] == 0
    assert qi_run["health"]["capture"]["buffer"]["audio_gaps"] == 0        # the daemon's 16 kHz line too
    assert qi_run["health"]["robot"]["connected"]
    assert "robot top camera" in qi_run["health"]["source"]
    assert "0 gaps on the robot's clock" in qi_run["stderr"]               # the stop summary
    assert "frame-to-daemon latency" in qi_run["stderr"]


@pytest.mark.parametrize("section", [{"camera": {"backend": "naoqi"}}, {"hearing": {"doa": "naoqi"}}])
def test_a_naoqi_camera_or_sound_localization_in_a_dry_run_is_one_line_exit_2(tmp_path, section):
    cfg = write_toml(tmp_path / "c.toml", {**section, "health": {"socket": str(tmp_path / "g.sock")}})
    p = subprocess.run([sys.executable, "-m", "gazed", "--config", str(cfg), "--dry-run", "--duration", "1"],
                       cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=PATIENCE_S)
    assert p.returncode == 2, p.stderr
    lines = [x for x in p.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "needs [robot] backend = \"qi\"" in lines[0], p.stderr


@pytest.mark.slow
def test_the_measurement_over_qi_gives_rates_latency_and_gaps(room, capsys):
    from gazed.bench.naoqi_capture import measure, print_report

    res = measure(world=str(room), seconds=3.0)
    assert res["frames"] > 0 and res["fps"] > 0
    assert res["latency_true_ms"]["p50"] is not None and res["latency_true_ms"]["p50"] >= 0
    assert res["clock_error_ms"] >= -0.5                  # the estimate is late (or right), never early
    assert res["audio"]["buffers"] > 0 and res["audio"]["samples_per_buffer"] == [qiutil.BUFFER_SAMPLES_48K]
    # the robot's line has no gap; the daemon's steps only where its estimate of the robot's clock
    # moved (a loaded machine delays arrivals, and the estimate follows the fastest one)
    assert res["audio"]["robot_gaps"] == 0 and res["audio"]["daemon_gaps"] <= res["audio"]["reanchors"]
    print_report(res)
    out = capsys.readouterr().out
    assert "fps" in out and "frame-to-daemon latency" in out and "gaps on the robot's clock" in out


# ------------------------------------------------------------------ ALSoundLocalization, from the microphones
def _located(s, since: float, n: int = 4) -> list:
    """The next `n` SoundLocated values stamped (robot clock) after `since`."""
    got: list = []
    sub = s.service("ALMemory").subscriber("ALSoundLocalization/SoundLocated")
    link = sub.signal.connect(lambda v: got.append(v) if v[0][0] + v[0][1] * 1e-6 > since else None)
    try:
        wait_until(lambda: len(got) >= n, what=f"{n} SoundLocated events")
    finally:
        sub.signal.disconnect(link)
    return got[:n]


def test_sound_localization_locates_the_voice_from_the_microphones(fake):
    loc = fake.service("ALSoundLocalization")
    loc.setParameter("Sensitivity", 0.9)
    loc.setParameter("EnergyComputation", True)
    for bad in [("Sensitivity", 1.5), ("Sensibility", 0.5), ("EnergyComputation", 3)]:
        with pytest.raises(RuntimeError, match="ALSoundLocalization"):
            loc.setParameter(*bad)
    loc.subscribe("gazed_test")
    try:
        assert ["gazed_test", 170, 0.0] in [list(x) for x in loc.getSubscribersInfo()]
        for yaw in (0.0, 30.0):                           # red speaks 15 deg to the left of the robot
            _head_to(fake, (yaw, 0.0))
            clock = json.loads(fake.service("GazedFakeNao").clock())["now"]
            for v in _located(fake, clock + 0.2):
                az, el, conf, energy = v[1]
                assert abs(math.degrees(az) - (15.0 - yaw)) <= 5.0, (yaw, math.degrees(az))   # relative to the head
                assert abs(math.degrees(az + v[2][5]) - 15.0) <= 5.0                           # + the head's yaw
                assert math.degrees(v[2][5]) == pytest.approx(yaw, abs=1.0)
                assert conf > 0.5 and -60.0 < energy < 0.0
    finally:
        loc.unsubscribe("gazed_test")
    with pytest.raises(RuntimeError, match="not subscribed"):
        loc.unsubscribe("gazed_test")


def test_the_daemon_s_naoqi_direction_source_over_qi(fake):
    from gazed.hearing.localization import NaoqiDirections

    class Host:
        def __init__(self):
            self.session = fake

        def session_now(self):
            return self.session

    _head_to(fake, (-20.0, 0.0))
    host, got = Host(), []
    src = NaoqiDirections(host, name="gazed_test_source")
    src.start(got.append)
    try:
        wait_until(lambda: len(got) >= 3, what="directions from ALSoundLocalization")
        assert all(d.frame == "robot" and abs(d.azimuth - 15.0) <= 5.0 for d in got[:3]), got[:3]
        assert src.problem() == "" and src.status()["subscriptions"] == 1
        # on the daemon's clock: the robot's stamps converted (they are the room's wall clock)
        assert abs(got[-1].t - __import__("time").monotonic()) < 2.0
        host.session = None                              # the robot away: unsubscribed, then back
        wait_until(lambda: src._session is None, what="the source letting the session go")
        host.session = fake
        wait_until(lambda: src.status()["subscriptions"] == 2, what="a second subscription")
    finally:
        src.stop()
    info = [list(x)[0] for x in fake.service("ALSoundLocalization").getSubscribersInfo()]
    assert "gazed_test_source" not in info


@pytest.mark.slow
def test_over_qi_the_robot_s_sound_localization_finds_every_speaker(qi_run):
    """The issue's figures per turn on the demo room over qi (the Nao's 61 deg camera: more of
    its turns begin out of the picture than through the webcam), from the record and the room."""
    from gazed.evaluation.reaction import analyse
    from gazed.evaluation.record import read_record, read_truth

    hearing = qi_run["health"]["hearing"]["doa"]
    assert hearing["state"] == "running" and hearing["source"].startswith("ALSoundLocalization"), hearing
    assert hearing["events"] > 0 and not qi_run["health"]["hearing"]["reasons"]
    assert qi_run["localization"]["subscribers"] == []           # gazed unsubscribed on its way out
    assert qi_run["localization"]["located"] > 50
    rec = read_record(qi_run["path"])
    rec.joints[:, 0] -= qi_run["world_t0"]                       # onto the room's clock
    import dataclasses

    truth = read_truth(DEMO_ROOM)                                # the room, seen through the Nao's camera
    cam = nao_world(None).room.camera
    truth = dataclasses.replace(truth, room=dataclasses.replace(truth.room, camera=cam))
    res = analyse(rec, truth)
    rows = res.summary["turns"]
    ready = min(t for t, _ in rec.faces) - qi_run["world_t0"]     # before this the models were loading
    report = [(r["speaker"], r["start"], r["reaction_s"], r["share"], r["in_view_at_start"]) for r in rows]
    print(report, res.summary["median_reaction_s_in_view"], res.summary["median_reaction_s_out_of_view"])
    judged = [r for r in rows if r["start"] >= ready and r["judged"]]
    assert len(judged) >= 5 and any(not r["in_view_at_start"] for r in judged), report
    assert all(r["reaction_s"] is not None for r in judged), report
    assert all(r["share"] is None or r["share"] >= 0.75 for r in judged), report
    assert np.median([r["reaction_s"] for r in judged if not r["in_view_at_start"]]) <= 2.5, report
    assert res.summary["ids_from"] == "the map of people" and res.summary["ids_per_person"] <= 1.5, res.summary
    fx = [r for r in qi_run["record"] if r["type"] == "fixation"]
    assert any("voice from" in f["why"] for f in fx)


def test_a_robot_without_sound_localization_is_a_named_problem_not_a_crash():
    from gazed.config import HearingConfig
    from gazed.fakenao.server import FakeNao
    from gazed.hearing import Hearing
    from gazed.hearing.localization import NaoqiDirections

    with FakeNao(f"tcp://127.0.0.1:{free_port()}") as nao:          # motors only: no ALSoundLocalization
        s = qi.Session()
        s.connect(nao.url)
        try:
            host = type("Host", (), {"session_now": lambda self: s})()
            src = NaoqiDirections(host)
            hearing = Hearing(HearingConfig(doa="naoqi"), 16000, src)
            src.start(lambda d: None)
            try:
                wait_until(lambda: src.problem(), what="the source's problem")
            finally:
                src.stop()
        finally:
            s.close()
    assert src.problem().startswith("hearing: the robot has no ALSoundLocalization")
    assert hearing.doa_state == "failed" and hearing.reasons() == [src.problem()]

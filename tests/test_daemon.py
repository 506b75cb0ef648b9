"""The whole daemon on the shipped demo scene (three people, real clips: one talks with
its own audio, the others are frozen listeners; five turns).

How it behaves is judged in simulated time (`gazed sim`, here `helpers.simulate`: the
same daemon and code paths on a clock that jumps, the scorer's cost charged from the
measured profile of a slow 2-core CPU, `helpers.SLOW_CPU`): each run decides the same
on every machine at any load, so the bounds are the product's targets, not a share of
what a fast machine manages. Each configuration is simulated once per module:

- the product's attention (the paper's softmax(2 * scores) sampling), `mount =
  "static"`: the head is on the speaker for most of the speaking time, moves never
  overlap, every tick is scored on time on that CPU;
- the sampling made decisive (`beta = 50`: the top face, nearly always): the head is
  on the current speaker for most of *each* turn. The paper's sampling looks at a
  listener now and then on purpose (p ~ 0.05-0.2 per tick on this scene), and one
  such glance costs a 1.5 s move away and back: with it a per-turn check failed 10
  real-time runs in 24 (README), so the per-turn claim is made about the pipeline --
  perception, attention, motion, robot -- and not about the dice;
- the same through the simulated head camera (`virtual_head`, mount "head"): the
  paper's closed loop, on the slow CPU;
- ticks every 40 ms on the slow CPU: late and dropped, never queued.

What needs the wall clock runs in real time: one `gazed --dry-run --source
demo_scene.mp4` subprocess (the paper's policy, static mount: health over the socket
while it runs, the record's rates and shapes, the end of the input); a run without
`--source` (no camera or microphone here: `--dry-run` plays the demo by itself and
says so) stopped with SIGTERM mid-run under a fake systemd; SIGINT; each bad input (one
line, exit status 2); a live camera lost mid-run. Their bounds are the real-time
targets (joints at >= 10 Hz, a stop within 2 s) or what the same run measured.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from gazed.attention import pixel_to_angles
from gazed.capture.base import Source
from gazed.config import Config
from gazed.daemon import events as ev
from gazed.daemon.observer import Observer
from gazed.frames import AudioChunk, Snapshot, VideoFrame
from gazed.health.client import NoAnswer, query
from gazed.motion.generator import MotionGenerator
from gazed.paths import ASSETS_DIR
from gazed.robot.base import NAO_HEAD
from helpers import PATIENCE_S, SLOW_CPU, healthy, raw_request, sigterm, simulate, until, wait_until, write_toml

SCENE = ASSETS_DIR / "demo_scene.mp4"
TRUTH = ASSETS_DIR / "demo_scene.json"
REACTION_S = 2.5          # 1 s buffer + a tick + a trajectory already under way
WITHIN_DEG = 10.0
MOST = 0.75               # fraction of each turn (after the allowance) on the speaker
MOST_SAMPLED = 0.5        # ... of all turns together, with the paper's sampling (seen over 24 real-time
                          # runs: 0.74-1.0; a random choice among the three would give about 1/3)
DECISIVE = {"beta": 50.0}  # softmax(50 * scores): the top face unless two are within ~0.05
HEAD_CAMERA = {"mount": "auto", "virtual_head": True}   # the file seen through the simulated head's camera
INTERVAL_S = 0.5          # [asd] interval_s, the product's default (the paper's 2 scores a second)

pytestmark = pytest.mark.slow


def config_sections(tmp: Path, **sections) -> dict[str, dict]:
    # mount "static": the test setting (a file's people do not move with the head).
    # Everything else is the product's default, but the attention is the paper's (softmax
    # sampling, also in silence: `policy = "paper"`; the default "group" policy is
    # tests/test_attention_world.py's); the seed makes a real-time failure reproducible and
    # a simulated run the same every time.
    cfg = {"camera": {"mount": "static"}, "attention": {"seed": 0, "policy": "paper"},
           "health": {"socket": str(tmp / "gazed.sock"), "status_interval_s": 2.0}}
    for k, v in sections.items():
        cfg.setdefault(k, {}).update(v)
    return cfg


def write_config(tmp: Path, **sections) -> Path:
    return write_toml(tmp / "config.toml", config_sections(tmp, **sections))


def start(args, tmp: Path, extra_env: dict | None = None) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    for k in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID", "GAZED_CONFIG"):
        env.pop(k, None)
    env.update(extra_env or {})
    return subprocess.Popen([sys.executable, "-m", "gazed", *args], cwd=tmp, env=env,
                            stdout=open(tmp / "stdout.txt", "w"), stderr=open(tmp / "stderr.txt", "w"))


def wait_health(sock: Path, proc: subprocess.Popen, want: str = "ok", timeout: float = PATIENCE_S,
                pred=None) -> dict:
    """The first health reply in state `want` (and satisfying `pred`), polled until `timeout`."""
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        assert proc.poll() is None, (Path(proc.args[0]).name, "daemon exited early")
        try:
            last = query(str(sock), timeout_s=2.0)
            if last.get("state") == want and (pred is None or pred(last)):
                return last
        except NoAnswer:
            pass
        time.sleep(0.1)
    raise AssertionError(f"no {want!r} health within {timeout} s: {last}")


def read_record(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def on_speaker(record: list[dict]) -> list[tuple[int, float, np.ndarray]]:
    """Per speaking turn: (speaker, its yaw, on-speaker flags of the joint samples after the allowance)."""
    truth = json.loads(TRUTH.read_text())
    w, h = truth["size"]
    joints = np.array([(r["t"], r["yaw"]) for r in record if r["type"] == "joints"])
    out = []
    for turn in truth["turns"]:
        if turn["speaker"] is None:
            continue
        x1, y1, x2, y2 = turn["box"]
        want = pixel_to_angles((x1 + x2) / 2, (y1 + y2) / 2, w, h, 90.0)[0]
        sel = (joints[:, 0] >= turn["start"] + REACTION_S) & (joints[:, 0] < turn["end"])
        assert sel.sum() >= 10, f"too few joint samples in turn {turn}"
        out.append((turn["speaker"], round(want, 1), np.abs(joints[sel, 1] - want) <= WITHIN_DEG))
    assert len(out) == 5
    return out


def per_turn(record: list[dict]) -> list[tuple[int, float, float]]:
    """(speaker, its yaw, share of the turn after the allowance with the head on it) per turn."""
    return [(who, yaw, round(float(on.mean()), 2)) for who, yaw, on in on_speaker(record)]


def check_moves(rec: list[dict], at_least: int) -> None:
    """Moves never overlap, each ends, and each goes to the fixation decided just before it."""
    moves = [r for r in rec if r["type"] == "move"]
    open_ = False
    for m in moves:
        if m["event"] == "start":
            assert not open_, f"a move started before the last one ended: {m}"
            open_ = True
        elif m["event"] == "end":
            assert open_, m
            open_ = False
    assert not open_, "the last move never ended"
    starts = [m for m in moves if m["event"] == "start"]
    assert len(starts) >= at_least, starts
    fixes = [r for r in rec if r["type"] == "fixation"]
    assert fixes and all({"t", "face_id", "yaw", "pitch"} <= set(f) for f in fixes)
    # each move goes to the fixation decided just before it (absolute target, degrees)
    for s in starts:
        f = max((f for f in fixes if f["t"] <= s["t"]), key=lambda f: f["t"])
        assert s["to"][0] == pytest.approx(f["yaw"], abs=0.1)
        assert s["trajectory"]["yaw"][0] == pytest.approx(s["from"][0], abs=0.01)


# ---- simulated time: how the daemon behaves -----------------------------------------------

class Seen(Observer):
    """What the daemon tells an observer: each scored snapshot, the ticks not scored on
    time (by kind), and why it stopped."""

    def __init__(self) -> None:
        self.scored: list[ev.Scored] = []
        self.ticks: Counter[str] = Counter()
        self.stops: list[str] = []

    def on_scored(self, e: ev.Scored) -> None:
        self.scored.append(e)

    def on_tick(self, e: ev.Tick) -> None:
        self.ticks[e.kind] += e.n

    def on_stop_requested(self, e: ev.StopRequested) -> None:
        self.stops.append(e.reason)


def run_sim(tmp: Path, *, cost: Path = SLOW_CPU, duration: float | None = None, at=(), **sections) -> dict:
    """The demo scene through the daemon on simulated time (the whole file unless `duration`),
    the scorer's work charged at `cost`: its record, the daemon, its telemetry, what it emitted."""
    assert SCENE.exists() and TRUTH.exists(), "the shipped demo scene is missing"
    seen = Seen()
    got = {}

    def attach(d) -> None:
        got["daemon"] = d
        d.observers.add(seen)

    rec = simulate(tmp, source=SCENE, sections=config_sections(tmp, **sections), cost=cost, duration=duration,
                   at=((0.0, attach), *at))
    d = got["daemon"]
    return {"record": rec, "daemon": d, "summary": d.telemetry.summary(), "report": d.telemetry.report(),
            "seen": seen}


@pytest.fixture(scope="module")
def sim_paper(tmp_path_factory):
    """The product's attention: the paper's sampling; a static camera."""
    return run_sim(tmp_path_factory.mktemp("sim_paper"))


@pytest.fixture(scope="module")
def sim_decisive(tmp_path_factory):
    return run_sim(tmp_path_factory.mktemp("sim_decisive"), attention=DECISIVE)


@pytest.fixture(scope="module")
def sim_head_camera(tmp_path_factory):
    """The paper's set-up, closed loop: the file seen through the simulated head's camera
    (`virtual_head`, so `mount` "auto" means "head"): every move shifts every face."""
    return run_sim(tmp_path_factory.mktemp("sim_head"), attention=DECISIVE, camera=HEAD_CAMERA)


SIMS = ("sim_paper", "sim_decisive", "sim_head_camera")


@pytest.mark.parametrize("sim", SIMS)
def test_a_simulated_run_plays_the_whole_scene(sim, request):
    r = request.getfixturevalue(sim)
    assert r["seen"].stops == ["end of the input"]
    assert not r["seen"].ticks.get("stale") and not r["daemon"].telemetry.score_errors
    assert r["summary"]["frames_dropped"] == 0             # decoding takes no simulated time
    assert 25.0 <= r["summary"]["ran_s"] <= 25.0 + 2.0     # the scene, then the last move's drain


def test_head_follows_each_speaker(sim_decisive):
    report = per_turn(sim_decisive["record"])
    assert all(frac >= MOST for _, _, frac in report), report


def test_a_head_mounted_camera_follows_each_speaker_and_keeps_its_tracks(sim_head_camera):
    r = sim_head_camera
    assert r["daemon"].mount == "head" and r["report"]["source"].endswith("through the simulated head camera")
    report = per_turn(r["record"])
    assert all(frac >= MOST for _, _, frac in report), report
    # tracks follow the faces through the head's moves: three people, and a new id only when
    # one comes back into view (at +-28 deg of yaw the far one is outside the 90 deg picture);
    # without the head-pose compensation this run made 26 tracks (in real time); with the
    # poses 0.5 s off (`[camera] latency_s = 0.5`) 31, and one turn fell to 0.38
    ids = {f["id"] for x in r["record"] if x["type"] == "faces" for f in x["faces"]}
    assert 3 <= len(ids) <= 8, sorted(ids)


def test_head_is_mostly_on_the_speaker_with_the_papers_sampling(sim_paper):
    turns = on_speaker(sim_paper["record"])
    overall = float(np.concatenate([on for _, _, on in turns]).mean())
    assert overall >= MOST_SAMPLED, per_turn(sim_paper["record"])


@pytest.mark.parametrize("sim", SIMS)
def test_moves_never_overlap_and_fixations_are_recorded(sim, request):
    check_moves(request.getfixturevalue(sim)["record"], at_least=5)   # five turns, each a new speaker


def test_every_move_is_a_new_draw_that_its_recorded_seed_gives_again(sim_decisive):
    """`[motion] variability` > 0: the record's `draw_seed` regenerates the move's path exactly
    (from its start pose to its target, cut where it settled, as the daemon played it)."""
    cfg = Config()
    gen = MotionGenerator.load(None, cfg.motion, models=cfg.paths.models_dir)
    starts = [r for r in sim_decisive["record"] if r["type"] == "move" and r["event"] == "start"]
    seeds = [s["draw_seed"] for s in starts]
    assert len(set(seeds)) == len(seeds) >= 5
    for s in starts:
        (y0, p0), (y1, p1) = s["from"], s["to"]
        traj = gen.generate(y1 - y0, p1 - p0, start=(y0, p0), limits=NAO_HEAD, seed=s["draw_seed"])
        pos = traj.settled(cfg.motion.settle_tol_deg).offset(y0, p0)
        assert s["trajectory"]["yaw"] == pytest.approx(pos[:, 0].tolist(), abs=0.05)
        assert s["trajectory"]["pitch"] == pytest.approx(pos[:, 1].tolist(), abs=0.05)


@pytest.mark.parametrize("sim", SIMS)
def test_every_tick_is_scored_on_time_on_the_slow_cpu(sim, request):
    """The slow 2-core CPU's profile scores a tick (three faces) within the interval: two
    scores a second, none late or dropped, each in the record with its three faces."""
    r = request.getfixturevalue(sim)
    seen, summary = r["seen"], r["summary"]
    assert not seen.ticks, seen.ticks                      # no tick late, dropped or missed
    starts = [e.t - e.latency_s for e in seen.scored]      # when each scoring began (media time)
    assert np.allclose(np.diff(starts), INTERVAL_S, atol=1e-6), np.diff(starts)
    assert all(e.latency_s < INTERVAL_S for e in seen.scored)
    assert summary["scored"] == len(seen.scored) >= (25.0 - 1.0) / INTERVAL_S - 1   # from the full buffer on
    faces = [x for x in r["record"] if x["type"] == "faces"]
    assert len(faces) == summary["scored"]
    # three faces every tick (the head camera loses the far one while the head is turned to
    # the other side: at +-28 deg of yaw it is outside the 90 deg picture), each rescored
    # every tick: the model's cost of all of them fits the budget
    seen_at_least = 3 if r["daemon"].mount == "static" else 2
    assert all(3 >= len(x["faces"]) >= seen_at_least for x in faces), [len(x["faces"]) for x in faces]
    assert not [f for x in faces for f in x["faces"] if f.get("fresh") is False or f.get("heard") is False]


def test_busy_worker_drops_snapshots_instead_of_queueing(tmp_path):
    """Ticks every 40 ms on the slow CPU's profile, where one face and a detected frame cost
    2-3 intervals: a tick due while the worker is busy waits (late) and is scored the moment
    the worker is free, with the buffer as it is then; one more due meanwhile is dropped and
    counted. Only one snapshot is ever in flight, and what is scored is fresh."""
    interval, dur, step = 0.04, 4.0, 0.005
    peak = []
    sample = tuple((k * step, lambda d: peak.append(d.in_flight)) for k in range(int(dur / step)))
    r = run_sim(tmp_path, duration=dur, at=sample, asd={"interval_s": interval})
    summary, seen = r["summary"], r["seen"]                # what `gazed bench daemon` prints; the events
    assert max(peak) == 1
    scored = seen.scored
    assert summary["scored"] == len(scored) > (dur - 1.0) / 0.2          # ~1 a face's scoring (<0.2 s)
    assert summary["dropped_snapshots"] > summary["scored"]
    # every scoring but the first began from a tick that came due while the worker was busy
    # (at the end one more may be under way, its result dropped by the stop, and one waiting)
    assert len(scored) - 1 <= summary["late_ticks"] == seen.ticks["late"] <= len(scored) + 1
    lat = [e.latency_s for e in scored]
    own = [e.timings["total"] / 1000 for e in scored]
    assert min(lat) > interval                             # the premise: a tick costs more than the interval
    # beyond the scorer's own time a snapshot waits for nothing (a queue would make this grow,
    # tick after tick, by what a scoring costs over the 40 ms)
    assert max(x - y for x, y in zip(lat, own)) < 1e-6
    # ... and the worker is never idle while a tick waits: each scoring begins as the last one ends
    starts = np.array([e.t - e.latency_s for e in scored])
    ends = np.array([e.t for e in scored])
    assert np.allclose(starts[1:], ends[:-1], atol=1e-6)
    # what is scored is fresh: the snapshot's newest frame is the one in when its scoring began
    age = starts - np.array([e.snapshot_t for e in scored])
    assert age.min() >= -1e-6 and age.max() < 1 / 25 + 1e-6, age
    faces = [x for x in r["record"] if x["type"] == "faces"]
    assert len(faces) == summary["scored"]


# ---- real time: one run of the demo, as a user runs it -------------------------------------

def run_replay(tmp: Path, **sections) -> dict:
    """Run the demo scene through the daemon once; collect record, health, console."""
    assert SCENE.exists() and TRUTH.exists(), "the shipped demo scene is missing"
    cfg = write_config(tmp, **sections)
    sock = tmp / "gazed.sock"
    rec = tmp / "run.jsonl"
    proc = start(["--config", str(cfg), "--dry-run", "--source", str(SCENE), "--record", str(rec)], tmp)
    try:
        health_ok = wait_health(sock, proc)
        mode = os.stat(sock).st_mode & 0o777
        # a malformed and an oversized request, then a normal one: the daemon does not mind
        bad = raw_request(sock, b"{nonsense\n", shut=False)
        huge = raw_request(sock, b"z" * 100_000, shut=False)
        # later: once it has scored 3 s more at its 2 / s (however long that takes here)
        scored = health_ok["scoring"]["scored"]
        health_later = wait_health(sock, proc, pred=lambda h: h["scoring"]["scored"] >= scored + 6)
        rc = proc.wait(timeout=PATIENCE_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    return {"rc": rc, "record": read_record(rec), "truth": json.loads(TRUTH.read_text()),
            "health": health_ok, "health_later": health_later, "bad": bad, "huge": huge,
            "mode": mode, "sock": sock, "stderr": (tmp / "stderr.txt").read_text()}


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    """The product's attention (the paper's sampling), in real time."""
    return run_replay(tmp_path_factory.mktemp("replay"))


def test_replay_ran_to_the_end_cleanly(replay):
    assert replay["rc"] == 0, replay["stderr"][-2000:]
    assert not replay["sock"].exists()                       # socket removed on exit
    assert "Traceback" not in replay["stderr"]
    assert "end of the input" in replay["stderr"]
    # on any machine, however fast: one move at a time, each to the fixation just decided
    # (how many, and whether to the speaker, is the simulated runs' to judge)
    check_moves(replay["record"], at_least=1)


def test_record_rates_and_shapes(replay):
    rec, truth = replay["record"], replay["truth"]
    ts = [r["t"] for r in rec]
    joints = [r for r in rec if r["type"] == "joints"]
    span = joints[-1]["t"] - joints[0]["t"]
    assert span > truth["duration"] - 3
    assert len(joints) / span >= 10.0                        # the 20 Hz sampler, whatever the scorer does
    assert max(np.diff([j["t"] for j in joints])) < 0.5
    faces = [r for r in rec if r["type"] == "faces"]
    # every snapshot this run scored is in the record (as many as it scored by its later health
    # reply, at least), and no more than one a tick
    assert replay["health_later"]["scoring"]["scored"] <= len(faces) <= span / INTERVAL_S + 2
    assert all(isinstance(f["faces"], list) for f in faces)
    three = [f for f in faces if len(f["faces"]) == 3]
    assert len(three) > 0.8 * len(faces)
    for f in three[:5]:
        for face in f["faces"]:
            # (+ "fresh": false / "heard": false when the model was not run on it this tick)
            assert {"id", "box", "score", "decision"} <= set(face) <= {"id", "box", "score", "decision", "fresh", "heard"}
            assert len(face["box"]) == 4 and all(face.get(k, False) is False for k in ("fresh", "heard"))
    assert min(ts) >= 0 and max(ts) <= truth["duration"] + 6  # media time line


def test_health_while_running(replay):
    h = replay["health"]
    for key in ("state", "uptime_s", "scoring", "motion", "capture", "robot", "last_error"):
        assert key in h
    assert healthy(h) and h["robot"]["connected"]          # (a loaded machine: degraded by its scoring rate alone)
    assert replay["mode"] == 0o600
    later = replay["health_later"]
    assert healthy(later)
    s0, s1 = h["scoring"], later["scoring"]
    assert {"dropped_snapshots", "late_ticks", "scored"} <= set(s1)
    # every tick between the two replies is accounted for, however fast this machine scores:
    # scored (late ones too, once the worker was free), or counted dropped (or skipped as
    # stale); +-1 for where the replies fall between ticks, +-2 for a scoring under way and
    # a tick waiting for it at the first reply
    ticks = (later["uptime_s"] - h["uptime_s"]) / INTERVAL_S
    counted = sum(s1[k] - s0[k] for k in ("scored", "dropped_snapshots", "stale_skipped"))
    assert abs(counted - ticks) <= 3, (counted, ticks, s0, s1)
    # the rate it reports is this run's own: never more than one score a tick (+ the window's edge)
    assert 0 < s1["rate_hz"] <= 1 / INTERVAL_S + 0.5, s1
    assert s1["latency_ms"]["p95"] is not None
    assert "skipped_fixations" in later["motion"]
    assert "error" in replay["bad"] and "error" in replay["huge"]


def has_live_input(cfg_path: Path) -> bool:
    from gazed.capture.open import open_live
    from gazed.config import load_config
    from gazed.errors import DeviceError

    try:
        for src in open_live(load_config(cfg_path)):
            src.stop()
        return True
    except DeviceError:
        return False


def test_sigterm_stops_cleanly_and_plays_the_demo_without_a_camera(tmp_path):
    """`gazed --dry-run` alone: no camera or microphone here, so it plays the demo and says so.
    Under a fake systemd: READY=1 once scoring, WATCHDOG=1 pings, STOPPING=1; then SIGTERM."""
    cfg = write_config(tmp_path)
    sock, rec = tmp_path / "gazed.sock", tmp_path / "stop.jsonl"
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(tmp_path / "notify.sock"))
    # read as systemd does, all along: the kernel queues only net.unix.max_dgram_qlen (often 10)
    # datagrams, and on a slow machine more WATCHDOG=1 pings than that come before READY=1
    notify.settimeout(0.05)
    messages: list[str] = []
    done_reading = threading.Event()

    def read_notify():
        while not done_reading.is_set():
            with contextlib.suppress(socket.timeout, BlockingIOError):
                messages.append(notify.recv(4096).decode())

    reader = threading.Thread(target=read_notify, daemon=True)
    reader.start()
    live = has_live_input(cfg)
    args = ["--config", str(cfg), "--dry-run", "--record", str(rec), "--duration", "60"]
    if live:  # a machine with a camera and a microphone would use them: replay instead
        args += ["--source", str(SCENE)]
    env = {"NOTIFY_SOCKET": str(tmp_path / "notify.sock"), "WATCHDOG_USEC": "400000"}
    proc = start(args, tmp_path, env)
    try:
        wait_health(sock, proc)
        # the run-time path is onnxruntime and numpy: torch is never loaded
        maps = Path(f"/proc/{proc.pid}/maps")
        if maps.exists():
            mapped = maps.read_text()
            assert "onnxruntime" in mapped and "libtorch" not in mapped
        # stop it in the middle of a move (the first speaker gets one within seconds)
        wait_until(lambda: query(str(sock))["motion"]["moving"], step=0.02, what="a move under way")
        rc, took = sigterm(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
        done_reading.set()
        reader.join()
    notify.settimeout(0.01)                                  # what the daemon sent before its exit
    while True:
        try:
            messages.append(notify.recv(4096).decode())
        except (socket.timeout, BlockingIOError):
            break
    notify.close()
    err = (tmp_path / "stderr.txt").read_text()
    assert rc == 0, err[-2000:]
    assert took < 2.0
    assert not sock.exists()
    if not live:
        assert "plays the shipped demo scene" in err
    lines = rec.read_text().splitlines()
    records = [json.loads(x) for x in lines]                 # every line complete: flushed
    assert any(r["type"] == "joints" for r in records) and any(r["type"] == "faces" for r in records)
    assert records[-1]["t"] > 1.0
    moves = [r for r in records if r["type"] == "move" and r["event"] in ("start", "end")]
    assert moves and moves[-1]["event"] == "end"            # the current move ended cleanly
    ready = [i for i, m in enumerate(messages) if m.startswith("READY=1")]
    assert ready, messages
    assert sum(m == "WATCHDOG=1" for m in messages) >= 3
    assert messages[-1] == "STOPPING=1"


def test_sigint_with_idle_health_clients_connected_exits_0_quietly(tmp_path):
    """Ctrl-C (SIGINT) as SIGTERM: exit 0 within 2 s, socket removed; health clients that
    connected and never asked are dropped without a traceback in the journal."""
    import signal

    cfg = write_config(tmp_path)
    sock = tmp_path / "gazed.sock"
    proc = start(["--config", str(cfg), "--dry-run", "--source", str(SCENE), "--duration", "60"], tmp_path)
    idle = []
    try:
        wait_health(sock, proc)
        for _ in range(3):
            c = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            c.connect(str(sock))
            idle.append(c)
        query(str(sock))               # answered: the daemon has taken in the idle ones before it
        rc, took = sigterm(proc, sig=signal.SIGINT)
    finally:
        if proc.poll() is None:
            proc.kill()
        for c in idle:
            c.close()
    err = (tmp_path / "stderr.txt").read_text()
    assert rc == 0 and took < 2.0, err[-2000:]
    assert not sock.exists()
    assert "Traceback" not in err and "Exception in callback" not in err, err[-3000:]


# SIGTERM / SIGINT while the daemon starts (before its loop handles them): tests/test_startup_signals.py


# ---- bad input: one line, exit status 2 --------------------------------------------------

def run_cli(args, tmp: Path):
    env = dict(os.environ)
    env.pop("GAZED_CONFIG", None)
    r = subprocess.run([sys.executable, "-m", "gazed", *args], cwd=tmp, env=env,
                       capture_output=True, text=True, timeout=PATIENCE_S)
    return r.returncode, r.stderr


def assert_one_line(rc, err, *words):
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("gazed: error: ")
    for w in words:
        assert w in lines[0], lines[0]


def test_bad_inputs(tmp_path):
    cfg = write_config(tmp_path)
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(os.urandom(4096))
    assert_one_line(*run_cli(["--config", str(cfg), "--dry-run", "--source", "nope.mp4",
                              "--record", str(tmp_path / "r.jsonl")], tmp_path), "nope.mp4", "no such file")
    assert not (tmp_path / "r.jsonl").exists()                 # a failed start leaves no empty record
    assert_one_line(*run_cli(["--config", str(cfg), "--dry-run", "--source", str(junk)], tmp_path), "junk.mp4")
    assert_one_line(*run_cli(["--config", str(write_config(tmp_path, camera={"device": 97}))], tmp_path), "camera 97")
    try:
        import sounddevice  # noqa: F401
        mic = "9999"                       # PortAudio is here: the configured device is the one named
    except OSError:
        mic = "install libportaudio2"
    assert_one_line(*run_cli(["--config", str(write_config(tmp_path, audio={"device": 9999}))], tmp_path),
                    "no audio device", mic)
    # a device the user named is never replaced by the demo, dry run or not
    if not has_live_input(write_config(tmp_path)):
        assert_one_line(*run_cli(["--config", str(write_config(tmp_path, camera={"device": 97})), "--dry-run"],
                                 tmp_path), "camera 97")
    # a failed start leaves an existing record as it was
    kept = tmp_path / "kept.jsonl"
    kept.write_text('{"t": 1.0, "type": "joints", "yaw": 0, "pitch": 0}\n')
    assert_one_line(*run_cli(["--config", str(cfg), "--dry-run", "--source", "nope.mp4", "--record", str(kept)],
                             tmp_path), "nope.mp4")
    assert kept.read_text().startswith('{"t": 1.0')
    assert_one_line(*run_cli(["--config", str(write_config(tmp_path, asd={"interval_s": -1}))], tmp_path), "asd.interval_s")
    assert_one_line(*run_cli(["--config", str(write_config(tmp_path, camera={"mount": "ceiling"}))], tmp_path), "camera.mount")
    assert_one_line(*run_cli(["--config", str(write_config(tmp_path, asd={"workers": 2})), "--dry-run"], tmp_path), "asd.workers")
    bad_sock = write_config(tmp_path, health={"socket": str(tmp_path / "no" / "such" / "dir" / "h.sock")})
    assert_one_line(*run_cli(["--config", str(bad_sock), "--dry-run", "--source", str(SCENE)], tmp_path), "does not exist")
    no_models = write_config(tmp_path, paths={"models_dir": str(tmp_path / "no-models")})
    assert_one_line(*run_cli(["--config", str(no_models), "--dry-run", "--source", str(SCENE)], tmp_path), "no-models")
    assert_one_line(*run_cli(["--config", str(write_config(tmp_path, motion={"controller": "baseline"},
                                                           paths={"models_dir": str(tmp_path / "no-models")})),
                              "--dry-run", "--source", str(SCENE)], tmp_path), "no-models")   # the ASD model, found late
    cfg = write_config(tmp_path)
    assert_one_line(*run_cli(["--config", str(cfg), "--dry-run", "--duration", "-3"], tmp_path), "--duration")
    assert_one_line(*run_cli(["--config", str(cfg), "--dry-run", "--source", str(SCENE),
                              "--record", str(tmp_path / "missing" / "r.jsonl")], tmp_path), "--record")


# ---- in-process, real time: what the daemon hands its scorer; a live camera lost -------------

def build_on(tmp: Path, sources, duration: float, **sections):
    """`build`, wired as `gazed --dry-run` wires it, but on the given capture sources."""
    from gazed import robot as robots
    from gazed.config import load_config
    from gazed.daemon.app import Daemon
    from gazed.daemon.compose import compose, motion_model, scorer_factory
    from gazed.daemon.record import Recorder

    cfg = load_config(write_config(tmp, **sections))
    recorder = Recorder(tmp / "r.jsonl")
    recorder.open()
    parts = compose(cfg, sources=sources, robot=robots.create(cfg, dry_run=True), make_scorer=scorer_factory(cfg),
                    generator=motion_model(cfg), recorder=recorder, mount=cfg.camera.mount)
    return Daemon(cfg, parts, health_socket=str(tmp / "gazed.sock"), duration=duration)


def run_sampling(daemon, sample, period: float) -> int:
    """Run an in-process daemon to its end, calling `sample()` every `period` s meanwhile."""
    async def main():
        async def watch():
            while True:
                sample()
                await asyncio.sleep(period)

        w = asyncio.create_task(watch())
        try:
            return await daemon.run()
        finally:
            w.cancel()

    return asyncio.run(main())


class PausedReplay(Source):
    """A replayed file held at 2.0 s of media time, having delivered 1.0 .. 2.0 s (26 frames
    at 25 fps, 1 s of audio). Its clock is not running, so the daemon's own joint samples (the
    simulated head at rest) are not put on its time line: the pose history is the test's."""

    kind, live = "file", False

    def __init__(self) -> None:
        super().__init__()
        self._stopped = asyncio.Event()

    def open(self) -> None:
        pass

    @property
    def started(self) -> bool:
        return False

    def now(self) -> float:
        return 2.0

    async def run(self, sink) -> None:
        self.stats.state = "running"
        img = np.zeros((48, 64, 3), np.uint8)
        sink.push_audio(AudioChunk(1.0, np.zeros(16000, np.int16), 16000))
        for k in range(26):                               # frames at 1.0 .. 2.0 s (file time)
            sink.push_frame(VideoFrame(1.0 + k / 25, img, k))
        await self._stopped.wait()

    def stop(self) -> None:
        self._stopped.set()


class FirstSnapshot:
    """A stand-in scorer: keeps the snapshots the daemon hands it, finds no face."""

    def __init__(self) -> None:
        self.timings: dict[str, float] = {}
        self.snapshots: list[Snapshot] = []

    def score(self, snapshot: Snapshot) -> list:
        self.snapshots.append(snapshot)
        return []

    def close(self) -> None:
        pass


def scored_snapshot(tmp: Path, mount: str, poses, **sections):
    """The first snapshot the daemon gives its scorer, with `poses` (t, yaw) as the measured
    head poses on the replay's time line; and the daemon (to ask it the pose at a time)."""
    from gazed import robot as robots
    from gazed.config import load_config
    from gazed.daemon.app import Daemon
    from gazed.daemon.compose import compose
    from gazed.daemon.record import Recorder

    tmp.mkdir()
    cfg = load_config(write_config(tmp, **sections))
    scorer = FirstSnapshot()
    parts = compose(cfg, sources=[PausedReplay()], robot=robots.create(cfg, dry_run=True),
                    make_scorer=lambda: scorer, recorder=Recorder(None), mount=mount)
    d = Daemon(cfg, parts, health_socket=str(tmp / "gazed.sock"), duration=PATIENCE_S)
    assert d.pose_at(1.0) is None                          # no encoder reading yet: no pose
    for t, y in poses:
        d.body.history.add(t, y, 0.0)

    async def main():
        run = asyncio.create_task(d.run())
        await until(lambda: scorer.snapshots or run.done(), what="a snapshot scored")
        d.request_stop("one snapshot seen")
        return await run

    assert asyncio.run(main()) == 0
    return scorer.snapshots[0], d


def test_snapshots_carry_the_head_pose_of_each_frame_minus_the_camera_latency(tmp_path):
    poses = [(0.0, 0.0), (1.0, 10.0), (2.0, 30.0)]
    camera = {"mount": "head", "latency_s": 0.25}
    snap, d = scored_snapshot(tmp_path / "head", "head", poses, camera=camera)
    assert len(snap.poses) == len(snap.frames)
    for f, (yaw, _) in zip(snap.frames, snap.poses):      # the pose 0.25 s before each frame
        assert yaw == pytest.approx(d.pose_at(f.t - 0.25)[0])
    assert snap.poses[-1][0] == pytest.approx(25.0)      # 2.0 - 0.25 = 1.75 s -> 25 deg
    snap, _ = scored_snapshot(tmp_path / "static", "static", poses, camera=camera)
    assert snap.frames and snap.poses == ()               # a fixed camera needs no poses


def test_matplotlib_is_deferred_but_still_works():
    """The daemon keeps MediaPipe's unused pyplot import out of memory; real use still works."""
    code = """
import sys
from gazed.daemon.lean import defer_matplotlib
assert defer_matplotlib()
from mediapipe.tasks.python import vision            # imports drawing_utils -> matplotlib.pyplot
assert type(sys.modules["matplotlib"]).__name__ == "_Deferred"
import matplotlib.pyplot as plt
fig = plt.figure()                                    # first real use: the real modules load
assert type(fig).__name__ == "Figure"
import matplotlib
assert type(matplotlib).__name__ == "module" and matplotlib.__version__
print("ok")
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, MPLBACKEND="Agg"))
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_a_camera_lost_mid_run_degrades_the_daemon_and_is_reopened(tmp_path):
    """A live camera (here the demo replayed live, stamped with the monotonic clock) stops
    delivering 3 s in and cannot be reopened at the first two tries (0.5 s, then 1 s, then
    2 s later it can): the daemon keeps running,
    health says degraded with the camera's reason, nothing is decided on the old frames,
    and once the camera is back the daemon scores and decides again."""

    from gazed.capture.file import FileSource
    from gazed.errors import DeviceError

    class FlakyCamera(FileSource):
        kind, live = "camera", True

        def __init__(self):
            super().__init__(SCENE, 16000)
            self.opens, self.lost_at, self.back_at = 0, None, None
            self.armed = False                   # lost only once the daemon has scored (not while it starts)

        def open(self):
            self.opens += 1
            if self.opens in (2, 3):
                raise DeviceError("camera 0 cannot be opened (no such device, or in use)")
            super().open()
            if self.opens == 4:
                self.back_at = time.monotonic()

        def rearm(self):
            super().rearm()
            self._t0 = None                      # the replay starts over, on the live clock

        def emit_frame(self, frame):
            if self.armed and self.lost_at is None and frame.t > 3.0:
                self.lost_at = time.monotonic()
                raise DeviceError("camera 0 stopped delivering frames")
            super().emit_frame(type(frame)(frame.t + self._t0, frame.image, frame.index))

        def emit_audio(self, chunk):
            super().emit_audio(type(chunk)(chunk.t + self._t0, chunk.samples, chunk.rate))

    cam = FlakyCamera()
    cam.open()
    d = build_on(tmp_path, [cam], PATIENCE_S)
    states = []
    mark = {}

    def sample():
        now = time.monotonic()
        health = d.telemetry.report()                                # what `gazed health` says
        states.append((now, health["state"], health["reasons"]))
        scored = health["scoring"]["scored"]
        # a slow machine may still be loading the models 3 s in ("starting", not "degraded"): the
        # camera is lost once the daemon runs
        cam.armed = cam.armed or scored >= 1
        # once the camera is back: six more scores after 2 s (at most one of them snapshotted
        # before), and an "ok" seen; then stop, however long that took here
        if cam.back_at is not None and now > cam.back_at + 2.0:
            mark.setdefault("scored", scored)
            if scored >= mark["scored"] + 6 and any(s == "ok" for t, s, _ in states if t > cam.back_at):
                d.request_stop("seen enough")

    assert run_sampling(d, sample, 0.05) == 0                        # it did not die
    assert cam.lost_at is not None and cam.back_at is not None and cam.stats.reopens == 1
    down = [(s, r) for t, s, r in states if cam.lost_at + 0.2 < t < cam.back_at]
    assert down and all(s == "degraded" and any(x.startswith("camera:") for x in r) for s, r in down)
    after = [(s, r) for t, s, r in states if t > cam.back_at]
    assert ("ok", []) in after, after[-5:]                           # recovered once it scored again
    assert not any(x.startswith("camera:") for x in after[-1][1])
    assert 3.0 < cam.back_at - cam.lost_at < 4.5
    assert d.telemetry.report()["scoring"]["stale_skipped"] >= 3     # ~2.5 s of ticks with old frames
    rec = read_record(tmp_path / "r.jsonl")
    faces_t = [r["t"] + d.t_start for r in rec if r["type"] == "faces"]     # back on the monotonic clock
    assert not [t for t in faces_t if cam.lost_at + 1.0 < t < cam.back_at]  # nothing on stale frames
    assert sum(1 for t in faces_t if t > cam.back_at + 1.0) >= 4            # scoring again

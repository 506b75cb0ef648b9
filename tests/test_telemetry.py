"""The daemon's observers, fed events by hand: the fan-out, the detached wrapper, the
record lines, the console lines, the telemetry's counters, verdict, report and summary.
(The same observers in a running daemon: test_daemon.py.)"""

import asyncio
import json
import logging
import time

import numpy as np
import pytest

from gazed.attention import Choice
from gazed.buffer import RingBuffer
from gazed.capture.base import CaptureStats
from gazed.config import Config
from gazed.daemon import events as ev
from gazed.daemon.console import ConsoleLog
from gazed.daemon.observer import Detached, Observer, Observers
from gazed.daemon.record import Recorder, RecordWriter
from gazed.daemon.telemetry import Telemetry
from gazed.perception.scorer import FaceScore
from gazed.robot.base import RobotStatus, RobotUnavailable


class Clock:
    def __init__(self, t=100.0):
        self.t = t

    def __call__(self):
        return self.t


class Robot:
    def __init__(self, connected=True, detail="simulated head"):
        self.state = RobotStatus(connected, detail)

    def status(self):
        return self.state


class Src:
    kind, live = "camera", True

    def __init__(self, state="running", error=""):
        self.stats = CaptureStats(state=state, error=error)

    def status(self):
        return {"kind": self.kind, "state": self.stats.state}


def telemetry(clock=None, robot=None, sources=None, moving=lambda: False):
    return Telemetry(Config(), robot=robot or Robot(), sources=sources or [Src()], buffer=RingBuffer(1.0, 16000),
                     source_label="camera 0 + microphone", moving=moving, t_start=90.0, clock=clock or Clock())


def choice(face_id=2, yaw=-28.43, pitch=-5.51, top=2, score=2.81, p=0.9, silent=False, held=False):
    return Choice(face_id=face_id, yaw=yaw, pitch=pitch, rel_yaw=yaw, rel_pitch=pitch, probability=p,
                  score=score, silent=silent, held=held, top_face_id=top, top_score=score)


FACES = (FaceScore(2, (10.04, 20.06, 50.0, 60.0), 1.23456, (0.5, 1.5)),
         FaceScore(3, (70.0, 20.0, 90.0, 40.0), -2.0, (-2.0,), fresh=False),
         FaceScore(4, (1.0, 2.0, 3.0, 4.0), -10.0, (-10.0,), heard=False))


def scored(t=11.67, latency=0.08, total=72.34, choice_=None):
    return ev.Scored(t, t - 0.07, FACES, (1.0, -2.0, -10.0), choice_, latency,
                     {"detection": 10.04, "total": total, "faces": 3, "note": "x"})


# ---- the fan-out -------------------------------------------------------------------

def test_every_event_has_its_hook_on_the_base_observer():
    kinds = [c for c in vars(ev).values() if isinstance(c, type) and issubclass(c, ev.Event) and c is not ev.Event]
    assert len(kinds) >= 20 and ev.MoveStarted.hook == "on_move_started"
    hooks = {c.hook for c in kinds}
    assert len(hooks) == len(kinds) and all(callable(getattr(Observer, h, None)) for h in hooks)
    assert hooks == {name for name in vars(Observer) if name.startswith("on_")}


class Seen(Observer):
    def __init__(self):
        self.events = []

    def notify(self, event):
        self.events.append(event)


class Broken(Observer):
    def on_status(self, e):
        raise ValueError("boom")


def test_a_failing_observer_is_logged_once_and_never_stops_the_others(caplog):
    seen = Seen()
    fan = Observers([Broken(), seen])
    with caplog.at_level(logging.DEBUG, logger="gazed.observer"):
        for _ in range(3):
            fan.emit(ev.Status())
    assert len(seen.events) == 3 and fan.failures == 3
    errors = [r for r in caplog.records if r.levelno == logging.ERROR]
    assert len(errors) == 1 and errors[0].exc_info and "Broken failed on Status: ValueError: boom" in errors[0].message
    fan.emit(ev.Ticking())                        # hooks it does not override are no-ops
    assert fan.failures == 3


def test_a_detached_observer_never_holds_up_the_emitter_and_keeps_the_order(caplog):
    class Slow(Observer):
        def __init__(self):
            self.got, self.closed = [], False

        async def on_loop_lag(self, e):          # a network listener: every event awaits
            self.got.append(e.late_s)
            if e.late_s == 1:
                raise RuntimeError("a bug in a listener")
            await asyncio.sleep(0.01)

        async def aclose(self):
            self.closed = True

    async def main():
        slow = Slow()
        fan = Observers([Detached(slow, maxsize=5)])
        t0 = time.monotonic()
        for k in range(8):
            fan.emit(ev.LoopLag(k))
        emit_s = time.monotonic() - t0
        got_meanwhile = list(slow.got)
        await fan.aclose()
        return slow, fan, emit_s, got_meanwhile

    slow, fan, emit_s, meanwhile = asyncio.run(main())
    assert meanwhile == [] and emit_s < 0.01     # eight events emitted, none waited for
    assert slow.got == [0, 1, 2, 3, 4] and next(iter(fan._observers)).dropped == 3   # in order; overflow dropped
    assert slow.closed and fan.failures == 0
    assert any("Slow failed on LoopLag: RuntimeError" in r.message for r in caplog.records)


def test_an_async_observer_inline_is_an_error_not_a_silent_no_op(caplog):
    class Async(Observer):
        async def on_status(self, e):
            pass

    fan = Observers([Async()])
    fan.emit(ev.Status())
    assert fan.failures == 1 and "only behind Detached" in caplog.text


# ---- the record --------------------------------------------------------------------

def test_record_lines_are_todays(tmp_path):
    rec = Recorder(tmp_path / "r.jsonl")
    rec.open()
    w = Observers([RecordWriter(rec)])
    w.emit(scored())
    w.emit(ev.Joints(None, 1.0, 2.0))                 # before the time line: not recorded
    w.emit(ev.Joints(11.7, 1.23456, -2.34567))
    w.emit(ev.Fixation(11.68, choice(), "skip"))
    w.emit(ev.Fixation(11.69, choice(face_id=1), "stay"))
    traj = np.array([[0.004, 1.006], [5.0, 1.5]])
    w.emit(ev.MoveStarted(11.7, 2, "vae", (0.004, 1.006), (-28.434, -5.516), fps=30.0, trajectory=traj))
    w.emit(ev.MoveEnded(12.5, True))
    w.emit(ev.MoveStarted(12.6, 1, "baseline", (1.0, 2.0), (3.0, 4.0), clamped=True))
    w.emit(ev.MoveEnded(12.7, True, stopped="shutdown"))
    w.emit(ev.MoveEnded(12.8, True, aborted="robot gone", error=RobotUnavailable("robot gone")))
    w.emit(ev.MoveEnded(12.9, False, aborted="robot gone"))    # failed before it started: no line
    w.emit(ev.Stopped())
    assert rec._f is None                                      # closed
    lines = (tmp_path / "r.jsonl").read_text().splitlines()
    assert lines == [
        '{"t": 11.6, "type": "faces", "faces": [{"id": 2, "box": [10.0, 20.1, 50.0, 60.0], "score": 1.235, '
        '"decision": 1.0}, {"id": 3, "box": [70.0, 20.0, 90.0, 40.0], "score": -2.0, "decision": -2.0, '
        '"fresh": false}, {"id": 4, "box": [1.0, 2.0, 3.0, 4.0], "score": -10.0, "decision": -10.0, "heard": false}]}',
        '{"t": 11.7, "type": "joints", "yaw": 1.235, "pitch": -2.346}',
        '{"t": 11.68, "type": "fixation", "face_id": 2, "yaw": -28.43, "pitch": -5.51}',
        '{"t": 11.68, "type": "move", "event": "skip", "face_id": 2}',
        '{"t": 11.69, "type": "fixation", "face_id": 1, "yaw": -28.43, "pitch": -5.51}',
        '{"t": 11.7, "type": "move", "event": "start", "face_id": 2, "controller": "vae", "from": [0.0, 1.01], '
        '"to": [-28.43, -5.52], "trajectory": {"fps": 30.0, "yaw": [0.0, 5.0], "pitch": [1.01, 1.5]}}',
        '{"t": 12.5, "type": "move", "event": "end"}',
        '{"t": 12.6, "type": "move", "event": "start", "face_id": 1, "controller": "baseline", "from": [1.0, 2.0], '
        '"to": [3.0, 4.0]}',
        '{"t": 12.7, "type": "move", "event": "end", "stopped": "shutdown"}',
        '{"t": 12.8, "type": "move", "event": "end", "aborted": "robot gone"}',
    ]
    assert all(json.loads(x) for x in lines)


# ---- the console -------------------------------------------------------------------

def test_console_lines_are_todays(caplog):
    tel = telemetry()
    fan = Observers([tel, ConsoleLog(tel)])
    with caplog.at_level(logging.DEBUG, logger="gazed"):
        fan.emit(ev.Stopping("early"))                     # not announced yet: nothing said
        fan.emit(ev.Running("file x.mp4", "simulated head", "vae", "static", "/tmp/h.sock"))
        fan.emit(ev.Ready(1.456))
        fan.emit(ev.Fixation(11.67, choice(), "move"))
        fan.emit(ev.Fixation(12.17, choice(yaw=-28.3, pitch=-5.6, score=2.65), "skip"))
        fan.emit(ev.Fixation(14.62, choice(score=0.04), "stay"))
        fan.emit(ev.Fixation(15.0, choice(face_id=1, top=2, score=-0.5, p=0.12), "unavailable", "qi: lost"))
        fan.emit(ev.Fixation(16.0, choice(held=True, silent=True), "move"))
        fan.emit(ev.Fixation(17.0, choice(silent=True, score=-1.5, p=0.33), "move"))
        fan.emit(ev.NoFixation(3.5, "no face"))
        fan.emit(ev.Tick("dropped"))
        fan.emit(ev.Tick("missed", 3))
        fan.emit(ev.ScoreError("scoring", ValueError("bad")))
        fan.emit(ev.MoveEnded(18.0, True, aborted="gone", error=RobotUnavailable("gone")))
        fan.emit(ev.InputEnded("file x.mp4"))
        fan.emit(ev.Stopping("end of the input"))
    msgs = [r.getMessage() for r in caplog.records if r.name == "gazed"]
    assert msgs == [
        "gazed running: source file x.mp4, robot simulated head, controller vae, camera mount static, health /tmp/h.sock",
        "first snapshot scored 1.46 s after start: ready",
        "t= 11.67 speaker: face 2 (+2.81) -> fixation yaw  -28.4 pitch   -5.5: move",
        "t= 12.17 speaker: face 2 (+2.65) -> fixation yaw  -28.3 pitch   -5.6: skip (moving)",
        "t= 14.62 speaker: face 2 (+0.04) -> fixation yaw  -28.4 pitch   -5.5: stay (already on that face)",
        "t= 15.00 speaker: face 2 (-0.50), sampled face 1 (score -0.50, p 0.12) -> fixation yaw  -28.4 pitch   -5.5: "
        "no move (robot unavailable: qi: lost)",
        "t= 16.00 silence: holding on face 2 -> fixation yaw  -28.4 pitch   -5.5: move",
        "t= 17.00 silence: sampled face 2 (score -1.50, p 0.33) -> fixation yaw  -28.4 pitch   -5.5: move",
        "t=  3.50 no face: the head stays",
        "tick dropped: the worker is still busy with an older one",
        "scoring failed: scoring: ValueError: bad",
        "move aborted: gone",
        "end of file x.mp4",
        "stopping (end of the input)",
    ]
    assert tel.last_error == "robot: gone" and tel.dropped == 4 and tel.score_errors == 1


def test_the_status_line_and_the_summary_line(caplog):
    clock = Clock()
    tel = telemetry(clock)
    fan = Observers([tel, ConsoleLog(tel)])
    with caplog.at_level(logging.INFO, logger="gazed"):
        fan.emit(ev.Running("s", "r", "vae", "static", "h"))
        fan.emit(ev.Status())
        fan.emit(ev.Joints(1.0, -28.04, -5.26))
        fan.emit(ev.Ready(1.5))
        fan.emit(scored(choice_=choice()))
        fan.emit(ev.Fixation(11.7, choice(), "skip"))
        fan.emit(ev.Status())
        fan.emit(ev.Finished())
    msgs = [r.getMessage() for r in caplog.records if r.name == "gazed" and not r.getMessage().startswith(("t=", "first"))]
    assert msgs[1] == "status: starting; scoring 0.0/s (n/a), dropped 0; moves 0, skipped 0; head n/a; " \
                      "capture camera running; robot ok"
    assert msgs[2] == "status: ok; scoring 0.1/s (p50 80 ms p95 80 ms), dropped 0; moves 0, skipped 1; " \
                      "head -28.0/-5.3; capture camera running; robot ok"
    summary = dict(kv.split("=", 1) for kv in msgs[3].removeprefix("summary: ").split())
    assert list(summary) == list(tel.summary())


# ---- the books ---------------------------------------------------------------------

REPORT_KEYS = {
    "state": None, "reasons": None, "uptime_s": None, "source": None,
    "scoring": ["rate_hz", "latency_ms", "scored", "dropped_snapshots", "late_ticks", "stale_skipped", "errors",
                "first_score_s", "stages_ms"],
    "motion": ["controller", "moves", "skipped_fixations", "stays", "clamped", "moving", "head"],
    "capture": ["sources", "buffer"],
    "robot": ["connected", "detail", "reconnects", "last_error"],
    "process": ["cpu_percent", "loop_lag_ms_p95", "rss_mb"],
    "last_error": None,
}
SUMMARY_KEYS = ["ran_s", "scored", "scoring_rate_hz", "dropped_snapshots", "late_ticks", "latency_ms_p50",
                "latency_ms_p95", "scorer_ms_p50", "scorer_ms_p95", "first_score_s", "cpu_percent_one_core",
                "cpu_percent_steady", "rss_mb_peak", "loop_lag_ms_p95", "loop_lag_ms_max", "moves",
                "skipped_fixations", "stays", "frames_dropped", "audio_overruns"]


def test_report_and_summary_keys_and_counts():
    clock = Clock()
    tel = telemetry(clock, moving=lambda: True)
    before = tel.report()
    assert {k: list(v) if isinstance(v, dict) else None for k, v in before.items()} == REPORT_KEYS
    assert before["state"] == "starting" and before["motion"]["head"] is None
    assert before["scoring"]["latency_ms"] == {"p50": None, "p95": None, "last": None}
    assert list(tel.summary()) == SUMMARY_KEYS
    for e in [ev.Started(), ev.Ticking(), ev.Joints(None, 1.234, 2.345), ev.Tick("late"), ev.Tick("dropped"),
              ev.Tick("missed", 2), ev.Tick("stale"), ev.Ready(1.234), scored(latency=0.1), scored(latency=0.2),
              ev.Fixation(1, choice(), "skip"), ev.Fixation(1, choice(), "stay"), ev.Fixation(1, choice(), "move"),
              ev.MoveStarted(1, 2, "vae", (0, 0), (1, 1), clamped=True), ev.LoopLag(0.004)]:
        tel.notify(e)
    r = tel.report()
    s = r["scoring"]
    assert (s["scored"], s["dropped_snapshots"], s["late_ticks"], s["stale_skipped"], s["first_score_s"]) == (2, 3, 1, 1, 1.23)
    assert s["latency_ms"]["last"] == 200.0 and s["stages_ms"] == {"detection": 10.0, "total": 72.3, "faces": 3}
    assert r["motion"] == {"controller": "vae", "moves": 1, "skipped_fixations": 1, "stays": 1, "clamped": 1,
                           "moving": True, "head": [1.23, 2.35]}
    assert r["uptime_s"] == 10.0 and r["state"] == "ok" and r["process"]["loop_lag_ms_p95"] == 4.0
    summ = tel.summary()
    assert (summ["moves"], summ["skipped_fixations"], summ["stays"], summ["scorer_ms_p50"]) == (1, 1, 1, 72.3)
    assert summ["latency_ms_p50"] == pytest.approx(150.0)


def test_health_verdict():
    clock = Clock()
    robot = Robot()
    cam = Src()
    tel = telemetry(clock, robot=robot, sources=[cam])
    assert tel.health_state() == ("starting", [])
    tel.notify(ev.Ready(1.0))
    tel.notify(scored())
    assert tel.health_state() == ("ok", [])
    clock.t += 3.5                                            # nothing scored for 3 s
    assert tel.health_state() == ("degraded", ["scoring: nothing scored for 3.5 s"])
    tel.notify(ev.StopRequested("signal SIGTERM"))            # stopping: no scoring verdict
    assert tel.health_state() == ("ok", [])
    robot.state = RobotStatus(False, "")
    cam.stats.state, cam.stats.error = "failed", "camera 0 stopped delivering frames"
    assert tel.health_state() == ("degraded", ["robot: not connected", "camera: camera 0 stopped delivering frames"])
    robot.state = RobotStatus(True, "qi")
    tel.notify(ev.JointsLost("read timed out"))
    assert tel.health_state()[1][0] == "robot: read timed out"
    tel.notify(ev.Joints(2.0, 0.0, 0.0))
    assert not any(x.startswith("robot") for x in tel.health_state()[1])


def test_a_slow_cpu_degrades_once_steady_unless_the_input_is_lost():
    clock = Clock()
    cam = Src()
    tel = telemetry(clock, sources=[cam])
    tel.notify(ev.Ticking())
    tel.ticking_since = clock.t - 20                          # the ticks began 20 s ago (on its clock)
    tel.notify(ev.Ready(1.0))
    for _ in range(5):                                        # 1 / 2 s; 2 / s wanted
        tel.notify(scored())
        clock.t += 2.0
    clock.t -= 2.0
    assert tel.health_state() == ("degraded", ["scoring: 0.5/s of 2.0/s, the CPU cannot keep up"])
    cam.stats.state = "reopening"
    assert tel.health_state() == ("ok", [])


def test_move_errors_become_the_last_error():
    tel = telemetry()
    tel.notify(ev.MoveEnded(1.0, True, stopped="shutdown"))
    assert tel.last_error == ""
    tel.notify(ev.MoveEnded(1.0, True, aborted="ValueError: nan", error=ValueError("nan")))
    assert tel.last_error == "move: ValueError: nan"
    tel.notify(ev.ScoreError("deciding", KeyError("x")))
    assert tel.last_error == "deciding: KeyError: 'x'" and tel.score_errors == 1
    tel.notify(ev.TaskFailed("capture", OSError("gone")))
    assert tel.last_error == "capture: gone"


def test_the_autonomous_life_hand_over_in_health():
    robot = Robot()
    tel = telemetry(robot=robot)
    tel.notify(ev.Ready(1.0))
    tel.notify(scored())
    assert "autonomous_life" not in tel.report()["robot"]                 # a robot without one: no key
    life = {"mode": "pause", "state": "solitary", "found": {}, "changed": ["BasicAwareness paused"], "error": ""}
    robot.state = RobotStatus(True, "qi", autonomy=life)
    assert tel.report()["robot"]["autonomous_life"] == life and tel.health_state() == ("ok", [])
    robot.state = RobotStatus(True, "qi", autonomy={**life, "error": "BackgroundMovement disabled: timeout"})
    assert tel.health_state() == ("degraded", ["robot: autonomous life: BackgroundMovement disabled: timeout"])

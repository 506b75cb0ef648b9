"""The asyncio application: one loop, a few long-lived tasks, one clean shutdown.

    capture tasks --push--> RingBuffer, and the mono audio --> Hearing (voice activity)
    microphone channels (the world, the Nao) --> a direction source (its own thread) --> Hearing
    score ticker (every asd.interval_s) --snapshot--> the scoring worker (one thread)
        -> faces + scores -> the map of people -> the policy -> fixation -> motion task -> Robot
    the voice starting or stopping, a new direction, a move ended, every 0.1 s
        -> the policy ("group") -> a new target only -> motion task
    joints sampler (20 Hz) -> pose history;  status tick;  watchdog
    every step --event--> observers: Telemetry (counters, health, summary),
                          RecordWriter (--record), ConsoleLog (the console)

The daemon orchestrates; the observers keep the books (`gazed.daemon.observer`,
after pipecat's task observer): the loops emit typed events
(`gazed.daemon.events`) and never count, format or log what happened
themselves. The health socket answers from `Telemetry.report`, never waiting
on the robot or the scorer.

Real time first: a tick due while the worker is still busy is not queued; it
is scored as soon as the worker is free, with the buffer as it is then (so the
robot reacts to now), and counted late. Only a second tick due before that
happens is dropped (and counted). The scorer itself keeps its ticks within the
interval on a slow or busy CPU (`SpeakerScorer`, `asd.budget_fraction`), and a
fixation that arrives during a move is skipped and counted. The lifecycle
follows aiohttp's runner (start everything, wait for a stop reason, tear down
in reverse order with timeouts).

Why a thread for the scorer: onnxruntime and MediaPipe run in C++ with the GIL
released, so a thread scores while the loop keeps streaming set-points; a
process would have to pickle about a second of frames per tick, and the scorer
keeps face tracks between ticks, which lives naturally in one object
(docs/daemon.md measures both).
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import dataclasses
import functools
import signal
from typing import TYPE_CHECKING, Any, Callable, Protocol, Sequence

import numpy as np

from gazed.attention import Choice, decision_score, should_move
from gazed.attention.people import ColourHistogram, PeopleMap, View
from gazed.attention.policy import Evidence, Heading, Voice, make_policy
from gazed.buffer import RingBuffer
from gazed.capture.base import Source
from gazed.capture.supervisor import supervise
from gazed.clock import MONOTONIC, Clock
from gazed.config import Config
from gazed.daemon import events as ev
from gazed.daemon import procinfo, sdnotify
from gazed.daemon.console import ConsoleLog
from gazed.daemon.observer import Observer, Observers
from gazed.daemon.record import Recorder, RecordWriter
from gazed.daemon.telemetry import Telemetry
from gazed.daemon.worker import WorkerThread
from gazed.errors import ConfigError
from gazed.frames import AudioChunk, Snapshot, VideoFrame
from gazed.health.server import HealthServer
from gazed.hearing import Direction, DirectionSource, Hearing, to_robot
from gazed.motion.pose_history import PoseHistory
from gazed.robot.base import JointLimits, Robot, RobotUnavailable

if TYPE_CHECKING:
    from gazed.motion.trajectory import Trajectory
    from gazed.perception.scorer import FaceScore

JOINTS_HZ = 20.0          # measured head angles into the record (>= 10 / s)
SETTLE_TOL_DEG = 1.0      # a trajectory has ended once the head is this close to its end ...
SETTLE_MAX_S = 0.3        # ... or this long after its last sample (servo lag)
WATCHDOG_STALL_S = 20.0   # a scoring still running after this long: stop pinging systemd's watchdog
REOPEN_MAX_S = 10.0       # a lost camera / microphone is reopened after 0.5 s, doubling up to this
STALE_S = 1.0             # a newest frame older than this: no snapshot is scored (input lost)
DRAIN_S = 4.0             # at the end of a file: time allowed for the last score and move
ATTEND_S = 0.1            # the "group" policy looks at its evidence at least this often
SPEED_SPAN_S = 0.1        # the head's speed at a frame: over this span of the pose history
HEADING_OF = 3            # the voice's direction: the newest estimate, once another of the last this many agrees
HEADING_SPAN_S = 0.6      # ... and is no older than this


class Scorer(Protocol):
    """What the daemon needs of a scorer (`gazed.perception.scorer.SpeakerScorer`)."""

    timings: dict[str, float]        # the last call's stages, ms (and counts)

    def score(self, snapshot: Snapshot) -> list[FaceScore]: ...

    def close(self) -> None: ...


class Generator(Protocol):
    """What the daemon needs of a motion model (`gazed.motion.generator.MotionGenerator`)."""

    def generate(self, yaw_deg: float, pitch_deg: float, *, start: tuple[float, float] | None = None,
                 limits: JointLimits | None = None) -> Trajectory: ...


def check_config(config: Config) -> None:
    """What the config may say that this daemon cannot do (a one-line `ConfigError`)."""
    if config.asd.interval_s > config.asd.buffer_seconds:
        raise ConfigError(f"asd.interval_s = {config.asd.interval_s:g} is longer than asd.buffer_seconds = "
                          f"{config.asd.buffer_seconds:g}: frames between buffers would never be scored")


class Daemon:
    """Wires the stages; `run()` returns the exit status (0 on a clean stop).

    `observers` are told every event after the daemon's own (telemetry, the
    record, the console): a later listener, such as an operator console, is one
    more `Observer` (wrapped in `observer.Detached` if it may be slow)."""

    def __init__(self, config: Config, *, sources: list[Source], robot: Robot,
                 make_scorer: Callable[[], Scorer], generator: Generator | None,
                 recorder: Recorder, mount: str, health_socket: str,
                 duration: float | None = None, source_label: str = "",
                 pose_listeners: Sequence[Callable[[float, float], None]] = (),
                 observers: Sequence[Observer] = (), directions: DirectionSource | None = None,
                 make_generator: Callable[[], Generator] | None = None, clock: Clock = MONOTONIC,
                 pool: WorkerThread | None = None) -> None:
        check_config(config)
        self.config = config
        self.clock = clock                        # every part's one clock (`gazed.clock`): the loop's time
        self._sources = sources
        self.robot = robot
        self.make_scorer = make_scorer
        self.generator = generator
        self.make_generator = make_generator      # the VAE, when an operator switches to it (gazed.daemon.operator)
        self.recorder = recorder
        self.mount = mount
        self.pose_listeners = tuple(pose_listeners)   # told each measured pose, relative to the start
        self.duration = duration
        self.source_label = source_label or ", ".join(s.kind for s in sources)
        self.buffer = RingBuffer(config.asd.buffer_seconds, config.audio.rate)
        self.attention, self.policy = make_policy(config.attention, config.camera, mount,
                                                  min_confidence=config.hearing.min_confidence)
        self.people = PeopleMap.from_config(config.attention, config.camera.hfov_deg)
        self.appearance = ColourHistogram()
        self.hearing = Hearing(config.hearing, config.audio.rate, directions, clock=clock)
        # more listeners of what the camera and microphone give (the web console, --record-media),
        # called on the loop as each frame / chunk arrives; and services started and closed with
        # the daemon (`start()` / `close()` coroutines: the web console's server)
        self.frame_listeners: list[Callable[[VideoFrame], None]] = []
        self.audio_listeners: list[Callable[[AudioChunk], None]] = []
        self._ears = _Ears(self)
        self.pool = pool if pool is not None else WorkerThread("gazed-score")   # (gazed.sim: on the clock)
        self.scorer: Scorer | None = None
        self._file = next((s for s in sources if not s.live), None)
        self.t_start = clock()

        self.telemetry = Telemetry(config, robot=robot, sources=sources, buffer=self.buffer, clock=clock,
                                   source_label=self.source_label, moving=self._moving, t_start=self.t_start,
                                   hearing=self.hearing, people=self._people_view)
        self.observers = Observers([self.telemetry, RecordWriter(recorder), ConsoleLog(self.telemetry), *observers])
        self.health = HealthServer(health_socket, self.telemetry.report)
        self.services: list[Any] = []          # started and closed with the daemon: the web console
        self.paused = False                       # an operator paused the autonomous head
        self.move_by_operator = False             # the current move is an operator's
        self._cancel_reason = "shutdown"          # why a move task was cancelled

        # state the loops act on
        self.in_flight = 0
        self.head: tuple[float, float] | None = None
        self.initial: tuple[float, float] = (0.0, 0.0)
        self.poses = PoseHistory(maxlen=int(JOINTS_HZ * 10))   # the last 10 s of measured poses
        self._ready = False                       # a snapshot has been scored
        self._move: asyncio.Task | None = None
        self._tasks: list[asyncio.Task] = []
        self._scoring: set[asyncio.Task] = set()      # the tick being scored (at most one)
        self._tick_waiting = False                # a tick came due while the worker was busy
        self._in_flight_since: float | None = None
        self._stop = asyncio.Event()
        self._stop_reason = ""
        self._fatal: BaseException | None = None
        # what the policy knows between scored snapshots
        self._faces: Sequence[FaceScore] = ()
        self._faces_t: float | None = None
        self._faces_pose: tuple[float, float] = (0.0, 0.0)
        self._size = (config.camera.width, config.camera.height)
        self._face_people: dict[int, int] = {}
        self._heading: Heading | None = None
        self._directions: collections.deque[Direction] = collections.deque(maxlen=HEADING_OF)
        self._commanded: tuple | None = None     # the target of the last move (or "stay")
        self._skipped: tuple | None = None       # a new target skipped during a move

    def _emit(self, event: ev.Event) -> None:
        self.observers.emit(event)

    @property
    def sources(self) -> list[Source]:
        """The capture sources, as given (the telemetry reports on the same ones)."""
        return self._sources

    # ---- time lines ------------------------------------------------------------
    def now(self) -> float:
        """Now on the record's time line: media time for a file, else time since start."""
        return self._file.now() if self._file is not None else self.clock() - self.t_start

    def to_record_t(self, t_source: float) -> float:
        return t_source if self._file is not None else t_source - self.t_start

    def pose_at(self, t: float) -> tuple[float, float] | None:
        """The measured head pose at record time `t` (interpolated; the newest if later)."""
        pose = self.poses.at(t)
        return self.head if pose is None else pose

    # ---- run -------------------------------------------------------------------
    async def run(self) -> int:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, self.request_stop, f"signal {signal.Signals(sig).name}")
        self._emit(ev.Started())
        await self.health.start()
        try:
            for service in self.services:
                await service.start()
            await self._start(loop)
            await self._stop.wait()
            self._emit(ev.Stopping(self._stop_reason))
        finally:
            await self._shutdown()
        if self._fatal is not None:
            raise self._fatal
        return 0

    def request_stop(self, reason: str) -> None:
        if not self._stop.is_set():
            self._stop_reason = reason
            self._stop.set()
            self._emit(ev.StopRequested(reason))

    def _fail(self, err: BaseException) -> None:
        if self._fatal is None:
            self._fatal = err
        self.request_stop(f"error: {err}")

    async def _start(self, loop: asyncio.AbstractEventLoop) -> None:
        await self.robot.connect(required=False)
        with contextlib.suppress(RobotUnavailable):
            self.head = self.initial = await self.robot.read_joints()
            self._emit(ev.Joints(None, *self.head))
        self._spawn(self._capture(), "capture")              # fill the buffer while the models load
        scorer_ready = asyncio.wrap_future(self.pool.submit(self.make_scorer))
        self._spawn(self._joints_loop(), "joints")
        self._spawn(self._score_loop(scorer_ready), "score")
        self.hearing.start(loop, self._on_direction)
        self._spawn(self._attend_loop(), "attend")   # (a no-op under "paper"; an operator may switch)
        self._spawn(self._status_loop(), "status")
        if (iv := sdnotify.watchdog_interval()) is not None:
            self._spawn(self._watchdog_loop(iv), "watchdog")
        if self.duration is not None:
            loop.call_later(self.duration, self.request_stop, f"--duration {self.duration:g} s reached")

    def _announce(self) -> None:
        """The first console line, once the models are loaded: a startup failure before it
        (a missing model, say) stays the CLI's single error line."""
        self._emit(ev.Running(self.source_label, self.robot.status().detail or type(self.robot).__name__,
                              self.config.motion.controller, self.mount, str(self.health.path)))

    def _spawn(self, coro, name: str) -> asyncio.Task:
        task = asyncio.create_task(coro, name=name)
        self._tasks.append(task)
        task.add_done_callback(self._task_done)
        return task

    def _task_done(self, task: asyncio.Task) -> None:
        if task.cancelled():
            return
        err = task.exception()
        if err is not None:
            self._emit(ev.TaskFailed(task.get_name(), err))
            self._fail(err)

    # ---- capture ---------------------------------------------------------------
    async def _capture(self) -> None:
        # a live camera or microphone that goes away is reopened with back-off, the daemon
        # degraded meanwhile; a file's failure or end ends the run
        runs = [asyncio.create_task(
            supervise(s, self._ears, self._stop, retry_max_s=REOPEN_MAX_S) if s.live
            else s.run(self._ears), name=f"capture-{s.kind}") for s in self.sources]
        try:
            for fut in asyncio.as_completed(runs):
                await fut           # a source that fails raises here (one-line GazedError)
                if self._file is not None:
                    break
        finally:
            for s in self.sources:
                s.stop()
            for r in runs:          # whatever ended this task, no source task outlives it
                r.cancel()
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(asyncio.gather(*runs, return_exceptions=True), 0.5)
        if self._file is not None and not self._stop.is_set():
            self._emit(ev.InputEnded(self.source_label))
            await self._drain()
            self.request_stop("end of the input")

    def _moving(self) -> bool:
        return self._move is not None and not self._move.done()

    async def _drain(self) -> None:
        """Let the last scoring and the current move finish (bounded)."""
        deadline = self.clock() + DRAIN_S
        while self.clock() < deadline and (self.in_flight or self._moving()):
            await asyncio.sleep(0.05)

    # ---- scoring -----------------------------------------------------------------
    async def _score_loop(self, scorer_ready: asyncio.Future) -> None:
        self.scorer = await scorer_ready
        self._announce()
        while not self.buffer.is_full():
            await asyncio.sleep(0.01)
        interval = self.config.asd.interval_s
        self._emit(ev.Ticking())
        next_t = self.clock()
        while not self._stop.is_set() and not (self._file is not None and self._file.stats.state == "ended"):
            # busy, or just done with its done-callback (`_score_done`) about to score the
            # waiting tick: either way the worker is spoken for
            if self.in_flight or self._tick_waiting:
                if self._tick_waiting:
                    self._emit(ev.Tick("dropped"))    # a tick already waits for the worker: this one is replaced
                else:
                    self._tick_waiting = True     # scored as soon as the worker is free (_score_done)
                    self._emit(ev.Tick("late"))
            else:
                self._start_scoring()
            next_t += interval
            late = self.clock() - next_t
            if late > interval / 2:     # the loop itself stalled: the ticks it missed are drops too
                missed = int(late // interval) + 1
                self._emit(ev.Tick("missed", missed))
                next_t += missed * interval
            await asyncio.sleep(max(0.0, next_t - self.clock()))

    def _start_scoring(self) -> None:
        """Score the buffer as it is now on the worker (the caller knows it is free)."""
        if self._input_stale():
            self._emit(ev.Tick("stale"))      # the camera is gone: decide nothing on old frames
            return
        self._in_flight_since = self.clock()
        self.in_flight += 1
        task = asyncio.create_task(self._score(self._snapshot()), name="score-one")
        self._scoring.add(task)
        task.add_done_callback(self._score_done)

    def _score_done(self, task: asyncio.Task) -> None:
        """A tick's task ended: forget it; an error after the scorer (attention, the record)
        is counted and reported like a scorer's, never left unretrieved."""
        self._scoring.discard(task)
        if self._tick_waiting and not self._stop.is_set() and not task.cancelled():
            self._tick_waiting = False
            self._start_scoring()
        if task.cancelled():
            return
        err = task.exception()
        if err is not None:
            self._emit(ev.ScoreError("deciding", err))

    def _input_stale(self) -> bool:
        """The newest frame is older than STALE_S on its source's clock (a live device lost)."""
        newest = self.buffer.newest_t
        if newest is None:
            return True
        now = self._file.now() if self._file is not None else self.clock()
        return now - newest > STALE_S

    def _snapshot(self) -> Snapshot:
        """The buffer now; for a head-mounted camera with the head's pose at each frame,
        so the scorer can follow faces through the head's own moves."""
        snap = self.buffer.snapshot()
        if self.mount != "head" or not snap.frames or not len(self.poses):
            return snap
        lag = self.config.camera.latency_s
        poses = tuple(self.pose_at(self.to_record_t(f.t) - lag) or (0.0, 0.0) for f in snap.frames)
        return dataclasses.replace(snap, poses=poses)

    async def _score(self, snap: Snapshot) -> None:
        t0 = self.clock()
        scorer = self.scorer
        try:
            assert scorer is not None             # (ticks start once it is loaded)
            faces = await asyncio.wrap_future(self.pool.submit(scorer.score, snap))
        except Exception as err:  # one bad tick must not stop a daemon that runs for hours
            self._emit(ev.ScoreError("scoring", err))
            return
        finally:
            self.in_flight -= 1
            self._in_flight_since = None
        if self._stop.is_set():
            return
        snapshot_t = self.to_record_t(snap.t)
        h, w = snap.frames[-1].image.shape[:2] if snap.frames else (self.config.camera.height, self.config.camera.width)
        exposed = snapshot_t - self.config.camera.latency_s
        pose = self.pose_at(exposed) or (0.0, 0.0)
        self._see(faces, snap, (w, h), pose, snapshot_t, exposed)
        choice = self.policy.choose(self._evidence(scored=True))
        latency = self.clock() - t0
        n = self.attention.score_frames
        t = self.now()
        self._emit(ev.Scored(t, snapshot_t, tuple(faces), tuple(decision_score(f, n) for f in faces),
                             choice, latency, dict(scorer.timings), people=tuple(self.people.view(snapshot_t))))
        if not self._ready:
            self._first_scored()
        self._decide(t, choice, faces)

    def _see(self, faces: Sequence[FaceScore], snap: Snapshot, size: tuple[int, int], pose: tuple[float, float],
             t: float, exposed: float) -> None:
        """The map of people from a scored snapshot's faces, seen with the head at `pose`."""
        base = pose if self.mount == "head" else self.initial
        image = snap.frames[-1].image if snap.frames else None
        looks = [self.appearance.describe(image, f.box) for f in faces] if image is not None else None
        who = self.people.update(faces, size, base, t, speed_dps=self._speed_at(exposed), appearances=looks,
                                 view_now=self._view(size))
        self._faces, self._faces_t, self._faces_pose, self._size = tuple(faces), t, pose, size
        self._face_people = {tid: p.id for tid, p in who.items()}

    def _speed_at(self, t: float) -> float:
        """The head's fastest speed (deg/s) over the newest half of the buffer before record
        time `t` (0 for a fixed camera): a box at the newest frame may have been detected then
        and carried over by the head's rotation, so the whole span must be still to trust it."""
        if self.mount != "head":
            return 0.0
        span = max(SPEED_SPAN_S, self.config.asd.interval_s + SPEED_SPAN_S)
        ts = [t - span + k * SPEED_SPAN_S for k in range(int(round(span / SPEED_SPAN_S)) + 1)]
        poses = [self.pose_at(x) for x in ts]
        fastest = 0.0
        for a, b in zip(poses, poses[1:]):
            if a is not None and b is not None:
                fastest = max(fastest, ((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2) ** 0.5 / SPEED_SPAN_S)
        return float(fastest)

    def _view(self, size: tuple[int, int] | None = None) -> View:
        """What the camera sees now."""
        w, h = size or self._size
        pose = (self.head or (0.0, 0.0)) if self.mount == "head" else self.initial
        return View(pose, w, h, self.config.camera.hfov_deg)

    def _people_view(self) -> list[dict[str, Any]]:
        return self.people.view(self.now())

    def _evidence(self, scored: bool) -> Evidence:
        v = self.hearing.voice()
        voice = Voice(None) if v is None else Voice(v.speaking, None if v.since is None else self.to_record_t(v.since),
                                                     v.prob)
        return Evidence(self.now(), self.head or (0.0, 0.0), faces=self._faces, faces_t=self._faces_t,
                        size=self._size, pose=self._faces_pose, initial=self.initial, people=self.people,
                        face_people=self._face_people, voice=voice, heading=self._heading,
                        directions=self.hearing.doa_state, view=self._view(), moving=self._moving(), scored=scored)

    # ---- hearing -------------------------------------------------------------------------
    def _heard(self, chunk: AudioChunk) -> None:
        """A mono block, as it arrives: the voice activity; speech starting or stopping is news."""
        if self.hearing.hear(chunk):
            self._attend()

    def _on_direction(self, d: Direction) -> None:
        """A direction of arrival (on the loop): into the robot frame with the head's pose then."""
        t = self.to_record_t(d.t)
        az = d.azimuth if d.frame == "robot" else to_robot(d.azimuth, self.pose_at(t) or self.head or (0.0, 0.0))
        robot = dataclasses.replace(d, t=t, azimuth=az, frame="robot")
        self.hearing.heard(robot)
        self._directions.append(robot)
        agreed = agreed_heading(list(self._directions), self.config.attention.voice_sigma_deg)
        if agreed is not None:                # (a disagreeing estimate leaves the last agreed one)
            self._heading = agreed
        self._attend()

    async def _attend_loop(self) -> None:
        while True:
            await asyncio.sleep(ATTEND_S)
            self._attend()

    def _attend(self) -> None:
        """The policy on the newest evidence between scored snapshots: a new target moves the head."""
        if self._stop.is_set() or self.policy.name == "paper":
            return
        if not self._ready:
            # before the first scored picture (the models may take seconds to load) the voice's
            # direction is the only evidence: a voice heard meanwhile need not wait for them
            v = self.hearing.voice()
            if self._heading is None or v is None or not v.speaking:
                return
        try:
            choice = self.policy.choose(self._evidence(scored=False))
            self._decide(self.now(), choice, self._faces, scored=False)
        except Exception as err:  # a bug in the policy must not stop the daemon
            self._emit(ev.ScoreError("deciding", err))

    def _first_scored(self) -> None:
        age = procinfo.process_age() if self.clock is MONOTONIC else None   # (simulated: since start)
        self._ready = True
        sdnotify.notify("READY=1\nSTATUS=scoring")
        self._emit(ev.Ready(age if age is not None else self.clock() - self.t_start))

    # ---- attention -> motion -------------------------------------------------------
    def _decide(self, t: float, choice: Choice | None, faces: Sequence[FaceScore], scored: bool = True) -> None:
        """A fixation and its outcome. For a scored snapshot always said (as the paper's daemon
        does); between snapshots only a target that is new (not the last move's, nor one already
        skipped during this move)."""
        if self.paused:                       # the operator holds the head: no autonomous fixation
            return
        if choice is None:
            if scored:
                self._emit(ev.NoFixation(t, "no face" if not faces else "silence, holding: last speaker not in view"))
            return
        key = target_key(choice)
        if not scored and (key == self._commanded or (key == self._skipped and self._moving())):
            return
        outcome, detail = self._outcome(choice)
        self._emit(ev.Fixation(t, choice, outcome, detail))
        if outcome in ("move", "stay"):
            self._commanded, self._skipped = key, None
        elif outcome == "skip":
            self._skipped = key
        if outcome == "move":
            self.start_move(choice, operator=False)

    def start_move(self, choice: Choice, *, operator: bool) -> None:
        """The move task to `choice` (the caller made sure no move runs)."""
        self.move_by_operator = operator
        if operator:                          # the policy's next target is news again, whatever it is
            self._commanded = self._skipped = None
        self._cancel_reason = "shutdown"
        self._move = asyncio.create_task(self._run_move(choice), name="move")

    async def cancel_move(self, reason: str, timeout_s: float = 0.5) -> None:
        """Stop the current move where the head is (`Robot.play` stops it), bounded."""
        if self._moving():
            self._cancel_reason = reason
            self._move.cancel()                    # type: ignore[union-attr]
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await asyncio.wait_for(asyncio.shield(self._move), timeout_s)   # type: ignore[arg-type]

    def _outcome(self, choice: Choice) -> tuple[ev.Outcome, str]:
        """What a fixation leads to: one move at a time, only to a connected robot, and
        none when the head already points at the chosen face."""
        if self._moving():
            return "skip", ""
        rob = self.robot.status()
        if not rob.connected:
            return "unavailable", rob.detail
        target = self.robot.limits.clamp(choice.yaw, choice.pitch)[:2]
        if not should_move(self.head or (0.0, 0.0), target, choice, self.config.attention.min_move_deg):
            return "stay", ""
        return "move", ""

    async def _run_move(self, choice: Choice) -> None:
        robot, cfg = self.robot, self.config.motion
        end: dict[str, Any] = {}
        started = False
        try:
            epoch = robot.pose_epoch
            y0, p0 = await robot.read_joints()          # the trajectory starts from the MEASURED pose
            ty, tp, clamped = robot.limits.clamp(choice.yaw, choice.pitch)
            begun = functools.partial(ev.MoveStarted, face_id=int(choice.face_id), controller=cfg.controller,
                                      start=(y0, p0), target=(ty, tp), clamped=clamped)
            if cfg.controller == "baseline":
                started = True
                self._emit(begun(self.now()))
                await robot.move_to(ty, tp, cfg.baseline_speed_fraction, epoch=epoch)
            else:
                assert self.generator is not None
                traj = self.generator.generate(ty - y0, tp - p0, start=(y0, p0), limits=robot.limits)
                # end the move where the head has arrived, not after the 2 s padding
                traj = traj.settled(cfg.settle_tol_deg)
                pos = traj.offset(y0, p0)
                started = True
                self._emit(begun(self.now(), fps=traj.fps, trajectory=pos))
                await robot.play(traj.times.tolist(), pos[:, 0].tolist(), pos[:, 1].tolist(), epoch=epoch)
                await self._settle(float(pos[-1, 0]), float(pos[-1, 1]))
        except RobotUnavailable as err:
            end = {"aborted": str(err), "error": err}
        except asyncio.CancelledError:
            end = {"stopped": self._cancel_reason}
            raise
        except Exception as err:  # a bug or a bad model output: log it, keep the daemon going
            end = {"aborted": f"{type(err).__name__}: {err}", "error": err}
            with contextlib.suppress(Exception):
                await robot.stop()
        finally:
            self._emit(ev.MoveEnded(self.now(), started, **end))
            self.move_by_operator = False
            asyncio.get_running_loop().call_soon(self._attend)     # what was skipped meanwhile, now

    async def _settle(self, yaw: float, pitch: float) -> None:
        deadline = self.clock() + SETTLE_MAX_S
        while self.clock() < deadline:
            y, p = await self.robot.read_joints()
            if abs(y - yaw) <= SETTLE_TOL_DEG and abs(p - pitch) <= SETTLE_TOL_DEG:
                return
            await asyncio.sleep(1.0 / JOINTS_HZ / 2)

    # ---- joints, status, watchdog ----------------------------------------------------
    async def _joints_loop(self) -> None:
        period = 1.0 / JOINTS_HZ
        next_t = self.clock()
        while True:
            await self._sample_joints_once()
            next_t += period
            if next_t < self.clock():
                next_t = self.clock()
            await asyncio.sleep(next_t - self.clock())
            self._emit(ev.LoopLag(max(0.0, self.clock() - next_t)))  # how late the loop woke

    def _record_pose(self, y: float, p: float) -> None:
        self.head = (y, p)
        for tell in self.pose_listeners:
            tell(y - self.initial[0], p - self.initial[1])
        if self._file is not None and not self._file.started:
            self._emit(ev.Joints(None, y, p))     # no media time yet: nothing to put the pose against
            return
        t = self.now()
        self.poses.add(t, y, p)
        self._emit(ev.Joints(t, y, p))

    async def _sample_joints_once(self) -> None:
        try:
            y, p = await self.robot.read_joints()
        except RobotUnavailable as err:
            self._emit(ev.JointsLost(str(err)))
            return
        self._record_pose(y, p)

    async def _status_loop(self) -> None:
        every = self.config.health.status_interval_s
        while True:
            await asyncio.sleep(every)
            self._emit(ev.Status())

    async def _watchdog_loop(self, interval: float) -> None:
        """Ping systemd from the loop, but not while a scoring has been stuck for
        WATCHDOG_STALL_S: a loop that is blocked, or a scorer stuck in native code,
        gets the service restarted. A lost camera is not a stall: nothing is being
        scored then, the daemon is degraded and reopening it, and says so."""
        while True:
            since = self._in_flight_since
            if since is None or self.clock() - since < WATCHDOG_STALL_S:
                sdnotify.notify("WATCHDOG=1")
            else:
                self._emit(ev.WatchdogWithheld(self.clock() - since))
            await asyncio.sleep(interval)

    # ---- shutdown --------------------------------------------------------------------
    async def _stop_worker(self, budget_s: float = 1.0) -> None:
        """Let a scoring in progress finish (bounded), close the scorer on its own thread,
        end the thread. Native code must not be running when the interpreter goes away;
        if it still is after the budget, `clean_exit` says so and the process exits hard."""
        self.pool.shutdown(wait=False, cancel_futures=True)  # no new work; queued work dropped ...
        close = self.scorer.close if self.scorer is not None else None
        deadline = self.clock() + budget_s
        while self.pool.busy and self.clock() < deadline:
            await asyncio.sleep(0.01)
        if close is not None and not self.pool.busy:
            with contextlib.suppress(Exception):
                close()                                   # ... the worker is idle: safe here
        while self.pool.alive() and self.clock() < deadline:
            await asyncio.sleep(0.01)

    @property
    def clean_exit(self) -> bool:
        """False if the scoring thread is still inside native code (exit with os._exit)."""
        return not self.pool.alive()

    async def _shutdown(self) -> None:
        t0 = self.clock()
        sdnotify.notify("STOPPING=1")
        for s in self.sources:
            s.stop()
        self.hearing.stop()
        if self._moving():
            self._move.cancel()                    # type: ignore[union-attr]  # Robot.play stops the head where it is
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await asyncio.wait_for(self._move, 0.5)   # type: ignore[arg-type]
        pending = [*self._tasks, *self._scoring]
        for task in pending:
            task.cancel()
        if pending:
            await asyncio.wait(pending, timeout=0.5)
        with contextlib.suppress(Exception):
            await asyncio.wait_for(self._sample_joints_once(), 0.2)   # the pose we leave it in
        with contextlib.suppress(Exception):
            await asyncio.wait_for(self.robot.close(), self.robot.close_budget_s)
        for service in reversed(self.services):
            with contextlib.suppress(Exception):
                await asyncio.wait_for(service.close(), getattr(service, "close_budget_s", 1.0))
        await self.health.close()
        self._emit(ev.Stopped())                   # the record is closed
        await self._stop_worker()
        self._emit(ev.Finished(self.clock() - t0))   # the summary line
        await self.observers.aclose()


def agreed_heading(recent: Sequence[Direction], within_deg: float) -> Heading | None:
    """The voice's direction the policy is told: the newest estimate, once one of the few before
    it (within HEADING_SPAN_S) agrees within `within_deg`; their mean, weighted by confidence.
    A window that spans a change of speaker finds a direction between the two voices; waiting
    for a second estimate (0.1 s) keeps the head from turning there."""
    if len(recent) < 2:
        return None
    new = recent[-1]
    agree = [d for d in recent[:-1] if new.t - d.t <= HEADING_SPAN_S
             and abs((d.azimuth - new.azimuth + 180.0) % 360.0 - 180.0) <= within_deg]
    if not agree:
        return None
    group = [*agree, new]
    w = np.array([max(d.confidence, 1e-3) for d in group])
    rel = np.array([(d.azimuth - new.azimuth + 180.0) % 360.0 - 180.0 for d in group])
    az = new.azimuth + float(np.sum(w * rel) / np.sum(w))
    return Heading(new.t, (az + 180.0) % 360.0 - 180.0, float(np.mean([d.confidence for d in group])))


def target_key(choice: Choice) -> tuple:
    """Which target a fixation is: its person, else its face, else its direction (5 deg bins)."""
    if choice.person_id is not None:
        return ("person", choice.person_id)
    if choice.face_id >= 0 and not choice.how.startswith(("explore", "voice-direction")):
        return ("face", choice.face_id)
    return ("direction", round(choice.yaw / 5.0), round(choice.pitch / 5.0))


class _Ears:
    """The capture sources' sink: frames and audio into the ring buffer, and the mono audio
    to the daemon's hearing as it arrives."""

    def __init__(self, daemon: Daemon) -> None:
        self._buffer = daemon.buffer
        self._heard = daemon._heard
        self._frame_listeners = daemon.frame_listeners
        self._audio_listeners = daemon.audio_listeners

    def push_frame(self, frame: VideoFrame) -> None:
        self._buffer.push_frame(frame)
        for tell in self._frame_listeners:
            tell(frame)

    def push_audio(self, chunk: AudioChunk) -> None:
        self._buffer.push_audio(chunk)
        self._heard(chunk)
        for tell in self._audio_listeners:
            tell(chunk)

"""A fake Nao: an `ALMotion` service on a local qi session, over the real protocol.

The head is the dry-run's `SimulatedHead`, stepped by a control thread every
20 ms like ALMotion's own cycle; encoder readings are sampled once per cycle.
It answers the calls the qi backend makes (`setAngles`, `angleInterpolation`,
`getAngles`, `setStiffnesses`, `getStiffnesses`, `wakeUp`, `rest`, `stop`,
`killTasksUsingResources`) in radians, as NAOqi does, and logs every call.

A second service, `GazedFakeNao`, makes the log queryable over qi
(`log(since)`, `count()`, `pose()`), so a test in another process can check
what the robot was told.
"""

from __future__ import annotations

import itertools
import json
import math
import threading
import time
from collections import deque
from typing import IO, Any

from gazed.robot.base import NAO_HEAD, JointLimits
from gazed.robot.qiutil import import_qi
from gazed.robot.sim import SimulatedHead

qi = import_qi()

CONTROL_CYCLE_S = 0.02
JOINTS = ("HeadYaw", "HeadPitch")
_GROUPS = {"Head": JOINTS, "HeadYaw": ("HeadYaw",), "HeadPitch": ("HeadPitch",),
           "Body": JOINTS, "JointActuators": JOINTS}
LOG_KEEP = 200_000  # calls kept in memory for `GazedFakeNao.log`
TRACE_KEEP = 30_000  # control cycles kept for `GazedFakeNao.trace` (10 min at 50 Hz)


def _joints(names: Any) -> list[str]:
    """ALMotion's names argument: a joint, a chain ("Head") or a list of them."""
    if isinstance(names, str):
        names = [names]
    out: list[str] = []
    for n in names:
        if n not in _GROUPS:
            raise ValueError(f"unknown joint or chain {n!r} (this fake has a head only)")
        out.extend(j for j in _GROUPS[n] if j not in out)
    return out


def _as_list(x: Any, n: int) -> list:
    if isinstance(x, (int, float)):
        return [x] * n
    x = list(x)
    if len(x) == 1 and n > 1:
        return x * n
    if len(x) != n:
        raise ValueError(f"expected {n} values, got {len(x)}")
    return x


def _rounded(x: Any) -> Any:
    if isinstance(x, float):
        return round(x, 6)
    if isinstance(x, (list, tuple)):
        return [_rounded(v) for v in x]
    return x


@qi.multiThreaded()
class FakeMotion:
    """The ALMotion subset a head daemon uses. Thread-safe: qi calls it from
    several threads at once (a blocking angleInterpolation must not stall
    getAngles)."""

    def __init__(self, head: SimulatedHead, log_file: IO[str] | None = None) -> None:
        self._head = head
        self._lock = threading.Condition()
        self._log: deque[dict] = deque(maxlen=LOG_KEEP)
        # per control cycle: (monotonic time, measured yaw, pitch, commanded yaw, pitch)
        self._trace: deque[tuple[float, float, float, float, float]] = deque(maxlen=TRACE_KEEP)
        self._count = 0
        self._log_file = log_file
        self._t0 = time.monotonic()
        self._sensors = head.measured()
        self._commanded = head.commanded()
        self._task_ids = itertools.count(1)
        self._tasks: dict[int, bool] = {}   # angleInterpolation id -> killed
        self._running = True
        self._sim_clock = time.monotonic()
        self._thread = threading.Thread(target=self._control_loop, name="fake-nao-control", daemon=True)
        self._thread.start()

    # --- the control cycle ----------------------------------------------------

    @qi.nobind
    def _advance(self) -> None:
        """(under the lock) Bring the simulation to now: a command takes effect
        when it arrives; the encoders are still sampled once per cycle."""
        now = time.monotonic()
        if now > self._sim_clock:
            self._head.step(now - self._sim_clock)
            self._sim_clock = now

    @qi.nobind
    def _control_loop(self) -> None:
        next_tick = time.monotonic() + CONTROL_CYCLE_S
        while self._running:
            time.sleep(max(0.0, next_tick - time.monotonic()))
            now = time.monotonic()
            with self._lock:
                self._advance()
                self._sensors = self._head.measured()
                self._commanded = self._head.commanded()
                self._trace.append((self._sim_clock, *self._sensors, *self._commanded))
                self._lock.notify_all()
            next_tick += CONTROL_CYCLE_S
            if next_tick < now:            # fell behind (a loaded machine): don't burst
                next_tick = now + CONTROL_CYCLE_S

    @qi.nobind
    def shutdown(self) -> None:
        self._running = False
        with self._lock:
            for k in self._tasks:
                self._tasks[k] = True
            self._lock.notify_all()
        self._thread.join(timeout=1.0)

    @qi.nobind
    def _record(self, call: str, **args: Any) -> None:
        entry = {"t": round(time.monotonic() - self._t0, 6), "call": call,
                 **{k: _rounded(v) for k, v in args.items()}}
        # under self._lock
        self._log.append(entry)
        self._count += 1
        if self._log_file is not None:
            self._log_file.write(json.dumps(entry) + "\n")
            self._log_file.flush()

    # --- ALMotion ---------------------------------------------------------------

    def setAngles(self, names, angles, fractionMaxSpeed) -> None:
        joints = _joints(names)
        angles = [float(a) for a in _as_list(angles, len(joints))]
        frac = float(fractionMaxSpeed)
        if not 0.0 < frac <= 1.0:
            raise ValueError(f"fractionMaxSpeed must be in (0, 1], got {frac}")
        target = dict(zip(joints, (math.degrees(a) for a in angles)))
        with self._lock:
            self._advance()
            clamped = self._head.command(target.get("HeadYaw"), target.get("HeadPitch"), frac)
            self._record("setAngles", names=joints, angles=angles, fraction=frac,
                         clamped=clamped, stiffness=self._head.stiffness)

    def angleInterpolation(self, names, angleLists, timeLists, isAbsolute) -> None:
        """Blocking, as on the robot: returns when the keys are played or the
        task is killed (`stop`, `killTasksUsingResources`, a new command)."""
        joints = _joints(names)
        angle_lists = _as_list(angleLists, len(joints)) if joints else []
        time_lists = _as_list(timeLists, len(joints)) if joints else []
        keys: dict[str, list[tuple[float, float]]] = {}
        for j, a, t in zip(joints, angle_lists, time_lists):
            a = [a] if isinstance(a, (int, float)) else list(a)
            t = [t] if isinstance(t, (int, float)) else list(t)
            if len(a) != len(t):
                raise ValueError(f"{j}: {len(a)} angles but {len(t)} times")
            keys[j] = [(float(ti), math.degrees(float(ai))) for ti, ai in zip(t, a)]
        with self._lock:
            self._advance()
            clamped = self._head.interpolate(keys.get("HeadYaw"), keys.get("HeadPitch"), bool(isAbsolute))
            task = next(self._task_ids)
            for k in self._tasks:   # the new move takes the joints: older tasks end
                self._tasks[k] = True
            self._tasks[task] = False
            end = self._head.interpolation_end()
            self._record("angleInterpolation", id=task, names=joints, angles=angle_lists,
                         times=time_lists, absolute=bool(isAbsolute), clamped=clamped)
            while self._running and not self._tasks[task] and self._head.t < end:
                self._lock.wait(timeout=0.1)
            del self._tasks[task]

    def stop(self, taskId) -> None:
        with self._lock:
            self._record("stop", id=int(taskId))
            if int(taskId) in self._tasks:
                self._tasks[int(taskId)] = True
                self._advance()
                self._head.hold()
            self._lock.notify_all()

    def killTasksUsingResources(self, names) -> None:
        joints = _joints(names)
        with self._lock:
            self._record("killTasksUsingResources", names=joints)
            for k in self._tasks:
                self._tasks[k] = True
            self._advance()
            self._head.hold()
            self._lock.notify_all()

    def getAngles(self, names, useSensors) -> list[float]:
        joints = _joints(names)
        with self._lock:
            pose = self._sensors if useSensors else self._commanded
        value = dict(zip(JOINTS, pose))
        return [math.radians(value[j]) for j in joints]

    def setStiffnesses(self, names, stiffnesses) -> None:
        joints = _joints(names)
        values = [float(s) for s in _as_list(stiffnesses, len(joints))]
        with self._lock:
            self._record("setStiffnesses", names=joints, stiffnesses=values)
            self._advance()
            self._head.set_stiffness(max(values))

    def getStiffnesses(self, names) -> list[float]:
        joints = _joints(names)
        with self._lock:
            return [self._head.stiffness] * len(joints)

    def wakeUp(self) -> None:
        with self._lock:
            self._record("wakeUp")
            self._head.set_stiffness(1.0)

    def rest(self) -> None:
        with self._lock:
            self._record("rest")
            self._advance()
            self._head.hold()
            self._head.set_stiffness(0.0)

    # --- for GazedFakeNao ---------------------------------------------------------

    @qi.nobind
    def _query_log(self, since: int) -> list[dict]:
        with self._lock:
            first = self._count - len(self._log)          # index of the oldest kept entry
            return list(itertools.islice(self._log, max(0, since - first), None))

    @qi.nobind
    def _query_trace(self, since: float) -> list[tuple[float, ...]]:
        with self._lock:
            return [e for e in self._trace if e[0] >= since]

    @qi.nobind
    def _pose(self) -> dict:
        with self._lock:
            return {"measured": list(self._sensors), "commanded": list(self._commanded),
                    "stiffness": self._head.stiffness, "calls": self._count}


class FakeNaoControl:
    """The test-side view of the fake: what it was told, and where the head is."""

    def __init__(self, motion: FakeMotion) -> None:
        self._motion = motion

    def log(self, since) -> str:
        """JSON list of the calls from number `since` on (0 = all kept), with their arguments
        as they came over the wire: angles in radians (`trace` and `pose` are in degrees)."""
        return json.dumps(self._motion._query_log(int(since)))

    def count(self) -> int:
        return self._motion._count

    def trace(self, since) -> str:
        """JSON list of [t, measured yaw, pitch, commanded yaw, pitch] per control
        cycle since monotonic time `since` (this host's clock, so comparable
        across processes on one machine), degrees."""
        return json.dumps([[round(v, 6) for v in e] for e in self._motion._query_trace(float(since))])

    def pose(self) -> str:
        """JSON: measured and commanded (yaw, pitch) in degrees, stiffness, calls."""
        return json.dumps(self._motion._pose())


class FakeNao:
    """A qi session serving `ALMotion` (+ `GazedFakeNao`) backed by a simulated head."""

    def __init__(
        self,
        listen: str = "tcp://127.0.0.1:9559",
        *,
        limits: JointLimits = NAO_HEAD,
        speed_limit_dps: float = 400.0,
        servo_lag_s: float = 0.06,
        yaw: float = 0.0,
        pitch: float = 0.0,
        stiffness: float = 0.0,
        log_file: IO[str] | None = None,
        with_motion: bool = True,
    ) -> None:
        self.head = SimulatedHead(limits, speed_limit_dps, servo_lag_s, yaw, pitch, stiffness=stiffness)
        self.motion = FakeMotion(self.head, log_file)
        self.session = qi.Session()
        try:
            self.session.listenStandalone(listen)
            if with_motion:
                self.session.registerService("ALMotion", self.motion)
            self.session.registerService("GazedFakeNao", FakeNaoControl(self.motion))
        except RuntimeError:
            self.close()
            raise

    @property
    def endpoints(self) -> list[str]:
        return list(self.session.endpoints())

    @property
    def url(self) -> str:
        """The first tcp endpoint (the one to give a client)."""
        eps = self.endpoints
        return next((e for e in eps if e.startswith("tcp://")), eps[0])

    def close(self) -> None:
        self.motion.shutdown()
        try:
            self.session.close()
        except RuntimeError:
            pass

    def __enter__(self) -> "FakeNao":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

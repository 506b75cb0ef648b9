"""What the daemon's loops tell its observers (`gazed.daemon.observer`).

One small frozen dataclass per thing that happens. The loops only emit them;
the counters, the health verdict, the record and the console lines are made
from them by observers. `t` is always on the record's time line (media time
for a file, seconds since start for live input). Each event goes to the
`Observer` method named after it (`hook`: `MoveStarted` -> `on_move_started`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np

from gazed.attention import Choice

if TYPE_CHECKING:
    from gazed.perception.scorer import FaceScore


@dataclass(frozen=True, slots=True)
class Event:
    hook: ClassVar[str] = ""      # the `Observer` method it goes to: on_ + the class name in snake case

    def __init_subclass__(cls) -> None:   # (no zero-argument super(): slots=True remakes the class)
        cls.hook = "on_" + re.sub(r"(?<!^)(?=[A-Z])", "_", cls.__name__).lower()


# ---- lifecycle ---------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Started(Event):
    """`Daemon.run` has begun (the whole process's CPU is measured from here)."""


@dataclass(frozen=True, slots=True)
class Running(Event):
    """The models are loaded: what runs, for the first console line."""

    source: str
    robot: str
    controller: str
    mount: str
    health: str


@dataclass(frozen=True, slots=True)
class Ticking(Event):
    """The buffer is full: the score ticker starts (the steady state begins)."""


@dataclass(frozen=True, slots=True)
class Ready(Event):
    """The first snapshot was scored, `first_score_s` after the process started."""

    first_score_s: float


@dataclass(frozen=True, slots=True)
class Status(Event):
    """A status interval has passed (the record is flushed, the status line printed)."""


@dataclass(frozen=True, slots=True)
class InputEnded(Event):
    """A file source has played to its end."""

    source: str


@dataclass(frozen=True, slots=True)
class TaskFailed(Event):
    """One of the daemon's long-lived tasks raised: the daemon stops."""

    name: str
    error: BaseException


@dataclass(frozen=True, slots=True)
class StopRequested(Event):
    """Something asked the daemon to stop (a signal, the duration, the end, an error)."""

    reason: str


@dataclass(frozen=True, slots=True)
class Stopping(Event):
    """The daemon wakes on the stop request and begins its shutdown."""

    reason: str


@dataclass(frozen=True, slots=True)
class Stopped(Event):
    """Every loop has ended and the robot is closed: release what the run held."""


@dataclass(frozen=True, slots=True)
class Finished(Event):
    """The last event: the scoring worker has ended too, `shutdown_s` after the stop began."""

    shutdown_s: float = 0.0


@dataclass(frozen=True, slots=True)
class WatchdogWithheld(Event):
    """systemd's watchdog was not pinged: one scoring has been running `stalled_s`."""

    stalled_s: float


# ---- scoring -----------------------------------------------------------------------

TickKind = Literal["late", "dropped", "missed", "stale"]


@dataclass(frozen=True, slots=True)
class Tick(Event):
    """A tick that was not scored on time: `late` (scored once the worker is free),
    `dropped` (a later tick replaced it), `missed` (`n` ticks the stalled loop slept
    through) or `stale` (no fresh frame: the input is lost)."""

    kind: TickKind
    n: int = 1


@dataclass(frozen=True, slots=True)
class Scored(Event):
    """A snapshot scored and a fixation chosen from it (`choice` None: the head stays).

    `snapshot_t` is its newest frame's time; `decisions` the score attention chose
    each face by; `latency_s` snapshot -> choice; `timings` the scorer's stages;
    `people` the map of people after it (`gazed.attention.people.Person.view`), None
    when the daemon keeps none; `moved` its frames were taken while the head turned."""

    t: float
    snapshot_t: float
    faces: tuple[FaceScore, ...]
    decisions: tuple[float, ...]
    choice: Choice | None
    latency_s: float
    timings: dict[str, float] = field(default_factory=dict)
    people: tuple[dict[str, Any], ...] | None = None
    moved: bool = False             # its frames were taken while the head turned (scores less sure)


@dataclass(frozen=True, slots=True)
class ScoreError(Event):
    """A tick failed in the scorer (`stage` "scoring") or after it ("deciding")."""

    stage: Literal["scoring", "deciding"]
    error: BaseException


# ---- attention -> motion -----------------------------------------------------------

@dataclass(frozen=True, slots=True)
class NoFixation(Event):
    """A scored snapshot gave no fixation (no face; or silence with nobody to hold)."""

    t: float
    why: str


Outcome = Literal["move", "skip", "stay", "unavailable"]


@dataclass(frozen=True, slots=True)
class Fixation(Event):
    """A fixation and what came of it: a `move` starts, `skip` (a move is under way),
    `stay` (the head is already on that face), `unavailable` (the robot is not
    connected; `detail` says why)."""

    t: float
    choice: Choice
    outcome: Outcome
    detail: str = ""


@dataclass(frozen=True, slots=True)
class MoveStarted(Event):
    """A move begins from the measured pose `start` to the (clamped) `target`.

    `trajectory` is the commanded path for the VAE: absolute (yaw, pitch) rows at
    `fps`; None for the baseline controller (the robot's own interpolation).
    `draw_seed` is the VAE draw's seed when the model varies its moves
    (`[motion] variability` > 0): `gazed motion generate --seed` gives it again."""

    t: float
    face_id: int
    controller: str
    start: tuple[float, float]
    target: tuple[float, float]
    clamped: bool = False
    fps: float = 0.0
    trajectory: np.ndarray | None = None
    draw_seed: int | None = None


@dataclass(frozen=True, slots=True)
class MoveEnded(Event):
    """A move task ended: done, `stopped` (shutdown) or `aborted` (why). `started` is
    False when it failed before the head moved; `error` is what aborted it."""

    t: float
    started: bool
    stopped: str = ""
    aborted: str = ""
    error: BaseException | None = None


# ---- the head and the loop ---------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Joints(Event):
    """The head's measured pose; `t` None before the record's time line has begun."""

    t: float | None
    yaw: float
    pitch: float


@dataclass(frozen=True, slots=True)
class JointsLost(Event):
    """The head could not be read (the robot is unavailable)."""

    error: str


@dataclass(frozen=True, slots=True)
class LoopLag(Event):
    """How late the event loop woke for the 20 Hz joints tick."""

    late_s: float


# ---- the operator (the web console, gazed.web) -----------------------------------

@dataclass(frozen=True, slots=True)
class Operator(Event):
    """An operator's control took effect: `action` ("pause", "resume", "look", "controller",
    "policy", "marker") and what it said (`fields`: a face id or yaw/pitch, a name, a note)."""

    t: float
    action: str
    fields: dict[str, Any] = field(default_factory=dict)

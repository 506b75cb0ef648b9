"""The daemon's composition root: each part built once, from its own config section.

`compose(config, ...)` takes what the command opened (the capture sources, the robot,
the recorder, the scorer's and the motion model's factories) and builds the rest: the
record's time line, the head's pose, the ring buffer, hearing and the `Attender`. The
`Daemon` takes the finished `Parts` and only wires and runs them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

from gazed.attention.attender import Attender
from gazed.buffer import RingBuffer
from gazed.capture.base import Source
from gazed.clock import MONOTONIC, Clock, Timeline
from gazed.config import NAOQI_DOA_NEEDS_QI, Config
from gazed.daemon.record import Recorder
from gazed.daemon.worker import WorkerThread
from gazed.errors import ConfigError
from gazed.frames import Snapshot
from gazed.hearing import DirectionSource, Hearing, array_from_config
from gazed.hearing.localization import NaoqiDirections
from gazed.motion.generator import MotionGenerator
from gazed.motion.pose_history import HeadPose
from gazed.paths import models_dir
from gazed.perception.scorer import SpeakerScorer
from gazed.robot.base import JointLimits, Robot

if TYPE_CHECKING:
    from gazed.motion.trajectory import Trajectory
    from gazed.perception.scorer import FaceScore

Meter = Callable[[dict[str, float]], dict[str, float]]   # a tick's measured stages -> its charged ones

JOINTS_HZ = 20.0          # measured head angles into the record (>= 10 / s)
POSE_HISTORY_S = 10.0     # the measured poses kept, for "where was the head at this frame?"


class Scorer(Protocol):
    """What the daemon needs of a scorer (`gazed.perception.scorer.SpeakerScorer`)."""

    timings: dict[str, float]        # the last call's stages, ms (and counts)

    def score(self, snapshot: Snapshot) -> list[FaceScore]: ...

    def close(self) -> None: ...


class Generator(Protocol):
    """What the daemon needs of a motion model (`gazed.motion.generator.MotionGenerator`)."""

    variability: float               # 0: every move to a target is the same; > 0: each is a new draw

    def generate(self, yaw_deg: float, pitch_deg: float, *, start: tuple[float, float] | None = None,
                 limits: JointLimits | None = None, seed: int | None = None) -> Trajectory: ...


class Service(Protocol):
    """Started and closed with the daemon (the web console, --record-media's writer)."""

    close_budget_s: float            # how long its close may take at shutdown

    async def start(self) -> None: ...

    async def close(self) -> None: ...


@dataclass
class Parts:
    """A daemon's finished parts (`compose` builds them)."""

    sources: list[Source]
    robot: Robot
    make_scorer: Callable[[], Scorer]      # called on the scoring worker (the models load there)
    recorder: Recorder
    mount: str                             # "head" or "static"
    clock: Clock
    timeline: Timeline
    body: HeadPose
    buffer: RingBuffer
    hearing: Hearing
    attender: Attender
    pool: WorkerThread
    file: Source | None = None             # the replayed file among the sources (its media time is the record's)
    generator: Generator | None = None
    make_generator: Callable[[], Generator] | None = None   # the VAE, when an operator switches to it
    source_label: str = ""
    pose_listeners: tuple[Callable[[float, float], None], ...] = field(default=())


def scorer_factory(config: Config, meter: Meter | None = None) -> Callable[[], Scorer]:
    """A function that builds the scorer of `[asd]`/`[faces]`/`[camera]` (called on the scoring
    worker thread: the models load there); `meter` a simulated run's cost (`gazed.sim`)."""

    def make() -> Scorer:
        return SpeakerScorer.from_config(config, meter=meter)

    return make


def motion_model(config: Config) -> Generator | None:
    """The motion model `[motion] controller` asks for: the VAE, or None for the baseline."""
    return vae(config) if config.motion.controller == "vae" else None


def vae(config: Config) -> Generator:
    """The VAE of `[motion]` (also what an operator's switch to "vae" loads)."""
    return MotionGenerator.load(models_dir(config.paths.models_dir) / config.motion.model, config.motion)


def direction_source(config: Config, sources: Sequence[Source], robot: Robot | None = None) -> DirectionSource | None:
    """The voice's direction of `[hearing] doa`: the robot's ALSoundLocalization ("naoqi"; the
    config's load made sure the robot is a Nao over qi), or the microphone channels of a source
    that gives them (the world, the Nao's microphones: `channel_listeners`); None for "off"."""
    if config.hearing.doa == "off":
        return None
    if config.hearing.doa == "naoqi":
        host = None if robot is None else robot.qi_host
        if host is None:                  # (a dry run or a room: the config is right, the robot is not)
            raise ConfigError(NAOQI_DOA_NEEDS_QI)
        return NaoqiDirections(host, sensitivity=config.hearing.sensitivity)
    multi = [s for s in sources if s.channel_listeners is not None]
    if not multi:
        return None
    array = array_from_config(config.hearing)
    multi[0].channel_listeners.append(array.feed)
    return array


def compose(config: Config, *, sources: list[Source], robot: Robot, make_scorer: Callable[[], Scorer],
            recorder: Recorder, mount: str, generator: Generator | None = None,
            make_generator: Callable[[], Generator] | None = None, directions: DirectionSource | None = None,
            clock: Clock = MONOTONIC, pool: WorkerThread | None = None, source_label: str = "",
            pose_listeners: Sequence[Callable[[float, float], None]] = ()) -> Parts:
    """The parts of a daemon over `sources` and `robot`; `clock` every part's one clock
    (`gazed.clock`), `pool` the scoring worker (`gazed.sim`: one on that clock)."""
    file = next((s for s in sources if not s.live), None)
    timeline = Timeline(clock, clock(), file)
    body = HeadPose(maxlen=int(JOINTS_HZ * POSE_HISTORY_S))
    hearing = Hearing(config.hearing, config.audio.rate, directions, clock=clock)
    attender = Attender.from_config(config, mount, hearing=hearing, body=body, robot=robot,
                                    to_record_t=timeline.to_record_t)
    return Parts(sources=sources, robot=robot, make_scorer=make_scorer, recorder=recorder, mount=mount, clock=clock,
                 timeline=timeline, body=body, buffer=RingBuffer(config.asd.buffer_seconds, config.audio.rate),
                 hearing=hearing, attender=attender, pool=pool if pool is not None else WorkerThread("gazed-score"),
                 file=file,
                 generator=generator, make_generator=make_generator,
                 source_label=source_label or ", ".join(s.kind for s in sources), pose_listeners=tuple(pose_listeners))

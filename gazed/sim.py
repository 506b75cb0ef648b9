"""The daemon on simulated time (`gazed sim`): what it would do, on any machine, in less time.

The daemon is built as for a real-time run and given a `SimulatedLoop`'s clock
(`gazed.clock`). What runs on threads in real time runs on the loop instead:

- the file or room source produces on the loop (`PacedSource`), each frame and
  audio block at its instant on the simulated clock;
- the direction of arrival is estimated as each block arrives (`ArrayDirections.inline`);
- the scorer runs on `ClockedWorker`: a job runs at once, and its result is
  delivered when the clock has advanced by what the job costs; meanwhile the
  clock goes on (frames arrive, the head moves, a tick comes due and is late
  or dropped) exactly as it would while a thread computes.

What a job costs is the scorer's own account of its stages (`SpeakerScorer.timings`):
as measured on this CPU (default), or as a `CostProfile` says (`--cost
PROFILE.json`, written by `gazed bench asd --write-cost`), so a simulated run
shows how a slower or faster machine would behave. With a profile nothing
depends on this machine's speed or load: the same inputs, seed and profile
give a byte-identical record.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, TypeVar

from gazed.clock import SimulatedLoop
from gazed.commands.run import build_daemon
from gazed.errors import GazedError, read_json
from gazed.perception.scorer import SpeakerScorer

T = TypeVar("T")

PROFILE_KIND = "gazed-cost-profile"
PROFILE_VERSION = 1


@dataclass(frozen=True)
class CostProfile:
    """What the scorer's work costs on one CPU, in ms (`gazed bench asd --write-cost`).

    A tick costs `tick_fixed_ms` (tracking, bookkeeping) + `detect_ms_per_frame` per
    frame searched for faces + `mfcc_ms` when the model runs + (`crop_ms_per_face` +
    `model_ms_per_face`) per face the model runs on. Loading the models costs `load_s`."""

    load_s: float
    tick_fixed_ms: float
    detect_ms_per_frame: float
    mfcc_ms: float
    crop_ms_per_face: float
    model_ms_per_face: float
    cpu: dict[str, Any] = field(default_factory=dict)      # where it was measured (gazed.hardware.cpu_info)
    note: str = ""

    def charge(self, timings: dict[str, float]) -> dict[str, float]:
        """A scorer's measured timings (with its counts) -> what they cost on this profile's CPU."""
        run = int(timings.get("faces_run", 0))
        out = dict(timings)
        out["detection"] = self.detect_ms_per_frame * int(timings.get("detected_frames", 0))
        out["tracking"] = self.tick_fixed_ms
        out["crops"] = self.crop_ms_per_face * run
        out["mfcc"] = self.mfcc_ms if run else 0.0
        out["model"] = self.model_ms_per_face * run
        out["total"] = sum(out[k] for k in ("detection", "tracking", "crops", "mfcc", "model"))
        return out

    def to_json(self) -> dict[str, Any]:
        return {"kind": PROFILE_KIND, "version": PROFILE_VERSION, **asdict(self)}

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_json(), indent=1) + "\n", encoding="utf-8")

    @classmethod
    def load(cls, path: str | Path) -> CostProfile:
        """Read a profile; anything wrong with it is one line (`GazedError`)."""
        p = Path(path)
        raw = read_json(p, missing="--cost {path}: no such file (write one with "
                                   "`gazed bench asd --write-cost {path}`)",
                        unreadable="--cost {path}: cannot be read ({err})",
                        invalid="--cost {path}: not JSON (line {err.lineno}: {err.msg})")
        return cls.from_json(raw, str(p))

    @classmethod
    def from_json(cls, raw: Any, where: str = "cost profile") -> CostProfile:
        if not isinstance(raw, dict) or raw.get("kind") != PROFILE_KIND:
            raise GazedError(f"--cost {where}: not a gazed cost profile (no \"kind\": \"{PROFILE_KIND}\")")
        if raw.get("version") != PROFILE_VERSION:
            raise GazedError(f"--cost {where}: profile version {raw.get('version')!r}, this gazed reads "
                             f"{PROFILE_VERSION}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(raw) - known - {"kind", "version"})
        if unknown:
            raise GazedError(f"--cost {where}: unknown key {unknown[0]!r}")
        values: dict[str, Any] = {}
        for f in fields(cls):
            if f.name in ("cpu", "note"):
                if f.name in raw:
                    values[f.name] = raw[f.name]
                continue
            v = raw.get(f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise GazedError(f"--cost {where}: {f.name} must be a number >= 0 (got {v!r})")
            values[f.name] = float(v)
        return cls(**values)

    @classmethod
    def from_ticks(cls, rows: list[dict[str, float]], load_s: float, cpu: dict[str, Any] | None = None,
                   note: str = "") -> CostProfile:
        """The profile of measured ticks (the scorer's timings of each): medians per unit of work."""
        import numpy as np

        def med(values: list[float]) -> float:
            return float(np.median(values)) if values else 0.0

        run = [r for r in rows if r.get("faces_run", 0) > 0]
        det = [r for r in rows if r.get("detected_frames", 0) > 0]
        return cls(
            load_s=round(float(load_s), 3),
            tick_fixed_ms=round(med([r.get("tracking", 0.0) + max(0.0, r["total"] - sum(
                r.get(k, 0.0) for k in ("detection", "tracking", "crops", "mfcc", "model"))) for r in rows]), 3),
            detect_ms_per_frame=round(med([r["detection"] / r["detected_frames"] for r in det]), 3),
            mfcc_ms=round(med([r.get("mfcc", 0.0) for r in run]), 3),
            crop_ms_per_face=round(med([r.get("crops", 0.0) / r["faces_run"] for r in run]), 3),
            model_ms_per_face=round(med([r.get("model", 0.0) / r["faces_run"] for r in run]), 3),
            cpu=dict(cpu or {}), note=note)


class ClockedWorker:
    """The scoring worker on simulated time, with `SerialExecutor`'s interface.

    `submit(fn, ...)` runs `fn` at once on the loop's thread; its future is done when
    the worker would have finished it: after the jobs before it, `charge(fn, measured_s)`
    seconds of the clock later. One job at a time, in order, as on the real thread."""

    def __init__(self, clock: Callable[[], float], charge: Callable[[Callable[..., Any], float], float]) -> None:
        self.clock = clock
        self.charge = charge
        self._free_at = -math.inf
        self._pending = 0
        self._closed = False
        self.charged_s = 0.0            # simulated seconds of work
        self.measured_s = 0.0           # this machine's seconds for it

    @property
    def busy(self) -> bool:
        return self._pending > 0

    def alive(self) -> bool:
        return False                    # no thread: nothing can be left running in native code

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> Future[T]:
        if self._closed:
            raise RuntimeError("cannot submit after shutdown")
        loop = asyncio.get_running_loop()
        job: Future[T] = Future()
        job.set_running_or_notify_cancel()
        t0 = time.perf_counter()
        try:
            result, err = fn(*args, **kwargs), None
        except Exception as e:  # noqa: BLE001 - handed to the awaiting side, as the thread does
            result, err = None, e
        measured = time.perf_counter() - t0
        cost = max(0.0, float(self.charge(fn, measured)))
        self.measured_s += measured
        self.charged_s += cost
        done_at = max(self.clock(), self._free_at) + cost
        self._free_at = done_at
        self._pending += 1

        def deliver() -> None:
            self._pending -= 1
            if err is not None:
                job.set_exception(err)
            else:
                job.set_result(result)  # type: ignore[arg-type]

        loop.call_at(done_at, deliver)
        return job

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._closed = True


@dataclass
class Simulation:
    """What turns a daemon's build into a simulated one: the clock, and what work costs."""

    loop: Any                                      # the `SimulatedLoop` the run will use
    profile: CostProfile | None = None             # None: each job as measured here

    @property
    def clock(self) -> Callable[[], float]:
        return self.loop.time

    def make_worker(self) -> ClockedWorker:
        profile = self.profile

        def charge(fn: Callable[..., Any], measured_s: float) -> float:
            owner = getattr(fn, "__self__", None)
            if isinstance(owner, SpeakerScorer):         # a tick: the scorer's own (charged) account
                return float(owner.timings.get("total", 0.0)) / 1e3
            return profile.load_s if profile is not None else measured_s     # loading the models

        return ClockedWorker(self.clock, charge)

    @property
    def meter(self) -> Callable[[dict[str, float]], dict[str, float]] | None:
        return None if self.profile is None else self.profile.charge


@dataclass
class SimRun:
    """What a simulated run leaves: the daemon (its telemetry, its record's recorder) and its times."""

    daemon: Any
    code: int
    wall_s: float
    summary: dict[str, Any]

    @property
    def simulated_s(self) -> float:
        return float(self.summary["ran_s"])


def seeded(config: Any, seed: int | None = None) -> Any:
    """The config with every random choice seeded, so a simulated run is reproducible:
    the policy's sampling (`seed`, else `[attention] seed`, else 0) and the motion
    model's draws (`[motion] seed`, else the same seed)."""
    s = seed if seed is not None else (config.attention.seed if config.attention.seed is not None else 0)
    m = config.motion.seed if config.motion.seed is not None else s
    return config.model_copy(update={"attention": config.attention.model_copy(update={"seed": s}),
                                     "motion": config.motion.model_copy(update={"seed": m})})


def simulate(config: Any, *, room: str | None = None, source: str | None = None, profile: CostProfile | None = None,
             record: str | None = None, duration: float | None = None,
             at: tuple[tuple[float, Callable[[Any], Any]], ...] = ()) -> SimRun:
    """Run the daemon once on simulated time: over `room` (None and no `source`: the demo
    room) or the file `source`, writing `record`. `at`: (simulated instant, fn(daemon)) to
    do during the run, such as an operator's look or a robot outage (fn may be a coroutine
    function). The config's seeds are used as they are (`seeded` fixes them; `gazed sim` does)."""
    if room is not None and source is not None:
        raise GazedError("a room and --source are two inputs: give one of them")
    run = argparse.Namespace(dry_run=True, source=source, record=record, duration=duration,
                             world=None if source else (room or ""), web=None, record_media=None, loop=False)
    loop = SimulatedLoop()
    sim = Simulation(loop, profile)
    with tempfile.TemporaryDirectory(prefix="gazed-sim-") as tmp:
        daemon = build_daemon(run, config, health_socket=str(Path(tmp) / "health.sock"), sim=sim)

        async def main() -> int:
            for t, fn in at:
                loop.call_at(t, _act, daemon, fn)
            return await daemon.run()

        wall0 = time.perf_counter()
        try:
            with asyncio.Runner(loop_factory=lambda: loop) as runner:
                code = runner.run(main())
        finally:
            daemon.recorder.close()
    return SimRun(daemon, code, time.perf_counter() - wall0, daemon.telemetry.summary())


def _act(daemon: Any, fn: Callable[[Any], Any]) -> None:
    out = fn(daemon)
    if asyncio.iscoroutine(out):
        daemon.spawn(out, "scripted")

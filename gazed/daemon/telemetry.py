"""The daemon's books: counters, rolling windows, the health verdict, the reports.

`Telemetry` is an observer (`gazed.daemon.observer`): it counts what the loops
emit and answers, at any moment and without waiting on anything, the console
status line, `gazed health`'s reply (`report`) and the benchmark's numbers
(`summary`). What events cannot tell (the sources' and the robot's state,
the buffer, the daemon's hearing and its map of people, when it has them) it
reads from them when asked.
"""

from __future__ import annotations

import time
from collections import deque
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np

from gazed.buffer import RingBuffer
from gazed.capture.base import Source
from gazed.config import Config
from gazed.daemon import events as ev
from gazed.daemon import procinfo
from gazed.daemon.observer import Observer
from gazed.daemon.stats import Rolling
from gazed.robot.base import Robot, RobotUnavailable

if TYPE_CHECKING:
    from gazed.hearing import Hearing

KEEP_UP = 0.75            # scoring slower than this share of 1 / interval_s (over 10 s): degraded
CACHE_COUNTS = ("embedding_cache_hits", "embedding_cache_misses")   # the scorer's timings that are counts
QUIET_S = 3.0             # nothing scored for this long (at least 6 intervals): degraded


def stage_timings(timings: dict[str, float]) -> dict[str, float]:
    """The scorer's per-stage milliseconds (and counts) of its last call, rounded."""
    return {k: round(float(v), 1) for k, v in timings.items() if isinstance(v, (int, float))}


def _ms(v: float | None) -> float | None:
    return None if v is None else round(1000 * v, 1)


def _percentile_ms(values: Sequence[float], q: float, scale: float = 1000.0) -> float | None:
    return round(scale * float(np.percentile(values, q)), 1) if len(values) else None


class Telemetry(Observer):
    """Counts the daemon's events; `status_line`, `health_state`, `report`, `summary`."""

    def __init__(self, config: Config, *, robot: Robot, sources: Sequence[Source], buffer: RingBuffer,
                 source_label: str, moving: Callable[[], bool], t_start: float | None = None,
                 clock: Callable[[], float] = time.monotonic, hearing: Hearing | None = None,
                 people: Callable[[], list[dict[str, Any]]] | None = None) -> None:
        self.config = config
        self.robot = robot
        self.sources = sources
        self.buffer = buffer
        self.source_label = source_label
        self.moving = moving
        self.clock = clock
        self.hearing = hearing                    # `report()["hearing"]` and its reasons, when given
        self.people = people                      # `report()["people"]`, when given
        self.hows: dict[str, int] = {}            # fixations by how the policy chose them
        self.t_start = clock() if t_start is None else t_start

        self.phase = "starting"                   # starting -> running -> stopping
        self.stop_requested = False
        self.last_error = ""
        self.robot_error = ""                     # the last failed joint read ("" once one succeeds)
        self.head: tuple[float, float] | None = None
        self.cpu: procinfo.CpuMeter | None = None          # since `Daemon.run` began
        self.cpu_steady: procinfo.CpuMeter | None = None   # since the ticks began
        self.first_score_s: float | None = None   # process start -> first scored snapshot
        self.timings: dict[str, float] = {}       # the scorer's stages of the last scored tick
        self.scores = Rolling(10.0)               # value: latency snapshot -> fixation (s)
        self.scorer_ms: deque[float] = deque(maxlen=12_000)    # the scorer's own ms per tick
        self.loop_lag = Rolling(10.0, maxlen=12_000)  # value: lateness of the 20 Hz joints tick (s)
        self.dropped = 0                          # ticks never scored: a newer one replaced them
        self.late = 0                             # ticks scored late, once the worker was free
        self.stale_ticks = 0                      # ticks skipped: no fresh frame (input lost)
        self.score_errors = 0
        self.moves = 0
        self.skipped = 0
        self.stays = 0
        self.clamped = 0
        self.peak_rss = 0.0
        self.ticking_since: float | None = None   # clock() when the ticks began

    # ---- events ------------------------------------------------------------------
    def on_started(self, e: ev.Started) -> None:
        self.cpu = procinfo.CpuMeter()

    def on_ticking(self, e: ev.Ticking) -> None:
        self.cpu_steady = procinfo.CpuMeter()
        self.ticking_since = self.clock()

    def on_ready(self, e: ev.Ready) -> None:
        self.first_score_s = e.first_score_s
        self.phase = "running"

    def on_status(self, e: ev.Status) -> None:
        self.peak_rss = max(self.peak_rss, procinfo.rss_mb())

    def on_task_failed(self, e: ev.TaskFailed) -> None:
        self.last_error = f"{e.name}: {e.error}"

    def on_stop_requested(self, e: ev.StopRequested) -> None:
        self.stop_requested = True

    def on_stopping(self, e: ev.Stopping) -> None:
        self.phase = "stopping"

    def on_tick(self, e: ev.Tick) -> None:
        if e.kind == "late":
            self.late += e.n
        elif e.kind == "stale":
            self.stale_ticks += e.n
        else:
            self.dropped += e.n

    def on_scored(self, e: ev.Scored) -> None:
        self.scores.add(self.clock(), e.latency_s)
        self.timings = e.timings
        total = e.timings.get("total")
        if total is not None:
            self.scorer_ms.append(float(total))

    def on_score_error(self, e: ev.ScoreError) -> None:
        self.score_errors += 1
        self.last_error = describe(e)

    def on_fixation(self, e: ev.Fixation) -> None:
        if e.choice.how:
            self.hows[e.choice.how] = self.hows.get(e.choice.how, 0) + 1
        if e.outcome == "skip":
            self.skipped += 1
        elif e.outcome == "stay":
            self.stays += 1

    def on_move_started(self, e: ev.MoveStarted) -> None:
        self.moves += 1
        self.clamped += e.clamped

    def on_move_ended(self, e: ev.MoveEnded) -> None:
        if isinstance(e.error, RobotUnavailable):
            self.last_error = f"robot: {e.error}"
        elif e.error is not None:
            self.last_error = f"move: {e.aborted}"

    def on_joints(self, e: ev.Joints) -> None:
        self.head = (e.yaw, e.pitch)
        self.robot_error = ""

    def on_joints_lost(self, e: ev.JointsLost) -> None:
        self.robot_error = e.error

    def on_loop_lag(self, e: ev.LoopLag) -> None:
        self.loop_lag.add(self.clock(), e.late_s)

    # ---- answers -----------------------------------------------------------------
    def _latency_ms(self, q: float) -> float | None:
        return _ms(self.scores.percentile(self.clock(), q))

    def _score_since(self) -> float | None:
        return self.ticking_since

    def input_lost(self) -> bool:
        """A live source is failed or reopening (slow scoring is then not the CPU's fault)."""
        return any(s.stats.state != "running" for s in self.sources if s.live)

    def health_state(self) -> tuple[str, list[str]]:
        """("starting" | "ok" | "degraded", the reasons): what `gazed health` and the status line say."""
        reasons = []
        rob = self.robot.status()
        if not rob.connected:
            reasons.append(f"robot: {rob.detail or 'not connected'}")
        elif self.robot_error:
            reasons.append(f"robot: {self.robot_error}")
        if rob.connected and rob.autonomy and rob.autonomy.get("error"):
            reasons.append(f"robot: autonomous life: {rob.autonomy['error']}")   # the head may be pulled two ways
        for s in self.sources:
            if s.stats.state == "failed":
                reasons.append(f"{s.kind}: {s.stats.error}")
        if self.hearing is not None:
            reasons += self.hearing.reasons()
        now = self.clock()
        if self.first_score_s is not None and self.scores.last_t is not None and not self.stop_requested:
            since = now - self.scores.last_t
            want = 1.0 / self.config.asd.interval_s
            steady = self.ticking_since is not None and now - self.ticking_since >= self.scores.window_s
            rate = self.scores.rate(now)
            if since > max(QUIET_S, 6 * self.config.asd.interval_s):
                reasons.append(f"scoring: nothing scored for {since:.1f} s")
            elif steady and rate < KEEP_UP * want and not self.input_lost():
                reasons.append(f"scoring: {rate:.1f}/s of {want:.1f}/s, the CPU cannot keep up")
        if self.first_score_s is None:
            return "starting", reasons
        return ("degraded" if reasons else "ok"), reasons

    def status_line(self) -> str:
        """The console's periodic one-line summary."""
        now = self.clock()
        head = "n/a" if self.head is None else f"{self.head[0]:+.1f}/{self.head[1]:+.1f}"
        cap = ", ".join(f"{s.kind} {s.stats.state}" for s in self.sources)
        p50, p95 = self._latency_ms(50), self._latency_ms(95)
        lat = "n/a" if p50 is None else f"p50 {p50:.0f} ms p95 {p95:.0f} ms"
        rob = self.robot.status()
        state, reasons = self.health_state()       # the same verdict `gazed health` gives
        if self.phase == "stopping":
            state = "stopping"
        elif reasons:
            state += " (" + "; ".join(reasons) + ")"
        line = (f"{state}; scoring {self.scores.rate(now, self._score_since()):.1f}/s ({lat}), "
                f"dropped {self.dropped}; moves {self.moves}, skipped {self.skipped}; head {head}; "
                f"capture {cap}; robot {'ok' if rob.connected else 'DOWN'}")
        if self.people is not None:
            line += f"; people {len(self.people())}"
        if self.hearing is not None:
            v = self.hearing.voice()
            line += f"; voice {'-' if v is None else 'yes' if v.speaking else 'no'}, doa {self.hearing.doa_state}"
        return line

    def report(self) -> dict[str, Any]:
        """`gazed health`'s reply (docs/daemon.md, "Health")."""
        now = self.clock()
        state, reasons = self.health_state()
        rob = self.robot.status()
        return {
            "state": state,
            "reasons": reasons,
            "uptime_s": round(now - self.t_start, 2),
            "source": self.source_label,
            "scoring": {
                "rate_hz": round(self.scores.rate(now, self._score_since()), 2),
                "latency_ms": {"p50": self._latency_ms(50), "p95": self._latency_ms(95),
                               "last": _ms(self.scores.last)},
                "scored": self.scores.total,
                "dropped_snapshots": self.dropped,
                "late_ticks": self.late,
                "stale_skipped": self.stale_ticks,
                "errors": self.score_errors,
                "first_score_s": None if self.first_score_s is None else round(self.first_score_s, 2),
                "stages_ms": stage_timings(self.timings),
            },
            "motion": {"controller": self.config.motion.controller, "moves": self.moves,
                       "skipped_fixations": self.skipped, "stays": self.stays, "clamped": self.clamped,
                       "moving": self.moving(),
                       "head": None if self.head is None else [round(self.head[0], 2), round(self.head[1], 2)]},
            "capture": {"sources": [s.status() for s in self.sources],
                        "buffer": {"span_s": round(self.buffer.span(), 3),
                                   "audio_gaps": self.buffer.stats.audio_gaps}},
            "robot": {"connected": rob.connected, "detail": rob.detail,
                      "reconnects": rob.reconnects, "last_error": rob.last_error,
                      **({"autonomous_life": rob.autonomy} if rob.autonomy is not None else {})},
            **({"people": self.people()} if self.people is not None else {}),
            **({"hearing": self.hearing.status()} if self.hearing is not None else {}),
            **({"attention": {"policy": self.config.attention.policy, "fixations_by_how": dict(self.hows)}}
               if self.people is not None else {}),
            "process": {"cpu_percent": round(self.cpu.percent(), 1) if self.cpu else None,
                        "loop_lag_ms_p95": _ms(self.loop_lag.percentile(now, 95)),
                        "rss_mb": round(procinfo.rss_mb(), 1)},
            "last_error": self.last_error,
        }

    def summary(self) -> dict[str, Any]:
        """The numbers the benchmark prints (README "Measured")."""
        now = self.clock()
        lat = sorted(self.scores.all_values())
        lags = self.loop_lag.all_values()
        return {
            "ran_s": round(now - self.t_start, 2),
            "scored": self.scores.total,
            "scoring_rate_hz": round(self.scores.total / max(now - self.ticking_since, 1e-6), 2)
            if self.ticking_since is not None else 0.0,
            "dropped_snapshots": self.dropped,
            "late_ticks": self.late,
            "latency_ms_p50": _percentile_ms(lat, 50),
            "latency_ms_p95": _percentile_ms(lat, 95),
            "scorer_ms_p50": _percentile_ms(self.scorer_ms, 50, 1.0),
            "scorer_ms_p95": _percentile_ms(self.scorer_ms, 95, 1.0),
            "first_score_s": None if self.first_score_s is None else round(self.first_score_s, 2),
            "cpu_percent_one_core": round(self.cpu.percent(), 1) if self.cpu else None,
            "cpu_percent_steady": round(self.cpu_steady.percent(), 1) if self.cpu_steady else None,
            "rss_mb_peak": round(max(self.peak_rss, procinfo.peak_rss_mb()), 1),
            "loop_lag_ms_p95": _percentile_ms(lags, 95),
            "loop_lag_ms_max": round(1000 * max(lags), 1) if lags else None,
            "moves": self.moves, "skipped_fixations": self.skipped, "stays": self.stays,
            "frames_dropped": sum(s.stats.frames_dropped for s in self.sources),
            "audio_overruns": sum(s.stats.audio_overruns for s in self.sources),
            **{k: int(self.timings[k]) for k in CACHE_COUNTS if k in self.timings},
        }


def describe(e: ev.ScoreError) -> str:
    """A failed tick in one line: "scoring: ValueError: ..." (the health's `last_error`)."""
    return f"{e.stage}: {type(e.error).__name__}: {e.error}"

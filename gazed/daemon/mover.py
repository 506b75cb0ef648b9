"""The motion task: one move at a time to a fixation, the VAE's human-like trajectory (or the
baseline's single interpolation) played on the robot from the head's measured pose.

A move is an asyncio task; a fixation that arrives while it runs is skipped by the
attender (`Attender.decide`), not queued. `cancel(reason)` stops it where the head is
(`Robot.play` stops the head when cancelled). Each move is said as `MoveStarted` /
`MoveEnded` events; `on_end` is called after every move (the daemon looks again at
what was skipped meanwhile).
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
from collections.abc import Callable
from typing import Any

import numpy as np

from gazed.attention import Choice
from gazed.clock import Clock
from gazed.config import MotionConfig
from gazed.daemon import events as ev
from gazed.daemon.compose import JOINTS_HZ, Generator
from gazed.robot.base import Robot, RobotUnavailable

SETTLE_TOL_DEG = 1.0      # a trajectory has ended once the head is this close to its end ...
SETTLE_MAX_S = 0.3        # ... or this long after its last sample (servo lag)


class Mover:
    """Plays moves on `robot` (see the module doc); `config` is `[motion]`, switched by an operator."""

    def __init__(self, robot: Robot, config: MotionConfig, *, generator: Generator | None,
                 make_generator: Callable[[], Generator] | None, emit: Callable[[ev.Event], None],
                 now: Callable[[], float], clock: Clock, on_end: Callable[[], None]) -> None:
        self.robot = robot
        self.config = config
        self.generator = generator
        self.make_generator = make_generator   # the VAE, when an operator switches to it
        self._emit, self._now, self._clock, self._on_end = emit, now, clock, on_end
        self.by_operator = False               # the current move is an operator's
        self._draws = np.random.default_rng(config.seed)   # one seed per VAE move (its variety)
        self._task: asyncio.Task | None = None
        self._cancel_reason = "shutdown"       # why the move task was cancelled

    def moving(self) -> bool:
        """Whether a move is under way."""
        return self._task is not None and not self._task.done()

    def start(self, choice: Choice, *, operator: bool) -> None:
        """The move task to `choice` (the caller made sure no move runs)."""
        self.by_operator = operator
        self._cancel_reason = "shutdown"
        self._task = asyncio.create_task(self._run(choice), name="move")

    async def cancel(self, reason: str, timeout_s: float = 0.5) -> None:
        """Stop the current move where the head is, waiting for it at most `timeout_s`."""
        if self._task is not None and self.moving():
            self._cancel_reason = reason
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await asyncio.wait_for(asyncio.shield(self._task), timeout_s)

    async def _run(self, choice: Choice) -> None:
        robot, cfg = self.robot, self.config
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
                self._emit(begun(self._now()))
                await robot.move_to(ty, tp, cfg.baseline_speed_fraction, epoch=epoch)
            else:
                assert self.generator is not None
                seed = int(self._draws.integers(2**31)) if self.generator.variability > 0 else None
                traj = self.generator.generate(ty - y0, tp - p0, start=(y0, p0), limits=robot.limits, seed=seed)
                # end the move where the head has arrived, not after the 2 s padding
                traj = traj.settled(cfg.settle_tol_deg)
                pos = traj.offset(y0, p0)
                started = True
                self._emit(begun(self._now(), fps=traj.fps, trajectory=pos, draw_seed=seed))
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
            self._emit(ev.MoveEnded(self._now(), started, **end))
            self.by_operator = False
            asyncio.get_running_loop().call_soon(self._on_end)     # what was skipped meanwhile, now

    async def _settle(self, yaw: float, pitch: float) -> None:
        deadline = self._clock() + SETTLE_MAX_S
        while self._clock() < deadline:
            y, p = await self.robot.read_joints()
            if abs(y - yaw) <= SETTLE_TOL_DEG and abs(p - pitch) <= SETTLE_TOL_DEG:
                return
            await asyncio.sleep(1.0 / JOINTS_HZ / 2)

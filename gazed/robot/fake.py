"""The dry-run robot: a `SimulatedHead` in this process, on the daemon's clock (`gazed.clock`).

No task runs: every call first steps the simulation to "now", so the head
moves exactly as much as real time passed between calls, and an idle fake
costs nothing.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Sequence
from typing import Literal

from gazed.config import RobotConfig
from gazed.robot.base import NAO_HEAD, JointLimits, Robot, RobotStatus, RobotUnavailable, head_limits
from gazed.robot.sim import SimulatedHead


class FakeRobot(Robot):
    """A simulated Nao head with the real joint limits, a speed cap and a servo lag."""

    def __init__(
        self,
        servo_lag_s: float = 0.06,
        speed_limit_dps: float = 400.0,
        *,
        limits: JointLimits = NAO_HEAD,
        yaw: float = 0.0,
        pitch: float = 0.0,
        stiffness: float = 1.0,
        stiffness_on_exit: float = 1.0,
        play_mode: Literal["stream", "interpolation"] = "interpolation",
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.limits = limits
        self.head = SimulatedHead(limits, speed_limit_dps, servo_lag_s, yaw, pitch, stiffness=0.0)
        self._stiffness = stiffness
        self._stiffness_on_exit = stiffness_on_exit
        self.play_mode = play_mode
        self.clock = clock
        self._last = clock()
        self._open = False
        self.clamped_count = 0  # commands cut to the joint limits

    def use_clock(self, clock: Callable[[], float]) -> None:
        """Run on `clock` from now on (a simulated run's: `gazed.clock`)."""
        self.clock, self._last = clock, clock()

    @classmethod
    def from_config(cls, config: RobotConfig, **kw) -> "FakeRobot":
        return cls(config.servo_lag_s, config.speed_limit_dps, stiffness=config.stiffness,
                   stiffness_on_exit=config.stiffness_on_exit, play_mode=config.play,
                   **{"limits": head_limits(config.model), **kw})

    def _advance(self) -> None:
        now = self.clock()
        if now > self._last:
            self.head.step(now - self._last)
        self._last = max(self._last, now)

    def _check(self, epoch: int | None) -> None:
        if not self._open:
            raise RobotUnavailable("simulated head: not connected")
        if epoch is not None and epoch != self.pose_epoch:
            raise RobotUnavailable("the pose this move was built on is stale")

    async def connect(self, *, required: bool = True) -> None:
        self._advance()
        self.head.set_stiffness(self._stiffness)
        self._open = True

    async def read_joints(self) -> tuple[float, float]:
        self._check(None)
        self._advance()
        return self.head.measured()

    async def commanded(self) -> tuple[float, float]:
        """The controller's reference angles (what getAngles(names, False) says)."""
        self._advance()
        return self.head.commanded()

    async def set_target(self, yaw: float, pitch: float, speed_fraction: float | None = None,
                         *, epoch: int | None = None) -> bool:
        self._check(epoch)
        self._advance()
        clamped = self.head.command(yaw, pitch, speed_fraction)
        self.clamped_count += clamped
        return clamped

    async def play(self, times: Sequence[float], yaws: Sequence[float], pitches: Sequence[float],
                   *, epoch: int | None = None) -> bool:
        """As the qi backend: one timed interpolation the head follows on its
        own (`play_mode = "interpolation"`), or streamed set-points."""
        if self.play_mode == "stream":
            return await super().play(times, yaws, pitches, epoch=epoch)
        if not (len(times) == len(yaws) == len(pitches)):
            raise ValueError("times, yaws and pitches differ in length")
        self._check(epoch)
        keys = [(float(t), float(y), float(p)) for t, y, p in zip(times, yaws, pitches) if t > 0]
        if not keys:
            return False
        self._advance()
        clamped = self.head.interpolate([(t, y) for t, y, _ in keys], [(t, p) for t, _, p in keys])
        self.clamped_count += clamped
        try:
            await asyncio.sleep(keys[-1][0])
        except asyncio.CancelledError:
            await self.stop()
            raise
        return clamped

    async def stop(self) -> None:
        self._advance()
        self.head.hold()

    def status(self) -> RobotStatus:
        return RobotStatus(self._open, "simulated head" if self._open else "simulated head: closed")

    async def close(self) -> None:
        if self._open:
            self._advance()
            self.head.hold()
            self.head.set_stiffness(self._stiffness_on_exit)
        self._open = False

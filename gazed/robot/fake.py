"""The dry-run robot: a `SimulatedHead` in this process, on the daemon's clock (`gazed.clock`).

No task runs: every call first steps the simulation to "now", so the head
moves exactly as much as real time passed between calls, and an idle fake
costs nothing.

`outage(seconds, restart=...)` takes it off the network for a while, as a Nao
whose Wi-Fi drops or whose NAOqi restarts: meanwhile every call raises
`RobotUnavailable` and `status()` says disconnected; then it is back under a
new `pose_epoch` (a move built on the old pose is refused), restarted at its
rest pose if `restart`. The behaviour tests script it on simulated time.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Sequence
from typing import Literal

from gazed.config import RobotConfig
from gazed.robot.base import NAO_HEAD, JointLimits, Robot, RobotStatus, RobotUnavailable, head_limits
from gazed.robot.sim import SimulatedHead

OUTAGE_POLL_S = 0.05   # a move under way notices an outage within this long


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
        self._down_until: float | None = None   # off the network until then (`outage`)
        self._restart = False
        self._reconnects = 0
        self._last_error = ""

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

    def outage(self, seconds: float, *, restart: bool = False) -> None:
        """Off the network for `seconds` from now; back under a new pose epoch, at (0, 0) with
        stiffness as at start if `restart` (NAOqi restarted)."""
        if seconds <= 0:
            raise ValueError("an outage lasts > 0 s")
        self._advance()
        self._down_until, self._restart = self.clock() + float(seconds), restart
        self._last_error = "simulated head: disconnected (outage)"
        self.head.hold()

    def _down(self) -> bool:
        """Off the network now? Coming back is a reconnection: a new pose epoch."""
        if self._down_until is None:
            return False
        if self.clock() < self._down_until:
            return True
        self._down_until = None
        self._advance()
        if self._restart:
            self.head = SimulatedHead(self.limits, self.head.speed_limit_dps, self.head.servo_lag_s, 0.0, 0.0,
                                      stiffness=self._stiffness)
            self.head.t = self._last
        self.pose_epoch += 1
        self._reconnects += 1
        return False

    def _check(self, epoch: int | None) -> None:
        if not self._open:
            raise RobotUnavailable("simulated head: not connected")
        if self._down():
            raise RobotUnavailable("simulated head: disconnected (outage)")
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
        self._check(None)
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
        end = self.clock() + keys[-1][0]
        try:
            while (left := end - self.clock()) > 0:
                await asyncio.sleep(min(left, OUTAGE_POLL_S))
                if self._down_until is not None:      # the interpolation's call fails with the connection
                    raise RobotUnavailable("simulated head: disconnected during the move (outage)")
        except asyncio.CancelledError:
            await self.stop()
            raise
        return clamped

    async def stop(self) -> None:
        if self._down():
            return
        self._advance()
        self.head.hold()

    def status(self) -> RobotStatus:
        if self._open and self._down():
            return RobotStatus(False, "simulated head: disconnected (outage)", self._reconnects, self._last_error)
        return RobotStatus(self._open, "simulated head" if self._open else "simulated head: closed",
                           self._reconnects, self._last_error)

    async def close(self) -> None:
        if self._open:
            self._advance()
            self.head.hold()
            self.head.set_stiffness(self._stiffness_on_exit)
        self._open = False

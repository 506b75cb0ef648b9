"""The model's draws executed over real qi by the fake Nao (`gazed eval naturalness --over-qi N`).

The in-process evaluation drives the simulated head directly. Here the same
moves go the way the daemon sends them to a robot: `QiRobot.play` over a qi
session to `gazed fake-robot` in its own process, in real time, and the head's
encoders are read back from the fake Nao's control-cycle trace (its
`GazedFakeNao.trace`). Each move starts from the centre: the head is brought
back with the robot's own `setAngles` and left to settle first. The encoder
log is then measured exactly as the in-process one (`naturalness.Execution`).
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable, Sequence

import numpy as np

from gazed.config import Config
from gazed.evaluation.naturalness import Execution
from gazed.motion.generator import MotionGenerator
from gazed.naoqi_api import import_qi
from gazed.robot.naoqi import QiRobot

HOME_SPEED_FRACTION = 0.3     # back to the centre between moves, with the robot's own controller
HOME_TOL_DEG = 0.3
TAIL_S = 0.3                  # encoder log kept after the trajectory's last sample


async def _home(robot: QiRobot, timeout_s: float = 5.0) -> None:
    epoch = robot.pose_epoch
    await robot.read_joints()                  # a (re)connected robot takes no set-point before this
    await robot.set_target(0.0, 0.0, HOME_SPEED_FRACTION, epoch=epoch)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        y, p = await robot.read_joints()
        if abs(y) <= HOME_TOL_DEG and abs(p) <= HOME_TOL_DEG:
            break
        await asyncio.sleep(0.05)
    await asyncio.sleep(0.1)


async def execute_over_qi(url: str, moves: Sequence[tuple[MotionGenerator, np.ndarray, int | None]],
                          config: Config, progress: Callable[[int], None] | None = None) -> list[Execution]:
    """Play each (model, target relative to the centre, draw seed) over qi; the fake Nao's
    encoders per move."""
    qi = import_qi()
    ctl_session = qi.Session()
    ctl_session.connect(url)
    ctl = ctl_session.service("GazedFakeNao")
    robot = QiRobot(url, play_mode=config.robot.play)
    await robot.connect()
    out: list[Execution] = []
    try:
        for i, (gen, target, seed) in enumerate(moves):
            ty, tp = (float(v) for v in target)
            await _home(robot)
            epoch = robot.pose_epoch
            y0, p0 = await robot.read_joints()
            traj = gen.generate(ty - y0, tp - p0, start=(y0, p0), limits=robot.limits, seed=seed)
            traj = traj.settled(config.motion.settle_tol_deg)
            pos = traj.offset(y0, p0)
            t0 = time.monotonic()
            await robot.play(traj.times.tolist(), pos[:, 0].tolist(), pos[:, 1].tolist(), epoch=epoch)
            await asyncio.sleep(max(0.0, t0 + traj.duration_s + TAIL_S - time.monotonic()))
            trace = np.array(json.loads(ctl.trace(t0 - 0.05)), dtype=np.float64).reshape(-1, 5)
            t = trace[:, 0] - t0
            keep = t >= 0
            t = np.concatenate([[0.0], t[keep]])
            yaw = np.concatenate([[y0], trace[keep, 1]])
            pitch = np.concatenate([[p0], trace[keep, 2]])
            ey, ep, _ = robot.limits.clamp(float(ty), float(tp))
            out.append(Execution((ey, ep), t, yaw, pitch, planned=pos, planned_fps=traj.fps))
            if progress is not None:
                progress(i + 1)
    finally:
        await robot.close()
        ctl_session.close()
    return out

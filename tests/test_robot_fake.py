"""The dry-run robot: the simulated head behind the `Robot` interface, on a clock."""

import asyncio
import time

import pytest

from gazed import robot as robot_pkg
from gazed.config import Config, RobotConfig
from gazed.robot.base import NAO_HEAD, RobotUnavailable
from gazed.robot.fake import FakeRobot
from gazed.robot.sim import PITCH_MAX_SPEED_DPS, YAW_MAX_SPEED_DPS


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def run(coro):
    return asyncio.run(coro)


async def first_reading(r, ok):
    """Read the encoders until `ok(yaw, pitch)`: the head settling, or under way, takes the
    time it takes (on a loaded machine, longer than on this one); that reading."""
    while not ok(*(pose := await r.read_joints())):
        await asyncio.sleep(0.01)
    return pose


def test_from_config_and_factory():
    cfg = Config(robot=RobotConfig(servo_lag_s=0.1, speed_limit_dps=123.0))
    r = robot_pkg.create(cfg, dry_run=True)
    assert isinstance(r, FakeRobot)
    assert r.head.servo_lag_s == 0.1 and r.head.speed_limit_dps == 123.0
    assert r.limits == NAO_HEAD
    assert not r.status().connected


def test_the_head_moves_with_the_clock_only():
    clock = Clock()
    r = FakeRobot(servo_lag_s=0.0, speed_limit_dps=100.0, clock=clock)

    async def go():
        await r.connect()
        assert r.status().connected
        assert await r.read_joints() == (0.0, 0.0)
        assert await r.set_target(30.0, -10.0) is False
        assert await r.read_joints() == (0.0, 0.0)      # no time has passed
        clock.t += 0.1
        y, p = await r.read_joints()
        assert y == pytest.approx(10.0) and p == pytest.approx(-10.0)
        assert await r.commanded() == pytest.approx((30.0, -10.0))
        clock.t += 1.0
        assert await r.read_joints() == pytest.approx((30.0, -10.0))
        assert await r.set_target(150.0, 0.0) is True   # clamped, and says so
        clock.t += 2.0
        assert (await r.read_joints())[0] == pytest.approx(119.5)
        assert r.clamped_count == 1
        await r.close()
        assert not r.status().connected
        with pytest.raises(RobotUnavailable):
            await r.read_joints()
        with pytest.raises(RobotUnavailable):
            await r.set_target(0.0, 0.0)

    run(go())


def test_stale_epoch_is_refused():
    r = FakeRobot()

    async def go():
        await r.connect()
        epoch = r.pose_epoch
        await r.set_target(1.0, 1.0, epoch=epoch)
        r.pose_epoch += 1          # what a reconnecting backend does
        with pytest.raises(RobotUnavailable):
            await r.set_target(1.0, 1.0, epoch=epoch)
        await r.set_target(1.0, 1.0)   # without an epoch nothing is checked

    run(go())


def test_stop_holds_where_the_head_is():
    clock = Clock()
    r = FakeRobot(servo_lag_s=0.0, speed_limit_dps=100.0, clock=clock)

    async def go():
        await r.connect()
        await r.set_target(50.0, 0.0)
        clock.t += 0.2
        await r.stop()
        clock.t += 1.0
        assert (await r.read_joints())[0] == pytest.approx(20.0)

    run(go())


def test_close_sets_the_exit_stiffness_and_leaves_the_head():
    clock = Clock()
    r = FakeRobot(servo_lag_s=0.0, stiffness_on_exit=0.0, clock=clock)

    async def go():
        await r.connect()
        await r.set_target(20.0, 5.0)
        clock.t += 1.0
        await r.close()

    run(go())
    assert r.head.stiffness == 0.0
    assert r.head.measured() == pytest.approx((20.0, 5.0))
    assert r.head.target() == pytest.approx((20.0, 5.0))


def test_play_streams_a_trajectory_on_the_real_clock():
    r = FakeRobot(servo_lag_s=0.02, speed_limit_dps=400.0, play_mode="stream")
    times = [i / 30 for i in range(10)]
    yaws = [3.0 * i for i in range(10)]
    pitches = [-1.0 * i for i in range(10)]
    sent = []
    orig = r.set_target

    async def spy(y, p, speed_fraction=None, *, epoch=None):
        sent.append((time.monotonic(), y))
        return await orig(y, p, speed_fraction, epoch=epoch)

    r.set_target = spy

    async def go():
        await r.connect()
        t0 = time.monotonic()
        clamped = await r.play(times, yaws, pitches)
        elapsed = time.monotonic() - t0
        # the servo settles on the last sample (20 ms lag)
        pose = await asyncio.wait_for(first_reading(r, lambda y, p: abs(y - 27.0) <= 0.05 and abs(p + 9.0) <= 0.05), 60)
        return clamped, elapsed, pose

    clamped, elapsed, pose = run(go())
    assert clamped is False
    assert times[-1] - 0.01 <= elapsed < times[-1] + 1.0
    assert sent[-1][1] == 27.0                      # the last sample always goes out
    assert [s[1] for s in sent] == sorted(s[1] for s in sent)
    assert pose == pytest.approx((27.0, -9.0), abs=0.05)


def test_play_as_one_timed_interpolation():
    """The default: the head follows the keys on its own clock, set-points are not streamed."""
    clock = Clock()
    r = FakeRobot(servo_lag_s=0.0, speed_limit_dps=400.0, clock=clock)
    assert r.play_mode == "interpolation"
    r.set_target = None     # must not be used

    async def go():
        await r.connect()
        t0 = time.monotonic()
        task = asyncio.create_task(r.play([0.0, 0.2, 0.4], [0.0, 20.0, 10.0], [0.0, 5.0, 150.0]))
        await asyncio.sleep(0)
        clock.t += 0.1
        mid = await r.read_joints()
        await asyncio.sleep(0.1)
        assert not task.done()                # the last key is not due on the robot's clock yet
        clock.t += 0.4
        clamped = await task
        return clamped, time.monotonic() - t0, mid, await r.read_joints()

    clamped, took, mid, end = run(go())
    assert clamped is True and r.clamped_count == 1
    assert took < 1.5                         # returns once the last key is due on its clock
    assert mid == pytest.approx((10.0, 2.5))
    assert end == pytest.approx((10.0, NAO_HEAD.pitch_range(10.0)[1]))   # the range at that yaw


@pytest.mark.parametrize("mode", ["stream", "interpolation"])
def test_cancelling_play_stops_the_head(mode):
    r = FakeRobot(servo_lag_s=0.0, speed_limit_dps=20.0, play_mode=mode)

    async def go():
        await r.connect()
        task = asyncio.create_task(r.play([0.0, 0.01, 1.0], [0.0, 50.0, 50.0], [0.0, 0.0, 0.0]))
        await asyncio.wait_for(first_reading(r, lambda y, p: y > 2.0), 60)      # under way
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        y0 = (await r.read_joints())[0]
        await asyncio.sleep(0.2)
        return y0, (await r.read_joints())[0]

    y0, y1 = run(go())
    assert 2.0 < y0 < 45.0          # under way, not there (50 deg at 20 deg/s)
    assert y1 == pytest.approx(y0, abs=1e-6)


def test_move_to_is_the_baseline_and_pitch_ends_first():
    """The robot's own interpolation at a speed fraction, joint by joint."""

    class Ticks:            # 5 ms pass at every look at the clock: deterministic
        t = 0.0

        def __call__(self):
            self.t += 0.005
            return self.t

    f = 0.5
    r = FakeRobot(servo_lag_s=0.02, speed_limit_dps=400.0, clock=Ticks())
    log = []
    orig = r.read_joints

    async def spy():
        pose = await orig()
        log.append((r._last, *pose))
        return pose

    r.read_joints = spy

    async def go():
        await r.connect()
        t0 = r._last
        clamped = await r.move_to(60.0, 10.0, f, tol_deg=0.3, poll_s=0.001)
        return clamped, t0

    clamped, t0 = run(go())
    assert clamped is False
    assert log[-1][1:] == pytest.approx((60.0, 10.0), abs=0.3)       # returned on arrival
    t_pitch = next(t for t, _, p in log if abs(p - 10.0) < 0.3) - t0
    t_yaw = next(t for t, y, _ in log if abs(y - 60.0) < 0.3) - t0
    # reference at f * max speed, then about 2-3 lag constants to get within 0.3 deg
    assert t_yaw == pytest.approx(60.0 / (f * YAW_MAX_SPEED_DPS) + 0.08, abs=0.04)
    assert t_pitch == pytest.approx(10.0 / (f * PITCH_MAX_SPEED_DPS) + 0.07, abs=0.04)
    assert t_yaw - t_pitch > 0.15


def test_move_to_returns_when_the_head_does_not_move():
    """A head that cannot get there (here: limp) does not hang the motion task."""
    r = FakeRobot(stiffness=0.0)

    async def go():
        await r.connect()
        t0 = time.monotonic()
        await r.move_to(40.0, 0.0, 0.1)
        return time.monotonic() - t0, await r.read_joints()

    took, pose = run(go())
    assert pose == (0.0, 0.0)
    assert 0.25 <= took < 1.5          # gave up once it saw no motion, not after the move's 0.8 s + 1.5

"""Simulated time: the clock, the clocked worker, cost profiles and `gazed sim` end to end.

The daemon's behaviour tests run on it (tests/test_behaviour.py); here: that the
loop's time jumps and keeps order, that a job's result comes when its cost says,
that a profile is read or refused in one line, that two runs of the same inputs,
seed and profile give the same bytes, and that a slower profile behaves as a
slower machine (fewer faces rescored a tick, late ticks).
"""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gazed.clock import is_simulated, run_simulated, sleep_until
from gazed.errors import GazedError
from gazed.sim import ClockedWorker, CostProfile
from helpers import ROOT, SLOW_CPU, read_jsonl, simulate

ROOM = ROOT / "gazed" / "assets" / "demo_room.toml"


# ---- the clock ----------------------------------------------------------------------------
def test_simulated_time_jumps_to_each_timer_in_order_and_takes_no_wall_time():
    seen = []

    async def main():
        loop = asyncio.get_running_loop()
        assert is_simulated()

        async def every(name, period, n):
            for _ in range(n):
                await asyncio.sleep(period)
                seen.append((round(loop.time(), 6), name))

        t0 = time.perf_counter()
        await asyncio.gather(every("a", 0.5, 4), every("b", 0.7, 3))
        with pytest.raises(TimeoutError):
            await asyncio.wait_for(asyncio.sleep(3600), 60)
        await sleep_until(loop.time, loop.time() + 0.25)
        return loop.time(), time.perf_counter() - t0

    end, wall = run_simulated(main())
    assert seen == [(0.5, "a"), (0.7, "b"), (1.0, "a"), (1.4, "b"), (1.5, "a"), (2.0, "a"), (2.1, "b")]
    assert end == pytest.approx(2.1 + 60 + 0.25)
    assert wall < 5.0                      # an hour of sleeping is not waited for (generous: any machine)
    assert not is_simulated()


def test_a_thread_posting_to_the_simulated_loop_is_heard():
    import threading

    async def main():
        loop = asyncio.get_running_loop()
        fut = loop.create_future()
        threading.Thread(target=lambda: loop.call_soon_threadsafe(fut.set_result, 42)).start()
        return await fut               # nothing scheduled: the loop waits for the real wake-up

    assert run_simulated(main()) == 42


# ---- the clocked worker -----------------------------------------------------------------------
def test_the_clocked_worker_delivers_each_job_after_its_cost_one_at_a_time():
    async def main():
        loop = asyncio.get_running_loop()
        worker = ClockedWorker(loop.time, lambda fn, measured: 0.3)
        a = asyncio.wrap_future(worker.submit(lambda: "a"))
        b = asyncio.wrap_future(worker.submit(lambda: "b"))     # queued behind a
        assert worker.busy
        got = []
        for fut in asyncio.as_completed([a, b]):
            got.append((await fut, round(loop.time(), 6)))
        assert not worker.busy
        boom = asyncio.wrap_future(worker.submit(lambda: 1 / 0))
        with pytest.raises(ZeroDivisionError):
            await boom
        worker.shutdown()
        with pytest.raises(RuntimeError):
            worker.submit(lambda: None)
        return got, worker.charged_s

    got, charged = run_simulated(main())
    assert got == [("a", 0.3), ("b", 0.6)]
    assert charged == pytest.approx(0.9)


# ---- cost profiles ------------------------------------------------------------------------------
def test_a_profile_charges_per_frame_searched_and_per_face_run():
    p = CostProfile(load_s=1.0, tick_fixed_ms=2.0, detect_ms_per_frame=10.0, mfcc_ms=1.0, crop_ms_per_face=3.0,
                    model_ms_per_face=100.0)
    t = p.charge({"detection": 99.0, "model": 1.0, "total": 500.0, "detected_frames": 2, "faces_run": 3})
    assert (t["detection"], t["crops"], t["model"], t["mfcc"]) == (20.0, 9.0, 300.0, 1.0)
    assert t["total"] == pytest.approx(2 + 20 + 9 + 1 + 300)
    silent = p.charge({"total": 50.0, "detected_frames": 1, "faces_run": 0})
    assert silent["total"] == pytest.approx(2 + 10)
    assert CostProfile.from_json(p.to_json()) == p


def test_the_shipped_profile_is_read(tmp_path):
    p = CostProfile.load(SLOW_CPU)
    assert p.model_ms_per_face > 0 and p.cpu.get("class")


@pytest.mark.parametrize("text, says", [
    ("{nope", "not JSON"),
    ('{"kind": "other"}', "not a gazed cost profile"),
    ('{"kind": "gazed-cost-profile", "version": 9}', "version 9"),
    ('{"kind": "gazed-cost-profile", "version": 1, "load_s": 1, "tick_fixed_ms": 1, "detect_ms_per_frame": 1, '
     '"mfcc_ms": 1, "crop_ms_per_face": 1, "model_ms_per_face": -5}', "model_ms_per_face must be a number >= 0"),
    ('{"kind": "gazed-cost-profile", "version": 1, "speed": 2}', "unknown key 'speed'"),
])
def test_a_bad_profile_is_one_line(tmp_path, text, says):
    f = tmp_path / "p.json"
    f.write_text(text)
    with pytest.raises(GazedError, match=says):
        CostProfile.load(f)


def gazed(*args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gazed", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600)


def test_gazed_sim_refuses_bad_input_in_one_line(tmp_path):
    for args, says in [(["--cost", str(tmp_path / "none.json")], "no such file"),
                       ([str(ROOM), "--source", str(ROOM)], "two inputs"),
                       ([str(tmp_path / "missing.toml")], "missing.toml"),
                       (["--duration", "-1"], "--duration must be a positive")]:
        r = gazed("sim", *args, cwd=tmp_path)
        assert r.returncode == 2, (args, r.stderr)
        assert says in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr


# ---- whole runs -----------------------------------------------------------------------------------
@pytest.mark.slow
def test_two_runs_of_the_same_room_seed_and_profile_write_the_same_bytes(tmp_path):
    runs = []
    for name in ("one", "two"):
        out = tmp_path / name
        out.mkdir()
        r = gazed("sim", str(ROOM), "--duration", "6", "--cost", str(SLOW_CPU), "--record", str(out / "r.jsonl"),
                  "--no-figures", "--json", cwd=out)
        assert r.returncode == 0, r.stderr
        runs.append(((out / "r.jsonl").read_bytes(), json.loads(r.stdout)))
    (a, ja), (b, jb) = runs
    assert a == b
    lines = [json.loads(x) for x in a.splitlines()]
    assert {x["type"] for x in lines} >= {"world", "faces", "fixation", "joints"}
    assert ja["scored"] == jb["scored"] >= 8          # 6 s at 2 a second, once the buffer is full
    assert 6.0 <= ja["simulated_s"] <= 7.0            # --duration, then the shutdown (its moves bounded)
    assert "report" in ja and ja["report"]["turns"]


@pytest.mark.slow
def test_a_slower_cpu_rescores_fewer_faces_a_tick_and_falls_behind(tmp_path):
    """The same room on a profile 8x slower per face: the budget rescores fewer faces a tick
    (`fresh: false`), and ticks come late or are dropped; on a fast one, never."""
    fast = CostProfile.load(SLOW_CPU).to_json() | {"model_ms_per_face": 10.0, "detect_ms_per_frame": 5.0}
    slow = fast | {"model_ms_per_face": 700.0, "detect_ms_per_frame": 40.0}
    got = {}
    for name, prof in (("fast", fast), ("slow", slow)):
        f = tmp_path / f"{name}.json"
        f.write_text(json.dumps(prof))
        rec = simulate(tmp_path, room=ROOM, cost=f, duration=8.0, name=name)
        faces = [r for r in rec if r["type"] == "faces"]
        stale = sum(1 for r in faces for x in r["faces"] if x.get("fresh") is False)
        got[name] = (len(faces), stale)
    assert got["fast"][1] == 0, got
    assert got["slow"][1] > 0, got
    assert got["slow"][0] < got["fast"][0], got      # late and dropped ticks: fewer scored


@pytest.mark.slow
def test_the_demo_room_runs_faster_than_real_time_on_its_profile(tmp_path):
    """What the wall clock does not decide: the simulated span. (Its speed is a benchmark's
    business; here only that an hour-long wait is not waited for: the drain after the end.)"""
    rec = simulate(tmp_path, room=ROOM, duration=3.0)
    assert max(r["t"] for r in rec) <= 3.2
    assert read_jsonl(tmp_path / "sim.jsonl") == rec

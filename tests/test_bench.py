"""The benchmark commands run and print the figures their issues name (the numbers
themselves are measured by running them, not here: a test cannot time on a shared CI box)."""

import json
import subprocess
import sys

KEYS_ASD = {"model_ms_per_face", "eager_ms_per_face", "tick_ms", "detection_ms", "crops_ms", "mfcc_ms",
            "model_ms", "speedup_vs_eager"}
KEYS_DAEMON = {"scoring_rate_hz", "dropped_snapshots", "latency_ms_p95", "cpu_percent_one_core",
               "rss_mb_peak", "first_score_s"}


def _json(*args: str, timeout: float = 300) -> dict:
    r = subprocess.run([sys.executable, "-m", "gazed", "bench", *args], capture_output=True, text=True,
                       timeout=timeout)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout[r.stdout.index("{"):])


def test_bench_asd_json_has_every_stage_and_the_eager_comparison():
    d = _json("asd", "--faces", "2", "--ticks", "2", "--json")
    assert KEYS_ASD <= set(d), sorted(d)
    assert d["faces"] == 2 and d["faces_tracked"] == 2 and d["ticks"] == 2
    assert d["buffer_frames"] == 25 and d["new_s_per_tick"] == 0.5
    assert 0 < d["model_ms_per_face"] < d["eager_ms_per_face"]
    ratio = d["eager_ms_per_face"] / d["model_ms_per_face"]
    assert abs(d["speedup_vs_eager"] - ratio) < 0.02 * ratio
    assert d["tick_ms"] >= d["model_ms"] > 0


def test_bench_daemon_reports_the_issue_figures_from_a_real_run():
    d = _json("daemon", "--duration", "4")
    assert KEYS_DAEMON <= set(d), sorted(d)
    assert d["fps"] == 30.0 and d["faces"] == 3
    assert d["scored"] >= 3 and d["rss_mb_peak"] > 50 and 0 < d["first_score_s"] < 30


def test_bench_robot_times_both_playback_modes_over_qi():
    d = _json("robot", "--moves", "2", "--outages", "0.5", "--json")
    modes = {t["mode"] for t in d["tracking"]}
    assert modes == {"stream", "interpolation"}, modes
    for t in d["tracking"]:
        assert t["moves"] == 2 and t["end_error_deg"] < 1.0

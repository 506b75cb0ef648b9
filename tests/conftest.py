"""Fixtures shared by the tests, and how many test processes run at once.

The suite runs with `-n auto --dist loadfile` (pyproject's addopts; pytest-xdist): a test
file at a time per worker, two workers wherever there are two cores. The behaviour of the
daemon (who the head follows, how fast, what it finds) is judged on simulated time, with
the scorer's work charged at a cost profile (tests/helpers.py `simulate`), so a test beside
another decides exactly as it would alone; the tests that keep the wall clock (signals,
sockets, devices, the browser, one end-to-end run per mode) bound only what does not
depend on the machine's speed, or derive their bounds from what the same run measured.
`GAZED_TEST_WORKERS=N` overrides (0: one after another, as plain pytest).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from helpers import ASD_FIXTURE


def pytest_xdist_auto_num_workers(config) -> int:
    forced = os.environ.get("GAZED_TEST_WORKERS")
    if forced:
        return max(0, int(forced))
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    workers = 2 if cores >= 2 else 0
    print(f"gazed tests: {'two files at a time' if workers else 'one after another'} ({cores} cores; "
          "GAZED_TEST_WORKERS=N overrides)")
    return workers


@pytest.fixture(scope="session")
def ref() -> dict[str, np.ndarray]:
    """The Light-ASD parity fixture (inputs and reference logits), as arrays."""
    with np.load(ASD_FIXTURE, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}

"""The examples in python/examples, run in --quick mode as scripts.

Each runs as a subprocess of this interpreter and writes its figures to a
JSON file; the tests assert what the figures mean (targets reached, two
controllers agreeing, a distributed batch equal to the serial one), never
how fast anything ran: timings are only required to be finite and positive.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TIMEOUT = 600  # [s], a generous bound for a slow CI machine; the runs take seconds


def run(script: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )


def figures(done: subprocess.CompletedProcess, path: Path) -> dict:
    assert path.is_file(), f"no JSON written\nstdout:\n{done.stdout}\nstderr:\n{done.stderr}"
    return json.loads(path.read_text())


def finite_positive(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def test_ur5_pink_comparison(tmp_path):
    out = tmp_path / "ur5.json"
    done = run("ur5_pink_comparison.py", "--quick", "--json", str(out))
    assert done.returncode == 0, f"stdout:\n{done.stdout}\nstderr:\n{done.stderr}"
    f = figures(done, out)
    hqp_times, pink_times = f["reach_time_s"]["hqp"], f["reach_time_s"]["pink"]
    assert len(hqp_times) == len(pink_times) == 5
    # hqp reaches every target (1 mm, 1 mrad) within the hold, and so does pink.
    assert all(t is not None and 0.0 < t < f["hold_s"] for t in hqp_times), hqp_times
    assert all(t is not None and 0.0 < t < f["hold_s"] for t in pink_times), pink_times
    # The two controllers solve the same problem (same gains once pink's
    # per-tick gain is alpha = rate * dt) and their reach times agree to
    # within one tick. Measured: identical to the tick in --quick and full
    # runs (0.566, 0.588, 0.628, 0.698, 0.594 s for both). Tick by tick
    # their errors differ by at most 7.3e-6 (m or rad), while near the
    # threshold the error falls by ~2e-5 per tick (10 1/s x 1e-3 x 2 ms), so
    # the crossing can move by at most one tick, never more.
    tolerance = f["dt"] + 1e-9
    for i, (h, p) in enumerate(zip(hqp_times, pink_times)):
        assert abs(h - p) <= tolerance, f"target {i + 1}: hqp {h} s, pink {p} s"
    # The Python loop through the bindings computes exactly what the same
    # loop in Rust computes (measured: 0.0).
    timing = f["timing"]
    assert timing["max_q_difference_python_vs_rust"] <= 1e-12
    for name, value in timing["median_tick_s"].items():
        assert finite_positive(value), (name, value)
    assert finite_positive(timing["ratio_python_binding_over_rust"])
    assert finite_positive(timing["ratio_pink_over_python_binding"])


def test_dask_reachability(tmp_path):
    out = tmp_path / "dask.json"
    done = run("dask_reachability.py", "--quick", "--json", str(out))
    f = figures(done, out)
    assert f["workers"] == 2
    assert f["chunks"] > f["workers"]
    assert f["model_loads_per_worker"] == [1, 1], "the model is loaded once per worker"
    assert 0.0 < f["converged_fraction"] <= 1.0
    # The batch gathered from Dask equals the serial batch on the whole grid.
    check = f["check"]
    assert check["converged_flags_equal"], check
    assert check["max_q_difference"] <= 1e-12, check
    assert f["check_passed"]
    assert finite_positive(f["dask_problems_per_s"])
    assert finite_positive(f["serial_problems_per_s"])
    assert done.returncode == 0, f"stdout:\n{done.stdout}\nstderr:\n{done.stderr}"


@pytest.mark.parametrize(
    "script, args",
    [
        ("ur5_pink_comparison.py", ["--quick", "--rounds", "-1"]),
        ("ur5_pink_comparison.py", ["--quick", "--hold", "0"]),
        ("dask_reachability.py", ["--quick", "--chunk-size", "-5"]),
        ("dask_reachability.py", ["--quick", "--grid", "10", "0", "5"]),
    ],
)
def test_bad_argument_exits_2(script, args):
    done = run(script, *args)
    assert done.returncode == 2, f"stdout:\n{done.stdout}\nstderr:\n{done.stderr}"
    assert "error" in done.stderr

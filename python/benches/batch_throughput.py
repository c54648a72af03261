"""The Panda batch through the Python bindings: problems per second per
core with one and two threads (the Rust side is `cargo bench --bench
batch`, the same 1000 problems).

The problems: from the start configuration, reach the TCP pose of a
configuration up to 0.5 rad from the start in every joint (drawn by the
same xorshift generator as benches/batch.rs), to 1e-5 m and 1e-4 rad.
Each round times one call with one thread and one with two, interleaved;
the figures are the medians over rounds.

    python python/benches/batch_throughput.py [--rounds 7] [--json out.json]
"""

import argparse
import json
import pathlib
import statistics
import sys
import time

import numpy as np

import hqp

ROOT = pathlib.Path(__file__).resolve().parents[2]
START = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
MASK = (1 << 64) - 1


def problems(model, n):
    """benches/batch.rs's problems: the xorshift draws, clamped 0.01 inside the limits."""
    state = hqp.KinematicState(model)
    lo, hi = model.lower_limits, model.upper_limits
    x = 0x9E3779B97F4A7C15

    def rand():
        nonlocal x
        x ^= (x << 13) & MASK
        x ^= x >> 7
        x ^= (x << 17) & MASK
        return (x >> 11) / float(1 << 53) * 2.0 - 1.0

    targets = np.empty((n, 4, 4))
    for k in range(n):
        q = [min(max(s + 0.5 * rand(), lo[i] + 0.01), hi[i] - 0.01) for i, s in enumerate(START)]
        state.update(q)
        targets[k] = state.frame_pose("panda_hand_tcp")
    return np.repeat(START[None], n, axis=0), targets


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--problems", type=int, default=1000)
    parser.add_argument("--json", type=pathlib.Path)
    args = parser.parse_args(argv)
    if not (1 <= args.rounds <= 1000 and 1 <= args.problems <= 10_000_000):
        parser.error("--rounds must be in [1, 1000] and --problems in [1, 1e7]")
    model = hqp.Model.from_urdf_file(ROOT / "data/panda_arm.urdf")
    starts, targets = problems(model, args.problems)
    times = {1: [], 2: []}
    converged = None
    for _ in range(args.rounds):
        for threads in (1, 2):
            t0 = time.perf_counter()
            out = hqp.reach_batch(model, "panda_hand_tcp", starts, targets, threads=threads)
            times[threads].append(time.perf_counter() - t0)
            converged = float(out["converged"].mean())
    result = {"problems": args.problems, "rounds": args.rounds, "converged": converged}
    for threads, ts in times.items():
        median = statistics.median(ts)
        result[f"threads_{threads}"] = {
            "median_s": median,
            "problems_per_s": args.problems / median,
            "problems_per_s_per_core": args.problems / median / threads,
        }
        print(
            f"{threads} thread(s): median {median * 1e3:.2f} ms for {args.problems} problems, "
            f"{args.problems / median:,.0f} problems/s, {args.problems / median / threads:,.0f} per core"
        )
    print(f"converged: {converged:.4f}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

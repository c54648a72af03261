"""A Panda workspace map: a batch of reach problems spread over Dask workers.

What it shows
-------------
A grid of target positions in front of a Franka Panda
(``data/panda_arm.urdf``), each with the tool pointing down (the
orientation ``panda_hand_tcp`` has at the start configuration
q = [0, -0.785, 0, -2.356, 0, 1.571, 0.785]); every problem starts there.
The grid is cut into chunks and each chunk is one Dask task, which calls
``hqp.reach_batch(model, "panda_hand_tcp", starts, targets, threads=1)``
on a worker. The model is loaded from the URDF path on the worker, once
per worker process: the cache is a ``WorkerPlugin`` (a dict on the worker
that outlives tasks; a module-level dict in this script would not, since
Dask pickles functions of ``__main__`` by value with a fresh copy of their
globals for every task).

The gathered results are then checked against the serial batch: the same
``reach_batch(..., threads=1)`` on the whole grid in the client process.
The check asks for identical converged flags and q equal to 1e-12 rad; the
example exits with code 1 if it fails. As a diagnostic it also compares
with a serial run over the same chunks in the client (same partition as
on Dask), which separates what Dask does from what the partition does.

Printed: problems, chunks, workers, the throughput on the cluster
(problems per second, wall time from the first submit to the gather,
scheduling and the per-worker model load included, cluster start-up not)
and serially, the fraction converged, and the differences.

By default a ``LocalCluster(n_workers=2, threads_per_worker=1,
processes=True)`` runs on this machine; ``--scheduler ADDRESS`` connects to
a running cluster instead (the workers need hqp and the URDF at the same
path). ``--quick``: a 10 x 10 x 5 grid (500 problems); ``--json PATH``
writes the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from dask.distributed import Client, LocalCluster, WorkerPlugin, get_worker

import hqp

PANDA_URDF = Path(__file__).resolve().parents[2] / "data" / "panda_arm.urdf"
FRAME = "panda_hand_tcp"
Q_START = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
# The box of target positions [m], base frame: in front of the robot.
X_RANGE, Y_RANGE, Z_RANGE = (0.2, 0.8), (-0.5, 0.5), (0.05, 0.85)
Q_TOLERANCE = 1e-12  # [rad]


class ModelCache(WorkerPlugin):
    """hqp models by URDF path, loaded on first use, one cache per worker process."""

    name = "hqp-model-cache"

    def __init__(self) -> None:
        self.models: dict[str, hqp.Model] = {}
        self.loads = 0

    def model(self, urdf: str) -> hqp.Model:
        if urdf not in self.models:
            self.models[urdf] = hqp.Model.from_urdf_file(urdf)
            self.loads += 1
        return self.models[urdf]


def solve_chunk(urdf: str, starts: np.ndarray, targets: np.ndarray) -> dict:
    """One Dask task: a chunk of problems with the worker's cached model."""
    cache = get_worker().plugins[ModelCache.name]
    result = hqp.reach_batch(cache.model(urdf), FRAME, starts, targets, threads=1)
    result["worker"] = os.getpid()
    result["model_loads"] = cache.loads
    return result


def workspace_grid(model: hqp.Model, nx: int, ny: int, nz: int) -> tuple[np.ndarray, np.ndarray]:
    """starts (N x nq) and targets (N x 4 x 4): the grid, tool pointing down."""
    state = hqp.KinematicState(model)
    state.update(Q_START)
    down = state.frame_pose(FRAME)
    xs, ys, zs = (np.linspace(*r, n) for r, n in ((X_RANGE, nx), (Y_RANGE, ny), (Z_RANGE, nz)))
    positions = np.array([(x, y, z) for x in xs for y in ys for z in zs])
    targets = np.repeat(down[None], len(positions), axis=0)
    targets[:, :3, 3] = positions
    starts = np.repeat(Q_START[None], len(positions), axis=0)
    return starts, targets


def compare(a: dict, b: dict) -> dict:
    """Converged flags and q of two results of the same problems."""
    dq = np.abs(a["q"] - b["q"]).max(axis=1)
    both = a["converged"] & b["converged"]
    return {
        "converged_flags_equal": bool(np.array_equal(a["converged"], b["converged"])),
        "max_q_difference": float(dq.max()),
        "max_q_difference_converged": float(dq[both].max()) if both.any() else 0.0,
        "problems_q_difference_above_tolerance": int((dq > Q_TOLERANCE).sum()),
        "converged_among_those": int((dq > Q_TOLERANCE)[both].sum()),
    }


def concatenate(parts: list[dict]) -> dict:
    keys = ("q", "converged", "iterations", "position_error", "orientation_error")
    return {k: np.concatenate([p[k] for p in parts]) for k in keys}


def positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, not {value}")
    return value


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="a 10 x 10 x 5 grid (CI)")
    parser.add_argument("--json", type=Path, metavar="PATH", help="write the figures here")
    parser.add_argument("--urdf", type=Path, default=PANDA_URDF, help="the Panda URDF")
    parser.add_argument(
        "--grid", type=positive_int, nargs=3, metavar=("NX", "NY", "NZ"),
        help="grid points along x, y, z (30 30 12; quick 10 10 5)",
    )
    parser.add_argument("--chunk-size", type=positive_int, help="problems per Dask task (400; quick 50)")
    parser.add_argument("--workers", type=positive_int, default=2, help="local cluster workers (2)")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="connect to this scheduler instead")
    args = parser.parse_args(argv)
    if args.grid is None:
        args.grid = [10, 10, 5] if args.quick else [30, 30, 12]
    if args.chunk_size is None:
        args.chunk_size = 50 if args.quick else 400
    if not args.urdf.is_file():
        parser.error(f"--urdf: no such file: {args.urdf}")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    urdf = str(args.urdf.resolve())
    model = hqp.Model.from_urdf_file(urdf)
    starts, targets = workspace_grid(model, *args.grid)
    n = len(starts)
    bounds = [(a, min(a + args.chunk_size, n)) for a in range(0, n, args.chunk_size)]
    print(f"problems {n} (grid {' x '.join(map(str, args.grid))}), chunks {len(bounds)} of <= {args.chunk_size}")

    t0 = time.perf_counter()
    if args.scheduler:
        cluster = None
        client = Client(args.scheduler)
        where = f"scheduler {args.scheduler}"
    else:
        cluster = LocalCluster(
            n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = Client(cluster)
        where = f"LocalCluster, {args.workers} worker processes x 1 thread"
    startup = time.perf_counter() - t0
    try:
        client.register_plugin(ModelCache(), name=ModelCache.name)
        workers = len(client.scheduler_info()["workers"])
        t0 = time.perf_counter()
        futures = [client.submit(solve_chunk, urdf, starts[a:b], targets[a:b]) for a, b in bounds]
        parts = client.gather(futures)
        dask_wall = time.perf_counter() - t0
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    gathered = concatenate(parts)
    loads: dict[int, int] = {}
    for p in parts:
        loads[p["worker"]] = max(loads.get(p["worker"], 0), p["model_loads"])

    t0 = time.perf_counter()
    serial = hqp.reach_batch(model, FRAME, starts, targets, threads=1)
    serial_wall = time.perf_counter() - t0
    same_chunks = concatenate(
        [hqp.reach_batch(model, FRAME, starts[a:b], targets[a:b], threads=1) for a, b in bounds]
    )

    check = compare(gathered, serial)
    diagnostic = compare(gathered, same_chunks)
    serial_vs_chunks = compare(serial, same_chunks)
    passed = check["converged_flags_equal"] and check["max_q_difference"] <= Q_TOLERANCE

    print(f"cluster: {where}, {workers} workers (start-up {startup:.2f} s, not counted)")
    print(f"tasks per worker: {[sum(p['worker'] == w for p in parts) for w in loads]}")
    print(f"model loads per worker: {list(loads.values())}")
    print(f"dask:   {dask_wall:.3f} s, {n / dask_wall:.0f} problems/s (submit to gather)")
    print(f"serial: {serial_wall:.3f} s, {n / serial_wall:.0f} problems/s (one reach_batch, threads=1)")
    print(f"speed-up dask / serial: {serial_wall / dask_wall:.2f}")
    print(f"converged: {gathered['converged'].mean():.4f} ({int(gathered['converged'].sum())} of {n})")
    print(f"median iterations (converged): {np.median(gathered['iterations'][gathered['converged']]):.0f}")
    print()
    print("check against the serial batch on the whole grid:")
    print(f"  converged flags equal: {check['converged_flags_equal']}")
    print(f"  max |q difference|: {check['max_q_difference']:.3e} rad (tolerance {Q_TOLERANCE:g})")
    print(f"  max |q difference|, converged problems: {check['max_q_difference_converged']:.3e} rad")
    print(
        f"  problems above tolerance: {check['problems_q_difference_above_tolerance']} "
        f"({check['converged_among_those']} of them converged)"
    )
    print("diagnostic, against a serial run over the same chunks:")
    print(f"  converged flags equal: {diagnostic['converged_flags_equal']}")
    print(f"  max |q difference|: {diagnostic['max_q_difference']:.3e} rad")
    print(
        f"  (whole grid vs same chunks, both serial: max |q difference| "
        f"{serial_vs_chunks['max_q_difference']:.3e} rad)"
    )
    print(f"check {'passed' if passed else 'FAILED'}")

    if args.json is not None:
        figures = {
            "quick": args.quick,
            "urdf": urdf,
            "problems": n,
            "grid": args.grid,
            "chunks": len(bounds),
            "chunk_size": args.chunk_size,
            "scheduler": args.scheduler,
            "workers": workers,
            "model_loads_per_worker": list(loads.values()),
            "dask_wall_s": dask_wall,
            "dask_problems_per_s": n / dask_wall,
            "serial_wall_s": serial_wall,
            "serial_problems_per_s": n / serial_wall,
            "converged_fraction": float(gathered["converged"].mean()),
            "q_tolerance": Q_TOLERANCE,
            "check": check,
            "check_passed": passed,
            "same_chunks_diagnostic": diagnostic,
            "serial_whole_grid_vs_same_chunks": serial_vs_chunks,
        }
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    if not passed:
        print(
            "error: the results gathered from Dask differ from the serial batch",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""A UR5 reaching five poses with hqp, next to the same problem in pink.

What it shows
-------------
The problem of the Rust bench ``ur5_reach``: a UR5 (example-robot-data's
``ur5_robot.urdf``) starts at q = [0, -1.2, 1.5, -1.9, -1.57, 0] and its
``tool0`` frame is sent through five poses, each the start pose moved and
turned (``target_i = T_offset_i @ T_start``), held for a fixed time. The
controller runs at 500 Hz (dt = 2 ms):

* hqp: level 0 holds the joint position and velocity limits and the tool's
  pose (``FramePoseTask``, gain 10 1/s); level 1 a posture towards the
  start. Per tick: ``state.update(q)``, ``solver.solve_into(...)``,
  ``q = model.integrate(q, qdot, dt)``.
* pink, written as its README writes it: a ``FrameTask`` (position and
  orientation cost 1) and a ``PostureTask`` (cost 1e-3), the default
  configuration and velocity limits, ``solve_ik(..., solver="daqp")`` and
  ``configuration.integrate_inplace(v, dt)``.

Gains. hqp's gain is a rate [1/s]: a task asks for ``J qdot = -gain e``.
pink's gain is per tick: ``J dq = -alpha e`` with ``dq = v dt``
(``pink/tasks/task.py``, ``Task.compute_qp_objective``: the objective is
``|J dq + alpha e|^2`` and ``solve_ik`` returns ``v = dq / dt``), so
``alpha = gain * dt``. Every hqp gain is mapped that way: the frame task
gets ``alpha = 10 * dt = 0.02`` and the posture task ``alpha = 1 * dt``
(hqp's default posture gain is 1 1/s). With pink's default posture gain
(1, dead-beat) the posture, only weighted lower, would pull the tool
~0.5 mm off its target at rest.

Figures
-------
1. Reach times: one continuous run of each controller through the five
   targets; the reach time of a target is the first time after the switch
   at which the position error is below 1 mm and the orientation error
   (the angle of ``R_target^T R``) below 1 mrad.
2. Per-tick cost, measured after the reach runs, interleaved: each round
   starts the three controllers from the same configuration (where the
   reach run was when it switched to that round's target) and runs a block
   of N ticks of the Python loop through hqp's bindings, N ticks of the same
   loop in Rust (``hqp._rust_loop``, update + solve + integrate on an
   identical hierarchy), and N ticks of pink. Reported: the medians over
   rounds of the per-tick wall times and their ratios.

Run ``python ur5_pink_comparison.py`` (about 5 s) or ``--quick`` (about
1 s); ``--json PATH`` writes the figures.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pink
from pink.tasks import FrameTask, PostureTask

import hqp

Q_START = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
FRAME = "tool0"
DT = 0.002  # [s], 500 Hz
POSE_GAIN = 10.0  # [1/s]
POSTURE_GAIN = 1.0  # [1/s], hqp's default
PINK_POSTURE_COST = 1e-3  # [cost]/[rad], as in pink's README
# (x, y, z) [m] and a rotation about x [rad], applied on the left of the start pose.
OFFSETS = [
    (0.15, 0.0, 0.1, 0.0),
    (0.0, 0.2, 0.0, 0.3),
    (-0.1, 0.1, -0.15, -0.2),
    (0.1, -0.2, 0.05, 0.4),
    (0.0, 0.0, 0.2, 0.0),
]
POSITION_THRESHOLD = 1e-3  # [m]
ORIENTATION_THRESHOLD = 1e-3  # [rad]
UR5_URDF = "ur_description/urdf/ur5_robot.urdf"


def find_ur5_urdf() -> Path:
    """example-robot-data's UR5 URDF (its Python helper if installed, else the cmeel prefix)."""
    try:
        import example_robot_data

        return Path(example_robot_data.getModelPath(UR5_URDF)) / UR5_URDF
    except (ImportError, OSError):  # example-robot-data 6 on PyPI ships no Python module
        pass
    for entry in sys.path:
        candidate = Path(entry) / "cmeel.prefix/share/example-robot-data/robots" / UR5_URDF
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"{UR5_URDF} of example-robot-data not found; pass --urdf")


def offset_pose(x: float, y: float, z: float, angle: float) -> np.ndarray:
    """4 x 4: translation (x, y, z) and a rotation by angle about x."""
    c, s = math.cos(angle), math.sin(angle)
    pose = np.eye(4)
    pose[:3, :3] = [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
    pose[:3, 3] = [x, y, z]
    return pose


def pose_errors(pose: np.ndarray, target: np.ndarray) -> tuple[float, float]:
    """Position error [m] and rotation angle of R_target^T R [rad]."""
    position = float(np.linalg.norm(pose[:3, 3] - target[:3, 3]))
    r = target[:3, :3].T @ pose[:3, :3]
    sin = 0.5 * np.linalg.norm([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    cos = 0.5 * (np.trace(r) - 1.0)
    return position, float(math.atan2(sin, cos))


def reached(pose: np.ndarray, target: np.ndarray) -> bool:
    position, orientation = pose_errors(pose, target)
    return position < POSITION_THRESHOLD and orientation < ORIENTATION_THRESHOLD


# --- hqp -------------------------------------------------------------------


def build_hqp(model: hqp.Model, target: np.ndarray):
    """The hierarchy: limits and the tool's pose at level 0, the posture at level 1."""
    builder = hqp.HqpBuilder(model)
    builder.constraint(0, hqp.JointPositionLimit(model))
    builder.constraint(0, hqp.JointVelocityLimit(model))
    pose_task = builder.task(0, hqp.FramePoseTask(model.frame_id(FRAME), target, gain=POSE_GAIN))
    builder.task(1, hqp.PostureTask(Q_START, gain=POSTURE_GAIN))
    return builder.build(), pose_task


def hqp_reach_run(model: hqp.Model, targets: list[np.ndarray], hold_ticks: int) -> dict:
    """One continuous run through the targets; reach time and switch configuration of each."""
    solver, pose_task = build_hqp(model, targets[0])
    state = hqp.KinematicState(model)
    tool = model.frame_id(FRAME)
    q = Q_START.copy()
    qdot = np.zeros(model.nv)
    reach_times, switch_q, final_errors = [], [], []
    not_optimal = 0
    for target in targets:
        pose_task.set_target(target)
        switch_q.append(q.copy())
        reach = None
        for k in range(hold_ticks):
            state.update(q)
            if reach is None and reached(state.frame_pose(tool), target):
                reach = k * DT
            solver.solve_into(state, DT, qdot)
            not_optimal += sum(s != hqp.Status.Optimal for s in solver.statuses)
            q = model.integrate(q, qdot, DT)
        state.update(q)
        reach_times.append(reach)
        final_errors.append(pose_errors(state.frame_pose(tool), target))
    return {
        "reach_times": reach_times,
        "switch_q": switch_q,
        "final_errors": final_errors,
        "not_optimal_level_solves": not_optimal,
    }


# --- pink ------------------------------------------------------------------


def build_pink(urdf: Path):
    """pink's configuration and tasks for the same problem."""
    model = pin.buildModelFromUrdf(str(urdf))
    configuration = pink.Configuration(model, model.createData(), Q_START)
    # pink's gain is per tick (J dq = -alpha e, dq = v dt): alpha = rate * dt.
    frame_task = FrameTask(FRAME, position_cost=1.0, orientation_cost=1.0, gain=POSE_GAIN * DT)
    posture_task = PostureTask(cost=PINK_POSTURE_COST, gain=POSTURE_GAIN * DT)
    posture_task.set_target(Q_START)
    return configuration, frame_task, [frame_task, posture_task]


def se3(pose: np.ndarray) -> pin.SE3:
    return pin.SE3(pose[:3, :3].copy(), pose[:3, 3].copy())


def pink_reach_run(urdf: Path, targets: list[np.ndarray], hold_ticks: int) -> dict:
    configuration, frame_task, tasks = build_pink(urdf)
    reach_times, final_errors = [], []
    for target in targets:
        frame_task.set_target(se3(target))
        reach = None
        for k in range(hold_ticks):
            pose = configuration.get_transform_frame_to_world(FRAME).homogeneous
            if reach is None and reached(pose, target):
                reach = k * DT
            velocity = pink.solve_ik(configuration, tasks, DT, solver="daqp")
            configuration.integrate_inplace(velocity, DT)
        reach_times.append(reach)
        final_errors.append(
            pose_errors(configuration.get_transform_frame_to_world(FRAME).homogeneous, target)
        )
    return {"reach_times": reach_times, "final_errors": final_errors}


# --- timing ----------------------------------------------------------------


def timing_rounds(model, urdf, targets, switch_q, rounds, ticks) -> dict:
    """Interleaved blocks of `ticks` ticks: Python loop, Rust loop, pink; per-tick times per round."""
    # Two identical hierarchies, one per loop, fed the same blocks: each has
    # the same warm-start history, so both loops must end at the same q.
    solver_py, pose_py = build_hqp(model, targets[0])
    solver_rs, pose_rs = build_hqp(model, targets[0])
    state_py, state_rs = hqp.KinematicState(model), hqp.KinematicState(model)
    configuration, frame_task, tasks = build_pink(urdf)
    qdot = np.zeros(model.nv)
    python_ticks, rust_ticks, pink_ticks = [], [], []
    python_vs_rust, python_vs_pink = 0.0, 0.0
    for r in range(rounds):
        i = r % len(targets)
        start = switch_q[i]

        pose_py.set_target(targets[i])
        q = start.copy()
        t0 = time.perf_counter()
        for _ in range(ticks):
            state_py.update(q)
            solver_py.solve_into(state_py, DT, qdot)
            q = model.integrate(q, qdot, DT)
        python_ticks.append((time.perf_counter() - t0) / ticks)

        pose_rs.set_target(targets[i])
        q_rust, seconds_per_tick = hqp._rust_loop(solver_rs, state_rs, start, DT, ticks)
        rust_ticks.append(seconds_per_tick)

        frame_task.set_target(se3(targets[i]))
        configuration.update(start.copy())
        t0 = time.perf_counter()
        for _ in range(ticks):
            velocity = pink.solve_ik(configuration, tasks, DT, solver="daqp")
            configuration.integrate_inplace(velocity, DT)
        pink_ticks.append((time.perf_counter() - t0) / ticks)

        python_vs_rust = max(python_vs_rust, float(np.abs(q - q_rust).max()))
        python_vs_pink = max(python_vs_pink, float(np.abs(q - configuration.q).max()))
    median = {
        "python_binding": statistics.median(python_ticks),
        "rust": statistics.median(rust_ticks),
        "pink": statistics.median(pink_ticks),
    }
    return {
        "rounds": rounds,
        "ticks_per_block": ticks,
        "median_tick_s": median,
        "ratio_python_binding_over_rust": median["python_binding"] / median["rust"],
        "ratio_pink_over_python_binding": median["pink"] / median["python_binding"],
        "max_q_difference_python_vs_rust": python_vs_rust,
        "max_q_difference_hqp_vs_pink": python_vs_pink,
    }


# --- main ------------------------------------------------------------------


def positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, not {value}")
    return value


def positive_float(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a positive number, not {text}")
    return value


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="short run (CI)")
    parser.add_argument("--json", type=Path, metavar="PATH", help="write the figures here")
    parser.add_argument("--urdf", type=Path, help="the UR5 URDF (default: example-robot-data's)")
    parser.add_argument("--hold", type=positive_float, help="seconds per target (1.5; quick 1.0)")
    parser.add_argument("--rounds", type=positive_int, help="timing rounds (50; quick 5)")
    parser.add_argument("--ticks", type=positive_int, help="ticks per timing block (250; quick 50)")
    args = parser.parse_args(argv)
    if args.hold is None:
        args.hold = 1.0 if args.quick else 1.5
    if args.rounds is None:
        args.rounds = 5 if args.quick else 50
    if args.ticks is None:
        args.ticks = 50 if args.quick else 250
    if args.urdf is not None and not args.urdf.is_file():
        parser.error(f"--urdf: no such file: {args.urdf}")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    urdf = args.urdf or find_ur5_urdf()
    model = hqp.Model.from_urdf_file(urdf)
    state = hqp.KinematicState(model)
    state.update(Q_START)
    start_pose = state.frame_pose(FRAME)
    targets = [offset_pose(*o) @ start_pose for o in OFFSETS]
    hold_ticks = round(args.hold / DT)

    print(f"UR5 from {urdf}")
    print(f"dt {DT} s, {len(targets)} targets held {hold_ticks * DT:.3f} s each")
    print(f"hqp frame gain {POSE_GAIN} 1/s, posture gain {POSTURE_GAIN} 1/s")
    print(
        f"pink frame gain {POSE_GAIN * DT:g}, posture gain {POSTURE_GAIN * DT:g} (per tick), "
        f"posture cost {PINK_POSTURE_COST:g}"
    )

    hqp_run = hqp_reach_run(model, targets, hold_ticks)
    pink_run = pink_reach_run(urdf, targets, hold_ticks)

    def fmt(t):
        return "not reached" if t is None else f"{t:.3f}"

    print()
    print(
        f"reach time [s]: position error < {POSITION_THRESHOLD * 1e3:g} mm and "
        f"orientation error < {ORIENTATION_THRESHOLD * 1e3:g} mrad"
    )
    print("target  hqp    pink   final error hqp [m, rad]  final error pink [m, rad]")
    for i in range(len(targets)):
        he, pe = hqp_run["final_errors"][i], pink_run["final_errors"][i]
        print(
            f"{i + 1:<7} {fmt(hqp_run['reach_times'][i]):<6} {fmt(pink_run['reach_times'][i]):<6} "
            f"{he[0]:.2e} {he[1]:.2e}         {pe[0]:.2e} {pe[1]:.2e}"
        )
    pairs = [
        (h, p) for h, p in zip(hqp_run["reach_times"], pink_run["reach_times"])
        if h is not None and p is not None
    ]
    reach_difference = max((abs(h - p) for h, p in pairs), default=None)
    if reach_difference is not None:
        print(f"max reach-time difference hqp vs pink: {reach_difference:.3f} s")
    print(f"hqp level solves not Optimal: {hqp_run['not_optimal_level_solves']}")

    timing = timing_rounds(model, urdf, targets, hqp_run["switch_q"], args.rounds, args.ticks)
    median = timing["median_tick_s"]
    print()
    print(f"per-tick wall time, median over {args.rounds} rounds of {args.ticks} ticks [us]")
    print(f"python loop through hqp bindings: {median['python_binding'] * 1e6:.2f}")
    print(f"rust loop (hqp._rust_loop):       {median['rust'] * 1e6:.2f}")
    print(f"pink (daqp):                      {median['pink'] * 1e6:.2f}")
    print(f"ratio python binding / rust: {timing['ratio_python_binding_over_rust']:.2f} (target <= 2)")
    print(f"ratio pink / python binding: {timing['ratio_pink_over_python_binding']:.2f}")
    print(f"max |q| difference python loop vs rust loop: {timing['max_q_difference_python_vs_rust']:.3e}")
    print(f"max |q| difference hqp vs pink after a block: {timing['max_q_difference_hqp_vs_pink']:.3e}")

    if args.json is not None:
        figures = {
            "quick": args.quick,
            "urdf": str(urdf),
            "dt": DT,
            "hold_s": hold_ticks * DT,
            "thresholds": {"position_m": POSITION_THRESHOLD, "orientation_rad": ORIENTATION_THRESHOLD},
            "gains": {
                "hqp_pose_per_s": POSE_GAIN,
                "hqp_posture_per_s": POSTURE_GAIN,
                "pink_frame_per_tick": POSE_GAIN * DT,
                "pink_posture_per_tick": POSTURE_GAIN * DT,
                "pink_posture_cost": PINK_POSTURE_COST,
            },
            "reach_time_s": {"hqp": hqp_run["reach_times"], "pink": pink_run["reach_times"]},
            "max_reach_time_difference_s": reach_difference,
            "final_errors": {"hqp": hqp_run["final_errors"], "pink": pink_run["final_errors"]},
            "hqp_not_optimal_level_solves": hqp_run["not_optimal_level_solves"],
            "timing": timing,
        }
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

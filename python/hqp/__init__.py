"""Hierarchical quadratic programming (HQP) inverse kinematics.

The Python face of the Rust crate ``hqp``: strict priorities between
levels, hard limits that hold whatever the targets, and a failure that
costs only its own level (a status, never an exception).

Conventions: SI units (m, rad, s); poses are 4 x 4 homogeneous transforms
``base_from_frame``; Jacobians are ``6 x nv`` with the linear rows first;
a task asks for ``J qdot = -gain * e``; levels are 0-based (level 0 has the
highest priority).

Quick start (a 7-DOF Panda reaches a pose; posture below it)::

    import numpy as np, hqp
    model = hqp.Model.from_urdf_file("data/panda_arm.urdf")
    state = hqp.KinematicState(model)
    q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    state.update(q)
    target = state.frame_pose("panda_hand_tcp")
    target[:3, 3] += [0.1, 0.0, -0.1]
    builder = hqp.HqpBuilder(model)
    builder.constraint(0, hqp.JointPositionLimit(model))
    builder.constraint(0, hqp.JointVelocityLimit(model))
    reach = builder.task(0, hqp.FramePoseTask(model.frame_id("panda_hand_tcp"), target, gain=10.0))
    builder.task(1, hqp.PostureTask(q))
    solver = builder.build()
    qdot = np.zeros(model.nv)
    for _ in range(1000):               # 2 s at 500 Hz
        state.update(q)
        solver.solve_into(state, 0.002, qdot)
        q = model.integrate(q, qdot, 0.002)
    assert reach.error_norm() < 1e-3

The README's Python section has the full quick start; hqp/__init__.pyi
types every class.
"""

from ._hqp import *  # noqa: F401,F403
from ._hqp import __version__  # noqa: F401

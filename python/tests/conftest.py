"""Shared paths and helpers of the hqp Python tests."""

import json
import pathlib

import numpy as np
import pytest

import hqp

ROOT = pathlib.Path(__file__).resolve().parents[2]
ERD = ROOT / "tests/fixtures/collision/example-robot-data"
PANDA_ARM = ROOT / "data/panda_arm.urdf"
PANDA_Q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


@pytest.fixture(scope="session")
def reference():
    """The Rust side's cases (tests/python_reference.rs)."""
    return json.loads((ROOT / "python/tests/reference/rust_ticks.json").read_text())


@pytest.fixture
def panda():
    return hqp.Model.from_urdf_file(PANDA_ARM)


def run(model, solver, q0, dt, ticks):
    """The Rust side's loop: update, solve, integrate; qdot per tick, final q, statuses."""
    state = hqp.KinematicState(model)
    q = np.array(q0, dtype=float)
    qdots, statuses = [], []
    for _ in range(ticks):
        state.update(q)
        qdot = solver.solve(state, dt)
        qdots.append(qdot.copy())
        statuses.append([s.status.name for s in solver.statuses])
        q = model.integrate(q, qdot, dt)
    return np.array(qdots), q, statuses

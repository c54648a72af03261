"""The bindings' behaviour: exceptions for misuse (each of the documented
kind, with the Rust error's message), statuses as objects for honest
failures, tasks and constraints that keep working after build, switching
on and off, and the GIL released by the batch."""

import threading

import numpy as np
import pytest

import hqp
from conftest import PANDA_ARM, PANDA_Q0


def reach(model, q=PANDA_Q0, gain=10.0):
    state = hqp.KinematicState(model)
    state.update(q)
    target = state.frame_pose("panda_hand_tcp")
    target[:3, 3] += [0.05, 0.0, -0.05]
    b = hqp.HqpBuilder(model)
    b.constraint(0, hqp.JointPositionLimit(model))
    vel = b.constraint(0, hqp.JointVelocityLimit(model))
    task = b.task(0, hqp.FramePoseTask(model.frame_id("panda_hand_tcp"), target, gain=gain))
    posture = b.task(1, hqp.PostureTask(q))
    return state, b.build(), task, posture, vel


def test_every_exception_is_an_hqp_error():
    for e in (hqp.ModelError, hqp.TaskError, hqp.GeometryError, hqp.SolveError, hqp.BatchError):
        assert issubclass(e, hqp.HqpError) and issubclass(e, Exception)


def test_bad_models_raise_model_error(tmp_path):
    with pytest.raises(hqp.ModelError, match="cannot read URDF"):
        hqp.Model.from_urdf_file(tmp_path / "missing.urdf")
    with pytest.raises(hqp.ModelError):
        hqp.Model.from_urdf_string("<robot name='r'><link name='a'/><joint name='j' type='revolute'>")
    with pytest.raises(hqp.ModelError):
        hqp.Model.from_urdf_string("not xml at all")
    with pytest.raises(ValueError, match="root_joint"):
        hqp.Model.from_urdf_file(PANDA_ARM, root_joint="wheels")


def test_bad_configurations_and_frames_raise_model_error(panda):
    state = hqp.KinematicState(panda)
    with pytest.raises(hqp.ModelError, match="length"):
        state.update(np.zeros(6))
    with pytest.raises(hqp.ModelError):
        state.update(np.full(7, np.nan))
    with pytest.raises(hqp.ModelError, match="panda_link1"):  # the message lists the frames
        panda.frame_id("no_such_frame")
    with pytest.raises(hqp.ModelError):
        state.frame_pose("no_such_frame")
    with pytest.raises(TypeError):
        state.frame_pose(3.5)
    with pytest.raises(hqp.ModelError):
        panda.integrate(PANDA_Q0, np.zeros(3), 0.002)


def test_a_frame_of_another_model_is_refused(panda):
    other = hqp.Model.from_urdf_file(PANDA_ARM)
    other, tip = other.with_frame("tip", "panda_hand", np.eye(4))
    state = hqp.KinematicState(panda)
    with pytest.raises(hqp.ModelError):
        state.frame_pose(tip)


def test_bad_task_parameters_raise_task_error(panda):
    tcp = panda.frame_id("panda_hand_tcp")
    nan = np.eye(4)
    nan[0, 3] = np.nan
    with pytest.raises(hqp.TaskError, match="finite"):
        hqp.FramePoseTask(tcp, nan)
    scaled = 2.0 * np.eye(4)
    scaled[3, 3] = 1.0
    with pytest.raises(hqp.TaskError, match="orthonormal"):
        hqp.FramePoseTask(tcp, scaled)
    with pytest.raises(hqp.TaskError, match="gain"):
        hqp.FramePoseTask(tcp, np.eye(4), gain=-1.0)
    with pytest.raises(hqp.TaskError, match="weight"):
        hqp.PostureTask(PANDA_Q0, weight=np.inf)
    with pytest.raises(ValueError, match="4 x 4"):
        hqp.FramePoseTask(tcp, np.eye(3))
    with pytest.raises(ValueError, match="3 entries"):
        hqp.FramePositionTask(tcp, [1.0, 2.0])
    task = hqp.PostureTask(PANDA_Q0)
    with pytest.raises(hqp.TaskError):
        task.gain = np.nan
    assert task.gain == 1.0


def test_bad_shapes_raise_geometry_error(panda):
    p = hqp.FramePoint(panda.base)
    with pytest.raises(hqp.GeometryError):
        hqp.Shape.sphere(p, -0.1)
    with pytest.raises(hqp.GeometryError):
        hqp.Shape.capsule(p, hqp.FramePoint(panda.base, [0.0, 0.0, 0.1]), float("nan"))
    with pytest.raises(hqp.GeometryError):
        hqp.AllowedCollisions.from_srdf_string("<robot><disable_collisions link1='a'/></robot>")


def test_misuse_of_the_solver_raises_solve_error(panda):
    # An empty level (levels are 0-based; level 0 is empty here).
    b = hqp.HqpBuilder(panda)
    b.task(1, hqp.PostureTask(PANDA_Q0))
    with pytest.raises(hqp.SolveError, match="level 0"):
        b.build()
    # A failed build leaves the builder usable: fill the level, build again.
    b.task(0, hqp.PostureTask(PANDA_Q0))
    assert b.build().level_count == 2
    # A state of another model.
    state, solver, task, _, _ = reach(panda)
    other = hqp.KinematicState(hqp.Model.from_urdf_file(PANDA_ARM))
    with pytest.raises(hqp.SolveError):
        solver.solve(other, 0.002)
    with pytest.raises(hqp.SolveError):
        solver.solve(state, -1.0)
    with pytest.raises(ValueError):
        solver.solve_into(state, 0.002, np.zeros(7)[::2])
    with pytest.raises(hqp.SolveError):
        solver.solve_into(state, 0.002, np.zeros(5))
    # A task already in a hierarchy, a builder built twice, a task twice.
    b = hqp.HqpBuilder(panda)
    with pytest.raises(hqp.SolveError, match="already part"):
        b.task(0, task)
        b.build()
    b = hqp.HqpBuilder(panda)
    t = hqp.PostureTask(PANDA_Q0)
    b.task(0, t)
    with pytest.raises(hqp.SolveError, match="already in the builder"):
        b.task(0, t)
    b.build()
    with pytest.raises(hqp.SolveError, match="already built"):
        b.build()
    with pytest.raises(TypeError, match="not an hqp task"):
        hqp.HqpBuilder(panda).task(0, "posture")
    with pytest.raises(TypeError, match="not an hqp constraint"):
        hqp.HqpBuilder(panda).constraint(0, hqp.PostureTask(PANDA_Q0))
    with pytest.raises(hqp.SolveError, match="not in a built hierarchy"):
        hqp.PostureTask(PANDA_Q0).error_norm()
    with pytest.raises(hqp.SolveError):
        hqp.HqpSettings(damping=-1.0)


def test_an_honest_failure_is_a_status_naming_its_culprit_not_an_exception():
    model = hqp.Model.from_urdf_file(PANDA_ARM)
    tcp = model.frame_id("panda_hand_tcp")
    camera = hqp.PinholeCamera(tcp, 500.0, 500.0, 320.0, 240.0, 640.0, 480.0)
    state = hqp.KinematicState(model)
    state.update(PANDA_Q0)
    # A point behind the camera: the image task cannot be evaluated.
    behind = state.point_position(tcp, [0.0, 0.0, -0.5])
    b = hqp.HqpBuilder(model)
    b.constraint(0, hqp.JointVelocityLimit(model))
    b.task(0, hqp.PostureTask(PANDA_Q0))
    b.task(1, hqp.ImagePointTask(camera, world=behind))
    b.task(2, hqp.PostureTask(PANDA_Q0))
    solver = b.build()
    qdot = solver.solve(state, 0.002)
    assert np.all(np.isfinite(qdot))
    s = solver.statuses
    assert s[0] == hqp.Status.Optimal and s[0].is_solved
    assert s[1].status == hqp.Status.Failed and not s[1].is_solved
    assert "behind the camera" in s[1].reason
    assert s[1].culprit == "image point"
    assert s[2] == hqp.Status.Skipped
    assert "Failed" in repr(s[1])
    info = solver.info
    assert len(info) == 3 and info[1].status.status == hqp.Status.Failed


def test_setters_after_build_reach_the_hierarchy(panda):
    state, solver, task, posture, _ = reach(panda)
    q = PANDA_Q0.copy()
    for _ in range(600):
        state.update(q)
        q = panda.integrate(q, solver.solve(state, 0.002), 0.002)
    assert task.error_norm() < 1e-4
    assert task.level == 0 and posture.level == 1
    # A new target through the task object moves the robot again.
    target = task.target
    target[:3, 3] += [0.0, 0.05, 0.0]
    task.set_target(target)
    state.update(q)
    solver.solve(state, 0.002)
    assert abs(task.error_norm() - 0.05) < 1e-3
    task.gain = 5.0
    assert task.gain == 5.0 and task.orientation_gain == 5.0
    # Target from the current configuration: zero error.
    task.set_target_from(state)
    solver.solve(state, 0.002)
    assert task.error_norm() < 1e-12


def test_switching_a_task_off_and_on(panda):
    state, solver, task, posture, vel = reach(panda)
    on = solver.solve(state, 0.002)
    task.enabled = False
    assert not task.enabled
    off = solver.solve(state, 0.002)
    assert np.abs(off).max() < 1e-12  # only the posture, at its target
    task.enabled = True
    assert np.abs(solver.solve(state, 0.002) - on).max() < 1e-12
    vel.enabled = False
    assert not vel.enabled
    # Disabled before build: starts off.
    b = hqp.HqpBuilder(panda)
    t = hqp.PostureTask(PANDA_Q0 + 0.1)
    t.enabled = False
    b.task(0, t)
    s = b.build()
    assert not t.enabled
    assert np.abs(s.solve(state, 0.002)).max() == 0.0


def test_the_tick_path_allocates_nothing_in_rust():
    for urdf, root in ((PANDA_ARM, "fixed"), (None, "free_flyer")):
        if urdf is None:
            from conftest import ERD

            urdf = ERD / "robots/talos_data/robots/talos_reduced.urdf"
        model = hqp.Model.from_urdf_file(urdf, root_joint=root)
        state = hqp.KinematicState(model)
        q = model.neutral() if root == "free_flyer" else PANDA_Q0.copy()
        state.update(q)
        b = hqp.HqpBuilder(model)
        b.constraint(0, hqp.JointPositionLimit(model))
        b.constraint(0, hqp.JointVelocityLimit(model))
        frame = model.frame_names[-1]
        task = b.task(0, hqp.FramePositionTask(model.frame_id(frame), state.frame_pose(frame)[:3, 3] + 0.05))
        b.task(1, hqp.PostureTask(q))
        solver = b.build()
        qdot = np.zeros(model.nv)
        target = np.array(state.frame_pose(frame)[:3, 3] + 0.05)

        def tick(q):
            state.update(q)
            task.set_target(target)
            solver.solve_into(state, 0.002, qdot)
            solver.solve(state, 0.002)
            return model.integrate(q, qdot, 0.002)

        q = tick(q)
        before = hqp._rust_allocations()
        for _ in range(200):
            q = tick(q)
        assert hqp._rust_allocations() == before, (urdf, hqp._rust_allocations() - before)
        # The counter counts: a call that allocates moves it.
        state.frame_jacobian(frame)
        assert hqp._rust_allocations() > before


def test_the_batch_releases_the_gil_and_converges(panda):
    state = hqp.KinematicState(panda)
    state.update(PANDA_Q0)
    start = state.frame_pose("panda_hand_tcp")
    n = 400
    rng = np.random.default_rng(5)
    targets = np.repeat(start[None], n, axis=0)
    targets[:, :3, 3] += rng.uniform(-0.1, 0.1, (n, 3))
    starts = np.repeat(PANDA_Q0[None], n, axis=0)
    ticks = [0]
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks[0] += 1

    t = threading.Thread(target=count)
    t.start()
    try:
        before = ticks[0]
        out = hqp.reach_batch(panda, "panda_hand_tcp", starts, targets, threads=1)
        during = ticks[0] - before
    finally:
        stop.set()
        t.join()
    # Another Python thread ran while the batch ran: the GIL was released.
    assert during > 0
    assert out["q"].shape == (n, 7) and out["converged"].dtype == bool
    assert out["converged"].mean() > 0.95
    ok = out["converged"]
    assert np.all(out["position_error"][ok] <= 1e-5) and np.all(out["orientation_error"][ok] <= 1e-4)
    # Each result reaches its target: checked by forward kinematics here.
    for i in np.flatnonzero(ok)[:20]:
        state.update(out["q"][i])
        assert np.abs(state.frame_pose("panda_hand_tcp")[:3, 3] - targets[i, :3, 3]).max() < 2e-5
    # One thread or two: the same answers.
    two = hqp.reach_batch(panda, "panda_hand_tcp", starts, targets, threads=2)
    assert np.array_equal(two["q"], out["q"])
    with pytest.raises(hqp.BatchError):
        hqp.reach_batch(panda, "panda_hand_tcp", starts[:, :3], targets)
    with pytest.raises(ValueError):
        hqp.reach_batch(panda, "panda_hand_tcp", starts, targets[:10])
    with pytest.raises(hqp.BatchError):
        hqp.reach_batch(panda, "panda_hand_tcp", starts, targets, max_iterations=0)


def test_the_type_stubs_name_what_the_module_has():
    """Every class and function of the module is in hqp/__init__.pyi (so
    editors complete it), every member of a stub class exists, and the
    stubs promise nothing the module lacks."""
    import ast
    import pathlib

    stub = ast.parse((pathlib.Path(hqp.__file__).parent / "__init__.pyi").read_text())
    declared = {}
    for node in stub.body:
        if isinstance(node, ast.ClassDef):
            members = {
                n.name if isinstance(n, ast.FunctionDef) else n.target.id
                for n in node.body
                if isinstance(n, ast.FunctionDef) or (isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name))
            }
            declared[node.name] = members
        elif isinstance(node, ast.FunctionDef):
            declared[node.name] = set()
    private = {"_Task", "_Constraint"}
    module = {n for n in dir(hqp) if not n.startswith("__") and callable(getattr(hqp, n))}
    assert module - set(declared) == set(), "in the module, not in the stubs"
    assert set(declared) - private - module == set(), "in the stubs, not in the module"
    bases = {"_Task": declared["_Task"], "_Constraint": declared["_Constraint"]}
    for node in stub.body:
        if isinstance(node, ast.ClassDef) and node.name not in private:
            inherited = set().union(*(bases.get(b.id, set()) for b in node.bases if isinstance(b, ast.Name)))
            for member in (declared[node.name] | inherited) - {"__init__"}:
                assert hasattr(getattr(hqp, node.name), member), f"{node.name}.{member}"


def test_outputs_and_inputs_say_what_they_must_be(panda):
    state, solver, task, _, _ = reach(panda)
    with pytest.raises(ValueError, match="float64"):
        solver.solve_into(state, 0.002, np.zeros(7, dtype=np.float32))
    q = PANDA_Q0.copy()
    with pytest.raises(ValueError, match="another array"):
        panda.integrate_into(q, np.zeros(7), 0.002, q)
    out = np.zeros(7)
    panda.integrate_into(q, np.ones(7), 0.002, out)
    assert np.array_equal(out, panda.integrate(q, np.ones(7), 0.002))
    readonly = np.zeros(7)
    readonly.flags.writeable = False
    with pytest.raises(ValueError, match="writeable"):
        solver.solve_into(state, 0.002, readonly)
    # Lists are converted (copied): the same answers as arrays.
    state.update(list(PANDA_Q0))
    assert np.array_equal(solver.solve(state, 0.002), solver.solve(state, 0.002))
    start = state.frame_pose("panda_hand_tcp")
    a = hqp.reach_batch(panda, "panda_hand_tcp", [list(PANDA_Q0)], [start.tolist()], threads=1)
    b = hqp.reach_batch(panda, "panda_hand_tcp", PANDA_Q0[None], start[None], threads=1)
    assert np.array_equal(a["q"], b["q"])


def test_reset_warm_start_answers_as_a_new_hierarchy(panda):
    state, solver, _, _, _ = reach(panda)
    first = solver.solve(state, 0.002)
    q = PANDA_Q0.copy()
    for _ in range(50):
        state.update(q)
        q = panda.integrate(q, solver.solve(state, 0.002), 0.002)
    state.update(PANDA_Q0)
    solver.reset_warm_start()
    assert np.array_equal(solver.solve(state, 0.002), first)


def test_reprs_are_short(panda):
    t = hqp.PostureTask(PANDA_Q0, gain=2.0)
    assert repr(t) == "PostureTask(gain=2.0, weight=1.0, level=None)"
    assert repr(hqp.JointPositionLimit(panda)) == "JointPositionLimit(rows=7, level=None)"


def _chain_urdf(n):
    """The Rust benches' chain: n revolute joints (axes z, y, x), 1.2 m, limits +-2 rad and 2 rad/s."""
    step = 1.2 / n
    xml = '<robot name="chain"><link name="l0"/>'
    for i in range(n):
        axis = ["0 0 1", "0 1 0", "1 0 0"][i % 3]
        z = 0.0 if i == 0 else step
        xml += (
            f'<link name="l{i + 1}"/><joint name="j{i:03}" type="revolute"><parent link="l{i}"/>'
            f'<child link="l{i + 1}"/><origin xyz="0 0 {z}"/><axis xyz="{axis}"/>'
            '<limit lower="-2" upper="2" velocity="2" effort="1"/></joint>'
        )
    xml += (
        f'<link name="tip"/><joint name="tip_joint" type="fixed"><parent link="l{n}"/>'
        f'<child link="tip"/><origin xyz="0 0 {step}"/></joint></robot>'
    )
    return xml


def _conflicting_chain(model, state, middle_name, settings):
    """The chain's tip held, a middle frame pulled 0.3 m sideways and a
    posture far away, with hard limits: the joints end at their velocity
    bounds."""
    n = model.nv
    tip, middle = model.frame_id("tip"), model.frame_id(middle_name)
    b = hqp.HqpBuilder(model)
    b.constraint(0, hqp.JointPositionLimit(model))
    b.constraint(0, hqp.JointVelocityLimit(model))
    b.task(0, hqp.FramePositionTask(tip, state.point_position(tip, [0.0, 0.0, 0.0]), gain=5.0))
    pulled = state.point_position(middle, [0.0, 0.0, 0.0]) + np.array([0.0, 0.3, 0.0])
    b.task(1, hqp.FramePositionTask(middle, pulled, gain=5.0))
    b.task(2, hqp.PostureTask(np.full(n, 1.5), gain=5.0))
    return b.build(settings)


def test_a_conflicting_level_freezes_its_blocking_rows_and_can_be_told_not_to():
    n = 24
    model = hqp.Model.from_urdf_string(_chain_urdf(n))
    q0 = 0.3 * np.sin(0.9 * np.arange(n))
    state = hqp.KinematicState(model)
    state.update(q0)

    def run(settings):
        solver = _conflicting_chain(model, state, "l12", settings)
        s = hqp.KinematicState(model)
        q, frozen = q0.copy(), 0
        for _ in range(40):
            s.update(q)
            qdot = solver.solve(s, 0.002)
            assert all(level.status.is_solved for level in solver.info)
            assert np.all(np.abs(qdot) <= 2.0 + 1e-8)
            frozen += sum(level.frozen_rows for level in solver.info)
            q = model.integrate(q, qdot, 0.002)
        return frozen

    assert run(hqp.HqpSettings()) > 0
    assert run(hqp.HqpSettings(freeze_blocking_rows=False)) == 0


def test_a_long_conflicting_chain_is_solved_in_joint_space_with_the_same_answer():
    n = 48
    model = hqp.Model.from_urdf_string(_chain_urdf(n))
    q0 = 0.3 * np.sin(0.9 * np.arange(n))
    state = hqp.KinematicState(model)
    state.update(q0)
    on = _conflicting_chain(model, state, "l24", hqp.HqpSettings())
    off = _conflicting_chain(model, state, "l24", hqp.HqpSettings(joint_space_vertex=False))
    s = hqp.KinematicState(model)
    q, used, descended, worst = q0.copy(), 0, 0, 0.0
    for _ in range(40):
        s.update(q)
        a = on.solve(s, 0.002).copy()
        used += sum(level.joint_space for level in on.info)
        descended += sum(level.joint_space_descent for level in on.info)
        assert all(level.joint_space or not level.joint_space_descent for level in on.info)
        b = off.solve(s, 0.002)
        assert not any(level.joint_space for level in off.info)
        assert all(level.status.is_solved for level in on.info)
        worst = max(worst, float(np.max(np.abs(a - b))))
        q = model.integrate(q, a, 0.002)
    assert used > 0
    # Some level started from the vertex the level above ended at.
    assert descended > 0
    assert worst <= 1e-5, worst

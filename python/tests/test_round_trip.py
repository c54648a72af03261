"""Every binding round-trips: the hierarchies of tests/python_reference.rs,
built here through the bindings from the same inputs, give the same qdot
every tick, the same final q and the same statuses, to 1e-15."""

import numpy as np
import pytest

import hqp
from conftest import ERD, PANDA_ARM, PANDA_Q0, ROOT, run

TOL = 1e-15


def offset_pose(state, frame, m):
    return np.array(m, dtype=float)


def limits(b, model):
    b.constraint(0, hqp.JointPositionLimit(model))
    b.constraint(0, hqp.JointVelocityLimit(model))


def panda_pose(inputs):
    model = hqp.Model.from_urdf_file(PANDA_ARM)
    tcp = model.frame_id("panda_hand_tcp")
    b = hqp.HqpBuilder(model)
    limits(b, model)
    b.task(
        0,
        hqp.FramePoseTask(
            tcp,
            inputs["target"],
            gain=8.0,
            orientation_gain=12.0,
            axis_weights=[1.0, 1.0, 1.0, 0.5, 0.5, 0.5],
            weight=2.0,
        ),
    )
    b.task(1, hqp.PostureTask(inputs["posture"], gain=2.0))
    return model, b.build(hqp.HqpSettings()), PANDA_Q0


def panda_frames(inputs):
    model = hqp.Model.from_urdf_file(PANDA_ARM)
    f = model.frame_id
    hand, tcp, link2, link4 = f("panda_hand"), f("panda_hand_tcp"), f("panda_link2"), f("panda_link4")
    b = hqp.HqpBuilder(model)
    b.constraint(0, hqp.JointVelocityLimit(model, scale=0.5))
    b.constraint(0, hqp.JointAccelerationLimit([20.0] * 7))
    b.task(0, hqp.FramePositionTask(hand, inputs["position"], point=inputs["point"], gain=5.0))
    rotation = np.array(inputs["rotation"])[:3, :3]
    b.task(1, hqp.FrameOrientationTask(tcp, rotation, gain=3.0))
    b.task(2, hqp.RelativePositionTask(tcp, link2, inputs["relative"], weight=0.5))
    b.task(3, hqp.RelativeFramePoseTask(hand, link4, inputs["relative_pose"], gain=4.0))
    return model, b.build(), PANDA_Q0


def panda_collision_com(inputs):
    model = hqp.Model.from_urdf_file(ERD / "robots/panda_description/urdf/panda.urdf")
    shapes, warnings = hqp.collision_shapes(model, packages={"example-robot-data": str(ERD)})
    assert warnings == []
    allowed = hqp.AllowedCollisions.from_srdf_file(ERD / "robots/panda_description/srdf/panda.srdf")
    base = model.base
    hand, link4 = model.frame_id("panda_hand"), model.frame_id("panda_link4")
    table_origin = np.eye(4)
    table_origin[:3, 3] = [0.5, 0.0, 0.1]
    table = hqp.NamedShape("table", hqp.Shape.box(base, [0.4, 0.6, 0.04], table_origin))
    b = hqp.HqpBuilder(model)
    limits(b, model)
    b.constraint(
        0,
        hqp.CollisionConstraint(
            model, shapes, obstacles=[table], allowed=allowed, rows=8, d_safe=0.01, detection_distance=0.1
        ),
    )
    b.constraint(
        0,
        hqp.DistanceConstraint(
            hqp.Shape.sphere(hqp.FramePoint(hand, [0.0, 0.0, 0.05]), 0.06),
            hqp.Shape.plane(base, [0.0, 0.0, 0.05], [0.0, 0.0, 1.0]),
            0.02,
            influence=0.2,
        ),
    )
    b.task(0, hqp.FramePoseTask(hand, inputs["target"], gain=10.0))
    b.task(1, hqp.CenterOfMassTask(inputs["com"], horizontal=True, gain=2.0))
    b.task(
        2,
        hqp.DistanceTask(
            hqp.Shape.capsule(hqp.FramePoint(link4), hqp.FramePoint(link4, [0.0, 0.0, 0.1]), 0.05),
            hqp.Shape.sphere(hqp.FramePoint(base, [0.3, 0.4, 0.5]), 0.1),
            0.3,
        ),
    )
    b.task(3, hqp.PostureTask(inputs["q0"]))
    return model, b.build(), inputs["q0"]


def talos_free_flyer(inputs):
    model = hqp.Model.from_urdf_file(
        ERD / "robots/talos_data/robots/talos_reduced.urdf", root_joint="free_flyer"
    )
    q0 = model.neutral()
    state = hqp.KinematicState(model)
    state.update(q0)
    b = hqp.HqpBuilder(model)
    limits(b, model)
    for sole in ["left_sole_link", "right_sole_link"]:
        t = hqp.FramePoseTask(model.frame_id(sole), np.eye(4), gain=10.0)
        t.set_target_from(state)
        b.task(0, t)
    com = hqp.CenterOfMassTask(state.center_of_mass(), axes=[True, True, False])
    b.task(1, com)
    b.task(2, hqp.FramePositionTask(model.frame_id("gripper_left_base_link"), inputs["reach"], gain=5.0))
    b.task(3, hqp.PostureTask(q0, weight=0.1))
    return model, b.build(), q0


def vs050_surgical(inputs):
    model = hqp.Model.from_urdf_file(ROOT / "data/vs050.urdf")
    flange = model.frame_id("flange")
    model, tip = model.with_frame("endoscope_tip", flange, inputs["flange_from_tip"])
    base = model.base
    trocar = [0.565, 0.0, 0.268]
    camera = hqp.PinholeCamera(tip, 1100.0, 1100.0, 1024.0, 544.0, 2048.0, 1088.0)
    shaft = hqp.Shaft(hqp.FramePoint(flange), hqp.FramePoint(tip))
    markers = [
        [0.6421971660683096, 0.0, 0.176],
        [0.6280550304445787, -0.014142135623730949, 0.176],
        [0.6139128948208478, 0.0, 0.176],
    ]
    points = [hqp.FramePoint(base, m) for m in markers]
    b = hqp.HqpBuilder(model)
    limits(b, model)
    b.constraint(0, hqp.InsertionDepthConstraint(shaft, trocar, 0.01, 0.12))
    b.constraint(0, hqp.KeepInViewConstraint(camera, points[0], 50.0))
    b.task(0, hqp.RcmTask(shaft, trocar, form="orthogonal", gain=50.0))
    b.task(1, hqp.ImagePointTask(camera, world=markers[0], desired=[1000.0, 550.0], gain=2.0))
    b.constraint(1, hqp.ImageDeadBandConstraint(camera, points[1], half_width=900.0, half_height=500.0, soft=1.0))
    b.task(2, hqp.InsertionDepthTask(shaft, trocar, 0.05))
    b.task(2, hqp.HorizonTask(camera, [0.0, 0.0, 1.0], weight=0.1))
    b.task(3, hqp.ImageCentroidTask(camera, points))
    b.task(3, hqp.ImageSpreadTask(camera, points, 0.2, weight=0.5))
    return model, b.build(), inputs["q0"]


CASES = {
    "panda_pose": panda_pose,
    "panda_frames": panda_frames,
    "panda_collision_com": panda_collision_com,
    "talos_free_flyer": talos_free_flyer,
    "vs050_surgical": vs050_surgical,
}


def test_every_case_of_the_rust_side_is_here(reference):
    assert sorted(reference["cases"]) == sorted(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_hierarchy_built_in_python_ticks_as_in_rust(reference, name):
    case = reference["cases"][name]
    model, solver, q0 = CASES[name](case["inputs"])
    qdots, q, statuses = run(model, solver, q0, reference["dt"], reference["ticks"])
    want = np.array(case["qdot"])
    scale = np.maximum(np.abs(want), 1.0)
    assert np.all(np.abs(qdots - want) <= TOL * scale), np.max(np.abs(qdots - want))
    q_want = np.array(case["q_final"])
    assert np.all(np.abs(q - q_want) <= TOL * np.maximum(np.abs(q_want), 1.0))
    assert statuses == case["statuses"]
    # Not a trivial case: the robot moves.
    assert np.max(np.abs(want)) > 0.1

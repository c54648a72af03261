"""Frame poses, frame Jacobians (world-aligned and local), the centre of
mass and its Jacobian, and integrate/difference through the bindings,
against Pinocchio's Python API on robots of example-robot-data (the PyPI
package, read where it is installed; nothing is copied)."""

import pathlib
import sysconfig

import numpy as np
import pinocchio as pin
import pytest

import hqp

# example-robot-data installs its robots under site-packages/cmeel.prefix.
SHARE = pathlib.Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data/robots"

CASES = [
    # (file under robots/, root joint)
    ("ur_description/urdf/ur5_robot.urdf", "fixed"),
    ("panda_description/urdf/panda.urdf", "fixed"),
    ("solo_description/robots/solo12.urdf", "free_flyer"),
    ("talos_data/robots/talos_reduced.urdf", "free_flyer"),
    ("g1_description/urdf/g1_29dof_rev_1_0.urdf", "free_flyer"),
]
SAMPLES = 5
# Not here: robots with continuous joints, which hqp keeps as one angle
# and Pinocchio as (cos, sin) (the Rust tests compare them with the
# conversion).


def load(rel, root):
    path = SHARE / rel
    # Mimic joints as independent joints: Pinocchio's default.
    ours = hqp.Model.from_urdf_file(path, root_joint=root, mimic="independent")
    theirs = (
        pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
        if root == "free_flyer"
        else pin.buildModelFromUrdf(str(path))
    )
    return ours, theirs


def random_q(model, rng):
    """A configuration within the limits (and [-3, 3]), the free flyer
    anywhere in [-1, 1]^3 with a random orientation."""
    q = model.neutral()
    lo, hi = model.lower_limits, model.upper_limits
    for v, i in enumerate(model.q_index_of_v):
        if i is not None:
            q[i] = rng.uniform(max(lo[v], -3.0), min(hi[v], 3.0))
    if model.joint_names[0] == "root_joint":  # a free flyer: [x y z qx qy qz qw]
        q[:3] = rng.uniform(-1, 1, 3)
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)
    return q


@pytest.mark.parametrize("rel,root", CASES)
def test_poses_and_jacobians_equal_pinocchio(rel, root):
    ours, theirs = load(rel, root)
    assert (ours.nq, ours.nv) == (theirs.nq, theirs.nv)
    assert ours.joint_names == list(theirs.names[1:])
    data = theirs.createData()
    state = hqp.KinematicState(ours)
    rng = np.random.default_rng(7)
    names = [f.name for f in theirs.frames if f.type == pin.BODY and f.name in ours.frame_names]
    assert len(names) >= 5
    worst = 0.0
    for _ in range(SAMPLES):
        q = pin.normalize(theirs, random_q(ours, rng))
        state.update(q)
        pin.forwardKinematics(theirs, data, q)
        pin.updateFramePlacements(theirs, data)
        pin.computeJointJacobians(theirs, data, q)
        for name in names:
            fid = theirs.getFrameId(name, pin.BODY)
            pose = state.frame_pose(name)
            worst = max(worst, np.abs(pose - data.oMf[fid].homogeneous).max())
            for axes, ref in (("world", pin.LOCAL_WORLD_ALIGNED), ("local", pin.LOCAL)):
                j = state.frame_jacobian(name, axes)
                worst = max(worst, np.abs(j - pin.getFrameJacobian(theirs, data, fid, ref)).max())
    assert worst < 1e-12, worst


@pytest.mark.parametrize("rel,root", [c for c in CASES if c[0].startswith(("panda", "talos", "g1"))])
def test_center_of_mass_and_its_jacobian_equal_pinocchio(rel, root):
    ours, theirs = load(rel, root)
    data = theirs.createData()
    state = hqp.KinematicState(ours)
    rng = np.random.default_rng(11)
    for _ in range(SAMPLES):
        q = pin.normalize(theirs, random_q(ours, rng))
        state.update(q)
        com = pin.centerOfMass(theirs, data, q)
        jcom = pin.jacobianCenterOfMass(theirs, data, q)
        # Pinocchio leaves out the mass fixed to the world (the base link's
        # on a fixed base); hqp counts it (see Model.total_mass). Equal on a
        # free flyer, where nothing is fixed to the world.
        if root == "free_flyer":
            assert np.abs(state.center_of_mass() - com).max() < 1e-12
            assert np.abs(state.center_of_mass_jacobian() - jcom).max() < 1e-12
        else:
            m_pin = sum(i.mass for i in theirs.inertias[1:])
            scale = m_pin / ours.total_mass
            assert np.abs(state.center_of_mass_jacobian() - scale * jcom).max() < 1e-12


@pytest.mark.parametrize("rel,root", CASES)
def test_integrate_and_difference_equal_pinocchio(rel, root):
    ours, theirs = load(rel, root)
    rng = np.random.default_rng(3)
    for _ in range(SAMPLES):
        q = pin.normalize(theirs, random_q(ours, rng))
        v = rng.uniform(-1, 1, ours.nv)
        assert np.abs(ours.integrate(q, v, 0.1) - pin.integrate(theirs, q, 0.1 * v)).max() < 1e-12
        q1 = pin.normalize(theirs, random_q(ours, rng))
        assert np.abs(ours.difference(q, q1) - pin.difference(theirs, q, q1)).max() < 1e-12

#!/usr/bin/env python3
"""Generate independent reference kinematics for tree, floating-base and mimic models.

Loads, with Pinocchio, the URDF models below (paths relative to the repository
root) and writes ``tree_reference.json`` next to this script:

    name                       urdf                                  root joint  mimic
    dual_arm_cell              data/dual_vs050_cell.urdf             fixed       False
    torso_free_flyer           tests/fixtures/torso_two_arms.urdf    free_flyer  False
    torso_planar               tests/fixtures/torso_two_arms.urdf    planar      False
    mimic_gripper              tests/fixtures/mimic_gripper.urdf     fixed       True
    mimic_gripper_independent  tests/fixtures/mimic_gripper.urdf     fixed       False

For each model, 20 random configurations, and for each one the world pose and
the LOCAL and LOCAL_WORLD_ALIGNED Jacobians of a few frames plus relative
poses/Jacobians of some frame pairs.  For the two floating models, 30
``integrate`` / ``difference`` cases each (``lie_group``).

Random draws: one ``numpy.random.default_rng(20261216)`` used in the order of
the table above (samples), then lie_group (torso_free_flyer, torso_planar).
Sampling ("our" layout, see below): revolute and prismatic joints uniform in
[lower, upper] of the URDF; continuous joints uniform in [-4, 4]; free-flyer
translation uniform in [-1, 1]^3 and a uniform random unit quaternion (normal
4-vector, normalised); planar root x, y uniform in [-1, 1], theta in [-pi, pi].

Conventions (those of the hqp crate)
    joint_names : pinocchio ``model.names[1:]`` (no "universe"): DFS preorder,
                  children sorted by byte-wise joint name; the root joint, if
                  any, is "root_joint" and comes first.  Mimic followers are
                  listed (they are joints in pinocchio) but own no q/v entry.
    q ("ours")  : differs from pinocchio's q in two places:
                    continuous joint : ONE entry theta (pinocchio: cos, sin;
                                       theta = atan2(sin, cos));
                    planar root      : [x, y, theta] (pinocchio: x, y, cos, sin);
                  free-flyer root [x y z qx qy qz qw], revolute, prismatic:
                  as pinocchio; mimic followers: no entry (mimic=True).
                  nq in the JSON is the size of OUR q.
    v           : pinocchio's (nv): free flyer [v_lin; omega] body twist;
                  planar [vx, vy, omega_z] in the joint frame; 1 per joint.
    poses       : 4 x 4 row-major homogeneous transform of the frame in the
                  world (pinocchio ``data.oMf``): the root link frame for a
                  fixed base, the universe frame for a floating base.
    jacobian_local / jacobian_world_aligned : pinocchio LOCAL /
                  LOCAL_WORLD_ALIGNED frame Jacobians (computeJointJacobians,
                  updateFramePlacements, getFrameJacobian), 6 x nv, LINEAR
                  rows first, nested [row][col].  With mimic=True the
                  followers' columns are folded into their leaders' columns.
    relative    : for each pair (a, b):
                    pose     = T_ba = oMf[b]^-1 * oMf[a] (pose of a in b);
                    jacobian = J_a^LOCAL - Ad(T_ab) J_b^LOCAL, T_ab = oMf[a]^-1 oMf[b],
                               Ad(T) = [[R, [p]x R], [0, R]] for [v; w] twists
                               (pinocchio ``SE3.toActionMatrix()``): the twist
                               of a relative to b, in a's axes (pink's
                               RelativeFrameTask form).
    lie_group   : q0, q1 in our layout; v in [-2, 2]^nv; integrate =
                  pin.integrate(model, q0, v) converted to our layout;
                  difference = pin.difference(model, q0, q1) (nv).
                  q1 = integrate(q0, w) with w in [-1, 1]^nv, so the rotation
                  of q0^-1 q1 is well below pi.  Entries 0-1 have a zero
                  angular part in v and w (free flyer v[3:6], planar v[2]),
                  entries 2-3 an angular part of size ~1e-9.  Angles in q0/q1
                  and in integrate results are wrapped to (-pi, pi] (atan2):
                  compare continuous/planar angles modulo 2 pi.  pinocchio
                  flips the integrated quaternion to the input's hemisphere
                  and renormalises it to first order.
    Floats are written with full (repr) precision.

Self-checks (asserts): our q -> pinocchio q -> our q round trip; oMf from the
re-converted q; LOCAL Jacobian and relative Jacobian against central finite
differences through pin.integrate; world-aligned = blockdiag(R, R) * local;
mimic model = independent model at the expanded q, J_mimic = J_indep * G.

How to run (from the repository root):
    pip install pin && python3 tests/reference/generate_tree_reference.py
"""

import json
import math
import os

import numpy as np
import pinocchio as pin

HERE = os.path.dirname(os.path.abspath(__file__))
REPO_ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))
OUT_PATH = os.path.join(HERE, "tree_reference.json")
GENERATOR = "tests/reference/generate_tree_reference.py"

SEED = 20261216
N_SAMPLES = 20
N_LIE = 30

CELL_URDF = "data/dual_vs050_cell.urdf"
TORSO_URDF = "tests/fixtures/torso_two_arms.urdf"
GRIPPER_URDF = "tests/fixtures/mimic_gripper.urdf"
TORSO_FRAMES = ["torso", "camera", "l_hand", "r_hand"]
TORSO_PAIRS = [["l_hand", "r_hand"], ["camera", "l_hand"]]
GRIPPER_FRAMES = ["palm", "finger_left_tip", "finger_right_tip", "thumb_tip"]
GRIPPER_PAIRS = [["finger_left_tip", "finger_right_tip"]]

MODELS = [
    dict(name="dual_arm_cell", urdf=CELL_URDF, root_joint="fixed", mimic=False,
         frames=["a_flange", "b_flange", "a_J3", "b_J6", "world"],
         pairs=[["a_flange", "b_flange"], ["b_flange", "a_J4"]]),
    dict(name="torso_free_flyer", urdf=TORSO_URDF, root_joint="free_flyer", mimic=False,
         frames=TORSO_FRAMES, pairs=TORSO_PAIRS),
    dict(name="torso_planar", urdf=TORSO_URDF, root_joint="planar", mimic=False,
         frames=TORSO_FRAMES, pairs=TORSO_PAIRS),
    dict(name="mimic_gripper", urdf=GRIPPER_URDF, root_joint="fixed", mimic=True,
         frames=GRIPPER_FRAMES, pairs=GRIPPER_PAIRS),
    dict(name="mimic_gripper_independent", urdf=GRIPPER_URDF, root_joint="fixed", mimic=False,
         frames=GRIPPER_FRAMES, pairs=GRIPPER_PAIRS),
]
LIE_MODELS = ["torso_free_flyer", "torso_planar"]


def to_list(m):
    return [[float(x) for x in row] for row in np.asarray(m)]


def vec(v):
    return [float(x) for x in np.asarray(v).ravel()]


def wrap(theta):
    """Angle in (-pi, pi], as atan2 gives it."""
    return math.atan2(math.sin(theta), math.cos(theta))


def build(spec):
    path = os.path.join(REPO_ROOT, spec["urdf"])
    root = {"fixed": None, "free_flyer": pin.JointModelFreeFlyer(),
            "planar": pin.JointModelPlanar()}[spec["root_joint"]]
    if root is None:
        return pin.buildModelFromUrdf(path, mimic=spec["mimic"])
    return pin.buildModelFromUrdf(path, root, mimic=spec["mimic"])


class Layout:
    """Maps between pinocchio's q and our q (see the module docstring)."""

    def __init__(self, model):
        self.model = model
        self.segments = []  # (kind, pin idx_q, pin nq, our idx, our nq, joint id)
        ours = 0
        for jid in range(1, model.njoints):
            j = model.joints[jid]
            short = j.shortname()
            if "Mimic" in short:
                assert j.nq == 0
                continue
            if short == "JointModelFreeFlyer":
                kind, n = "free_flyer", 7
            elif short == "JointModelPlanar":
                kind, n = "planar", 3
            elif "RevoluteUnbounded" in short or short.startswith("JointModelRUB"):
                kind, n = "continuous", 1
            else:
                assert j.nq == 1 and j.nv == 1, short
                kind, n = "scalar", 1
            self.segments.append((kind, j.idx_q, j.nq, ours, n, jid))
            ours += n
        self.nq = ours

    def to_pin(self, q):
        out = np.zeros(self.model.nq)
        for kind, iq, nq, io, n, _ in self.segments:
            if kind == "continuous":
                out[iq:iq + 2] = [math.cos(q[io]), math.sin(q[io])]
            elif kind == "planar":
                th = q[io + 2]
                out[iq:iq + 4] = [q[io], q[io + 1], math.cos(th), math.sin(th)]
            else:
                out[iq:iq + nq] = q[io:io + n]
        return out

    def to_ours(self, qp):
        out = np.zeros(self.nq)
        for kind, iq, nq, io, n, _ in self.segments:
            if kind == "continuous":
                out[io] = math.atan2(qp[iq + 1], qp[iq])
            elif kind == "planar":
                out[io:io + 3] = [qp[iq], qp[iq + 1], math.atan2(qp[iq + 3], qp[iq + 2])]
            else:
                out[io:io + n] = qp[iq:iq + nq]
        return out

    def sample(self, rng, continuous_range=4.0):
        """A random configuration in our layout."""
        m = self.model
        q = np.zeros(self.nq)
        for kind, iq, nq, io, n, _ in self.segments:
            if kind == "free_flyer":
                q[io:io + 3] = rng.uniform(-1.0, 1.0, 3)
                quat = rng.normal(size=4)
                q[io + 3:io + 7] = quat / np.linalg.norm(quat)
            elif kind == "planar":
                q[io:io + 2] = rng.uniform(-1.0, 1.0, 2)
                q[io + 2] = rng.uniform(-math.pi, math.pi)
            elif kind == "continuous":
                q[io] = rng.uniform(-continuous_range, continuous_range)
            else:
                lo, hi = m.lowerPositionLimit[iq], m.upperPositionLimit[iq]
                assert np.isfinite(lo) and np.isfinite(hi) and lo <= hi
                q[io] = rng.uniform(lo, hi)
        return q


def frame_id(model, name):
    fid = model.getFrameId(name, pin.FrameType.BODY)
    assert fid < model.nframes, "missing BODY frame " + name
    return fid


def kinematics(model, data, qp, fids):
    pin.forwardKinematics(model, data, qp)
    pin.computeJointJacobians(model, data, qp)
    pin.updateFramePlacements(model, data)
    poses = {n: data.oMf[f].copy() for n, f in fids.items()}
    jl = {n: pin.getFrameJacobian(model, data, f, pin.ReferenceFrame.LOCAL).copy()
          for n, f in fids.items()}
    jw = {n: pin.getFrameJacobian(model, data, f, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).copy()
          for n, f in fids.items()}
    return poses, jl, jw


def relative(poses, jl, a, b):
    t_ab = poses[a].inverse() * poses[b]
    t_ba = poses[b].inverse() * poses[a]
    ad = t_ab.toActionMatrix()
    r, p = t_ab.rotation, t_ab.translation
    ad_expected = np.block([[r, pin.skew(p) @ r], [np.zeros((3, 3)), r]])
    assert np.allclose(ad, ad_expected, atol=1e-14)
    return t_ba, jl[a] - ad @ jl[b]


def check_sample(model, data, qp, fids, pairs, poses, jl, jw, eps=1e-6):
    """Finite-difference checks of the Jacobians through pin.integrate."""
    nv = model.nv
    for n in fids:
        r = poses[n].rotation
        blk = np.block([[r, np.zeros((3, 3))], [np.zeros((3, 3)), r]])
        assert np.allclose(jw[n], blk @ jl[n], atol=1e-12), n
    fd_local = {n: np.zeros((6, nv)) for n in fids}
    fd_rel = [np.zeros((6, nv)) for _ in pairs]
    for i in range(nv):
        dv = np.zeros(nv)
        dv[i] = eps
        qp_p = pin.integrate(model, qp, dv)
        qp_m = pin.integrate(model, qp, -dv)
        pin.framesForwardKinematics(model, data, qp_p)
        pp = {n: data.oMf[f].copy() for n, f in fids.items()}
        pin.framesForwardKinematics(model, data, qp_m)
        pm = {n: data.oMf[f].copy() for n, f in fids.items()}
        for n in fids:
            fd_local[n][:, i] = pin.log6(pm[n].inverse() * pp[n]).vector / (2 * eps)
        for k, (a, b) in enumerate(pairs):
            tp = pp[b].inverse() * pp[a]
            tm = pm[b].inverse() * pm[a]
            fd_rel[k][:, i] = pin.log6(tm.inverse() * tp).vector / (2 * eps)
    for n in fids:
        assert np.allclose(fd_local[n], jl[n], atol=1e-7), (n, np.abs(fd_local[n] - jl[n]).max())
    for k, (a, b) in enumerate(pairs):
        _, jr = relative(poses, jl, a, b)
        assert np.allclose(fd_rel[k], jr, atol=1e-7), (a, b, np.abs(fd_rel[k] - jr).max())


def mimic_expansion(model_m, model_i):
    """G (nv_indep x nv_mimic) and offsets with q_indep = G q_mimic + off."""
    g = np.zeros((model_i.nv, model_m.nv))
    off = np.zeros(model_i.nq)
    for jid in range(1, model_m.njoints):
        name = model_m.names[jid]
        ji = model_i.joints[model_i.getJointId(name)]
        jm = model_m.joints[jid]
        if "Mimic" in jm.shortname():
            k = list(model_m.mimicking_joints).index(jid)
            leader = model_m.joints[model_m.mimicked_joints[k]]
            mult, offset = jm.extract().scaling, jm.extract().offset
            g[ji.idx_v, leader.idx_v] = mult
            off[ji.idx_q] = offset
        else:
            g[ji.idx_v, jm.idx_v] = 1.0
    return g, off


def model_entry(spec, rng):
    model = build(spec)
    data = model.createData()
    lay = Layout(model)
    fids = {n: frame_id(model, n) for n in spec["frames"]}
    for a, b in spec["pairs"]:
        fids.setdefault(a, frame_id(model, a))
        fids.setdefault(b, frame_id(model, b))
    indep = None
    if spec["mimic"]:
        indep = build(dict(spec, mimic=False))
        g, off = mimic_expansion(model, indep)
        indep_data = indep.createData()
        indep_fids = {n: frame_id(indep, n) for n in fids}

    samples = []
    for _ in range(N_SAMPLES):
        q = lay.sample(rng)
        qp = lay.to_pin(q)
        # Round trip: our -> pin -> our reproduces q up to angle wrapping.
        q_back = lay.to_ours(qp)
        assert np.allclose(lay.to_pin(q_back), qp, atol=1e-15)
        for kind, _, _, io, n, _ in lay.segments:
            if kind == "continuous":
                assert abs(q_back[io] - wrap(q[io])) < 1e-12
            elif kind == "planar":
                assert abs(q_back[io + 2] - wrap(q[io + 2])) < 1e-12
        poses, jl, jw = kinematics(model, data, qp, fids)
        # oMf from the re-converted q is the same.
        poses2, _, _ = kinematics(model, data, lay.to_pin(q_back), fids)
        for n in fids:
            assert np.allclose(poses[n].homogeneous, poses2[n].homogeneous, atol=1e-14)
        check_sample(model, data, qp, fids, spec["pairs"], poses, jl, jw)
        if indep is not None:
            qi = g @ qp + off  # all joints are 1-dof scalars here
            pi_, jli, _ = kinematics(indep, indep_data, qi, indep_fids)
            for n in fids:
                assert np.allclose(pi_[n].homogeneous, poses[n].homogeneous, atol=1e-13)
                assert np.allclose(jli[n] @ g, jl[n], atol=1e-13)
        rel = []
        for a, b in spec["pairs"]:
            t_ba, jr = relative(poses, jl, a, b)
            rel.append({"a": a, "b": b, "pose": to_list(t_ba.homogeneous), "jacobian": to_list(jr)})
        samples.append({
            "q": vec(q),
            "poses": {n: to_list(poses[n].homogeneous) for n in spec["frames"]},
            "jacobian_local": {n: to_list(jl[n]) for n in spec["frames"]},
            "jacobian_world_aligned": {n: to_list(jw[n]) for n in spec["frames"]},
            "relative": rel,
        })

    entry = {
        "name": spec["name"],
        "urdf": spec["urdf"],
        "root_joint": spec["root_joint"],
        "mimic": spec["mimic"],
        "nq": lay.nq,
        "nv": model.nv,
        "joint_names": [model.names[i] for i in range(1, model.njoints)],
        "frames": spec["frames"],
        "relative_pairs": spec["pairs"],
        "samples": samples,
    }
    return entry, model, lay


def angular_slice(lay):
    kind = lay.segments[0][0]
    return slice(3, 6) if kind == "free_flyer" else slice(2, 3)


def lie_entries(name, model, lay, rng):
    out = []
    ang = angular_slice(lay)
    nv = model.nv
    for k in range(N_LIE):
        q0 = lay.sample(rng, continuous_range=math.pi)
        v = rng.uniform(-2.0, 2.0, nv)
        w = rng.uniform(-1.0, 1.0, nv)
        if k < 2:
            v[ang] = 0.0
            w[ang] = 0.0
        elif k < 4:
            v[ang] = 1e-9 * rng.uniform(-1.0, 1.0, ang.stop - ang.start)
            w[ang] = 1e-9 * rng.uniform(-1.0, 1.0, ang.stop - ang.start)
        q0p = lay.to_pin(q0)
        q_int = lay.to_ours(pin.integrate(model, q0p, v))
        q1 = lay.to_ours(pin.integrate(model, q0p, w))
        diff = pin.difference(model, q0p, lay.to_pin(q1))
        assert np.allclose(diff, w, atol=1e-9), np.abs(diff - w).max()
        # integrate(q0, difference(q0, q1)) == q1 (through our layout).
        back = lay.to_pin(lay.to_ours(pin.integrate(model, q0p, diff)))
        assert np.allclose(back, lay.to_pin(q1), atol=1e-12)
        out.append({"model": name, "q0": vec(q0), "v": vec(v), "integrate": vec(q_int),
                    "q1": vec(q1), "difference": vec(diff)})
    return out


def main():
    rng = np.random.default_rng(SEED)
    models, built = [], {}
    for spec in MODELS:
        entry, model, lay = model_entry(spec, rng)
        models.append(entry)
        built[spec["name"]] = (model, lay)
        print("%-26s nq %2d (pin %2d) nv %2d joints %s" % (
            entry["name"], entry["nq"], model.nq, entry["nv"], entry["joint_names"]))
    lie = []
    for name in LIE_MODELS:
        model, lay = built[name]
        lie += lie_entries(name, model, lay, rng)

    out = {
        "generator": GENERATOR,
        "pinocchio_version": pin.__version__,
        "models": models,
        "lie_group": lie,
    }
    # Compact separators, one sample / lie-group case per line.
    with open(OUT_PATH, "w") as f:
        f.write("{")
        f.write('"generator":' + json.dumps(out["generator"]) + ",\n")
        f.write('"pinocchio_version":' + json.dumps(out["pinocchio_version"]) + ",\n")
        f.write('"models":[\n')
        for i, m in enumerate(models):
            f.write("{")
            keys = [k for k in m if k != "samples"]
            for k in keys:
                f.write(json.dumps(k) + ":" + json.dumps(m[k], separators=(",", ":")) + ",\n")
            f.write('"samples":[\n')
            for j, s in enumerate(m["samples"]):
                f.write(json.dumps(s, separators=(",", ":")))
                f.write(",\n" if j + 1 < len(m["samples"]) else "\n")
            f.write("]}")
            f.write(",\n" if i + 1 < len(models) else "\n")
        f.write('],\n"lie_group":[\n')
        for j, c in enumerate(lie):
            f.write(json.dumps(c, separators=(",", ":")))
            f.write(",\n" if j + 1 < len(lie) else "\n")
        f.write("]}\n")
    # The file must parse back to the same object.
    with open(OUT_PATH) as f:
        assert json.load(f) == json.loads(json.dumps(out))
    print("wrote %d models, %d lie-group cases to %s" % (len(models), len(lie), OUT_PATH))


if __name__ == "__main__":
    main()

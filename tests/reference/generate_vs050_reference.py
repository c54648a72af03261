#!/usr/bin/env python3
"""Generate independent reference kinematics for the Denso VS050 model.

Loads ``data/vs050.urdf`` (path relative to the repository root) with
Pinocchio and, for a fixed set of joint configurations, writes the pose and
the 6 x 6 frame Jacobians of the URDF link frames J1..J6 and ``flange`` to
``vs050_reference.json`` next to this script.

Configurations: 5 fixed ones first
    q = 0; (0, 0, pi/2, 0, 0, 0); (0.3, -0.5, 1.2, 0.7, -0.9, 1.1);
    (-1, 0.6, 2, -1.5, 1.3, -2.5); (0, 0, 1.75, 0, -0.79, 1.57)
followed by 120 configurations drawn uniformly within the URDF joint limits
with ``numpy.random.default_rng(20261214)``.

Output conventions
    poses                  : 4 x 4 row-major homogeneous transform of the frame
                             expressed in the URDF root link ``world`` frame.
    jacobian_world_aligned : pinocchio LOCAL_WORLD_ALIGNED frame Jacobian
                             (velocity of the frame origin in world axes).
    jacobian_local         : pinocchio LOCAL frame Jacobian (frame axes).
    Jacobians are 6 x dof, LINEAR rows first (rows 0-2 linear velocity,
    rows 3-5 angular velocity), columns in joint order.  Floats are written
    with full (repr) precision.

How to run (from the repository root):
    pip install pin && python3 tests/reference/generate_vs050_reference.py
"""

import json
import os

import numpy as np
import pinocchio as pin

HERE = os.path.dirname(os.path.abspath(__file__))
REPO_ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))
URDF_REL = "data/vs050.urdf"
OUT_PATH = os.path.join(HERE, "vs050_reference.json")

FRAMES = ["J1", "J2", "J3", "J4", "J5", "J6", "flange"]
SEED = 20261214
N_RANDOM = 120
FIXED_CONFIGS = [
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, np.pi / 2, 0.0, 0.0, 0.0],
    [0.3, -0.5, 1.2, 0.7, -0.9, 1.1],
    [-1.0, 0.6, 2.0, -1.5, 1.3, -2.5],
    [0.0, 0.0, 1.75, 0.0, -0.79, 1.57],
]


def to_list(m):
    return [[float(x) for x in row] for row in np.asarray(m)]


def main():
    model = pin.buildModelFromUrdf(os.path.join(REPO_ROOT, URDF_REL))
    data = model.createData()
    assert model.nq == 6 and model.nv == 6, (model.nq, model.nv)

    # Joints in chain order (pinocchio index 0 is "universe").
    joint_names = [model.names[i] for i in range(1, model.njoints)]
    for i in range(1, model.njoints):
        assert model.joints[i].idx_q == i - 1 and model.joints[i].idx_v == i - 1

    frame_ids = {}
    for name in FRAMES:
        fid = model.getFrameId(name, pin.FrameType.BODY)
        assert fid < model.nframes, "missing BODY frame " + name
        frame_ids[name] = fid

    lower = np.asarray(model.lowerPositionLimit, dtype=float)
    upper = np.asarray(model.upperPositionLimit, dtype=float)
    rng = np.random.default_rng(SEED)
    random_q = rng.uniform(lower, upper, size=(N_RANDOM, model.nq))

    configs = [np.array(q, dtype=float) for q in FIXED_CONFIGS]
    configs += [np.array(q, dtype=float) for q in random_q]

    cases = []
    for q in configs:
        pin.forwardKinematics(model, data, q)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        poses, jwa, jloc = {}, {}, {}
        for name in FRAMES:
            fid = frame_ids[name]
            poses[name] = to_list(data.oMf[fid].homogeneous)
            jwa[name] = to_list(pin.getFrameJacobian(
                model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))
            jloc[name] = to_list(pin.getFrameJacobian(
                model, data, fid, pin.ReferenceFrame.LOCAL))
        cases.append({
            "q": [float(x) for x in q],
            "poses": poses,
            "jacobian_world_aligned": jwa,
            "jacobian_local": jloc,
        })

    out = {
        "generator": "pinocchio " + pin.__version__,
        "urdf": URDF_REL,
        "joint_names": joint_names,
        "frames": FRAMES,
        "cases": cases,
    }
    # Compact separators, one case per line, to keep the file small.
    with open(OUT_PATH, "w") as f:
        f.write("{")
        for key in ["generator", "urdf", "joint_names", "frames"]:
            f.write(json.dumps(key) + ":" + json.dumps(out[key], separators=(",", ":")) + ",\n")
        f.write('"cases":[\n')
        for i, case in enumerate(cases):
            f.write(json.dumps(case, separators=(",", ":")))
            f.write(",\n" if i + 1 < len(cases) else "\n")
        f.write("]}\n")
    print("wrote %d cases to %s" % (len(cases), OUT_PATH))


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Generate reference centres of mass and centre-of-mass Jacobians.

Loads, with Pinocchio, the URDF models below (paths relative to the
repository root; the URDFs are the copies of example-robot-data 6.0.0 under
tests/fixtures/collision/example-robot-data/, with their licence) and writes
``com_reference.json`` next to this script:

    name               urdf                 root joint  mimic
    panda              panda.urdf           fixed       True   (a mimic finger)
    panda_independent  panda.urdf           fixed       False
    ur5                ur5_robot.urdf       fixed       False
    ur5_free_flyer     ur5_robot.urdf       free_flyer  False
    talos_free_flyer   talos_reduced.urdf   free_flyer  False
    talos_fixed        talos_reduced.urdf   fixed       False

For each model, N_SAMPLES random configurations (sampled as in
generate_tree_reference.py: revolute and prismatic joints uniform within
their limits, continuous joints in [-4, 4], a free flyer in [-1, 1]^3 with a
uniform random unit quaternion), and for each one ``pin.centerOfMass`` and
``pin.jacobianCenterOfMass``.

Pinocchio leaves out the mass attached to the universe (joint 0): on a fixed
base, the root link and the links fixed to it (pinocchio issues #1230 and
#1286: "this mass is not moved by the system"). The hqp crate counts every
link. Both are written:

    pinocchio.total_mass, .com, .jacobian : Pinocchio's own numbers
        (computeTotalMass, centerOfMass, jacobianCenterOfMass);
    universe.mass, .lever : model.inertias[0] (the base frame's fixed mass
        and its centre, in the base frame; zero mass on a free flyer);
    total_mass, com, jacobian : the whole robot, every link:
        M = M_pin + m_0,  com = (M_pin com_pin + m_0 lever_0) / M,
        J = J_pin M_pin / M  (the fixed mass does not move).
        Equal to Pinocchio's on a free flyer.

Layout (by name, so the crate's joint order need not be Pinocchio's):
    q        : {joint name: [entries]} in the crate's layout: a continuous
               joint ONE angle (Pinocchio: cos, sin), a free flyer
               [x y z qx qy qz qw] (as Pinocchio); mimic followers none.
    jacobian : {joint name: [[dx, dy, dz] per velocity entry of the joint]}
               (a free flyer's 6 entries: Pinocchio's body twist [v; w]);
               with mimic=True the followers' columns are folded into their
               leaders'.
    link_masses : {link name: [mass, cx, cy, cz]} read from the URDF text
               with xml.etree (links with an <inertial>), for a check of the
               reader that does not go through Pinocchio.
Floats are written with full (repr) precision.

Self-checks (asserts): the Jacobian against central finite differences of
centerOfMass through pin.integrate (to 1e-7); Pinocchio's total mass plus
the universe mass equals the sum of the URDF's masses (to 1e-12 relative).

How to run (from the repository root):
    /tmp/venv/bin/pip install pin==4.1.0 example-robot-data==6.0.0
    /tmp/venv/bin/python tests/reference/generate_com_reference.py
"""

import json
import os
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from generate_tree_reference import Layout  # noqa: E402  (same q layout)

REPO_ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))
OUT_PATH = os.path.join(HERE, "com_reference.json")
GENERATOR = "tests/reference/generate_com_reference.py"

SEED = 20270311
N_SAMPLES = 8

ERD = "tests/fixtures/collision/example-robot-data/robots/"
PANDA = ERD + "panda_description/urdf/panda.urdf"
UR5 = ERD + "ur_description/urdf/ur5_robot.urdf"
TALOS = ERD + "talos_data/robots/talos_reduced.urdf"

MODELS = [
    dict(name="panda", urdf=PANDA, root_joint="fixed", mimic=True),
    dict(name="panda_independent", urdf=PANDA, root_joint="fixed", mimic=False),
    dict(name="ur5", urdf=UR5, root_joint="fixed", mimic=False),
    dict(name="ur5_free_flyer", urdf=UR5, root_joint="free_flyer", mimic=False),
    dict(name="talos_free_flyer", urdf=TALOS, root_joint="free_flyer", mimic=False),
    dict(name="talos_fixed", urdf=TALOS, root_joint="fixed", mimic=False),
]


def vec(v):
    return [float(x) for x in np.asarray(v).ravel()]


def build(spec):
    path = os.path.join(REPO_ROOT, spec["urdf"])
    if spec["root_joint"] == "fixed":
        return pin.buildModelFromUrdf(path, mimic=spec["mimic"])
    return pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer(), mimic=spec["mimic"])


def urdf_masses(path):
    out = {}
    for link in ET.parse(path).getroot().findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        origin = inertial.find("origin")
        xyz = [0.0, 0.0, 0.0] if origin is None else [float(t) for t in origin.get("xyz", "0 0 0").split()]
        out[link.get("name")] = [float(inertial.find("mass").get("value"))] + xyz
    return out


def com_and_jacobian(model, data, qp):
    com = pin.centerOfMass(model, data, qp).copy()
    jac = pin.jacobianCenterOfMass(model, data, qp).copy()
    return com, jac


def fd_check(model, data, qp, jac, eps=1e-6):
    fd = np.zeros((3, model.nv))
    for i in range(model.nv):
        dv = np.zeros(model.nv)
        dv[i] = eps
        cp = pin.centerOfMass(model, data, pin.integrate(model, qp, dv)).copy()
        cm = pin.centerOfMass(model, data, pin.integrate(model, qp, -dv)).copy()
        fd[:, i] = (cp - cm) / (2 * eps)
    err = np.abs(fd - jac).max()
    assert err < 1e-7, err
    return err


def model_entry(spec, rng):
    model = build(spec)
    data = model.createData()
    lay = Layout(model)
    path = os.path.join(REPO_ROOT, spec["urdf"])
    masses = urdf_masses(path)
    m_pin = pin.computeTotalMass(model)
    m0 = model.inertias[0].mass
    lever0 = np.array(model.inertias[0].lever)
    total = m_pin + m0
    urdf_total = sum(v[0] for v in masses.values())
    assert abs(total - urdf_total) <= 1e-12 * urdf_total, (total, urdf_total)
    if spec["root_joint"] == "free_flyer":
        assert m0 == 0.0
    worst_fd = 0.0
    samples = []
    for _ in range(N_SAMPLES):
        q = lay.sample(rng)
        qp = lay.to_pin(q)
        com_p, jac_p = com_and_jacobian(model, data, qp)
        worst_fd = max(worst_fd, fd_check(model, data, qp, jac_p))
        com = (m_pin * com_p + m0 * lever0) / total
        jac = jac_p * (m_pin / total)
        q_by_name, j_by_name, pin_by_name = {}, {}, {}
        for kind, iq, nq, io, n, jid in lay.segments:
            name = model.names[jid]
            joint = model.joints[jid]
            q_by_name[name] = vec(q[io:io + n])
            cols = range(joint.idx_v, joint.idx_v + joint.nv)
            j_by_name[name] = [vec(jac[:, c]) for c in cols]
            pin_by_name[name] = [vec(jac_p[:, c]) for c in cols]
        samples.append({
            "q": q_by_name,
            "com": vec(com),
            "jacobian": j_by_name,
            "pinocchio": {"com": vec(com_p), "jacobian": pin_by_name},
        })
    print("%-18s nv %2d  mass %.6f (pinocchio %.6f, universe %.6f)  fd %.1e" % (
        spec["name"], model.nv, total, m_pin, m0, worst_fd))
    return {
        "name": spec["name"],
        "urdf": spec["urdf"],
        "root_joint": spec["root_joint"],
        "mimic": spec["mimic"],
        "nv": model.nv,
        "total_mass": total,
        "pinocchio_total_mass": m_pin,
        "universe": {"mass": m0, "lever": vec(lever0)},
        "link_masses": masses,
        "samples": samples,
    }


def main():
    rng = np.random.default_rng(SEED)
    models = [model_entry(spec, rng) for spec in MODELS]
    out = {"generator": GENERATOR, "pinocchio_version": pin.__version__, "models": models}
    with open(OUT_PATH, "w") as f:
        f.write("{")
        f.write('"generator":' + json.dumps(out["generator"]) + ",\n")
        f.write('"pinocchio_version":' + json.dumps(out["pinocchio_version"]) + ",\n")
        f.write('"models":[\n')
        for i, m in enumerate(models):
            f.write("{")
            for k in [k for k in m if k != "samples"]:
                f.write(json.dumps(k) + ":" + json.dumps(m[k], separators=(",", ":")) + ",\n")
            f.write('"samples":[\n')
            for j, s in enumerate(m["samples"]):
                f.write(json.dumps(s, separators=(",", ":")))
                f.write(",\n" if j + 1 < len(m["samples"]) else "\n")
            f.write("]}")
            f.write(",\n" if i + 1 < len(models) else "\n")
        f.write("]}\n")
    with open(OUT_PATH) as f:
        assert json.load(f) == json.loads(json.dumps(out))
    print("wrote %d models to %s (%d bytes)" % (len(models), OUT_PATH, os.path.getsize(OUT_PATH)))


if __name__ == "__main__":
    main()
